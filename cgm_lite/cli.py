"""The command line: ``python -m cgm_lite <command>``. Each command lives in the module of its stage."""
from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m cgm_lite",
                                 description="The CGM workbook's command line (see README).")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    doc = sub.add_parser("doctor", help="check versions, the GL backend, torch threads and rendering")
    doc.add_argument("--no-render", action="store_true", help="do not require off-screen rendering")
    doc.set_defaults(func=lambda a: __import__("cgm_lite.doctor").doctor.run(check_render=not a.no_render))
    for register in _registrars():
        register(sub)
    return ap


def _registrars():
    """Later stages add their commands here (datasets, train, evaluate, pipeline)."""
    regs = []
    for mod in ("cgm_lite.data_cli", "cgm_lite.pipeline_cli"):
        try:
            regs.append(__import__(mod, fromlist=["register"]).register)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
    return regs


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
