"""The command line: ``python -m cgm_lite <command>``; each command lives in the module of its stage:
``doctor`` (cli/doctor.py), ``datasets`` (cli/datasets.py), ``train | evaluate | pipeline`` (cli/agents.py).
"""
from __future__ import annotations

import argparse
import sys

from cgm_lite.cli import agents, datasets, doctor


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m cgm_lite",
                                 description="The CGM workbook's command line (see README).")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in (doctor, datasets, agents):
        module.register(sub)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:  # bad input: say what was wrong, no traceback
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished work is kept (datasets and checkpoints are written atomically)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
