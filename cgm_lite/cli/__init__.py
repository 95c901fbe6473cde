"""The command line: ``python -m cgm_lite <command>``; each command lives in the module of its stage:
``doctor`` (cli/doctor.py), ``datasets`` (cli/datasets.py), ``train | evaluate | pipeline`` (cli/agents.py), ``grid | results`` (cli/grid.py).

Only the chosen command's module is imported, and only its arguments are built: ``--help`` and
``datasets list`` do not wait for torch (the training commands need it, and import it).
"""
from __future__ import annotations

import argparse
import sys

COMMANDS = {
    "doctor": "check versions, the GL backend, torch threads and rendering",
    "datasets": "list, describe or generate the offline datasets",
    "train": "train one agent; re-run the same command to resume",
    "evaluate": "run a checkpoint in MuJoCo: raw and D4RL-normalised returns",
    "pipeline": "value fit -> relabel -> predictor -> train -> evaluate, in one command",
    "grid": "run an experiment grid (dataset x algo x variant x seed) on Ray; re-run to resume",
    "results": "aggregate a grid's results: mean +- std over seeds, Markdown and CSV",
}


def command_module(command: str):
    """The module that implements ``command`` (imported here, when that command is asked for)."""
    if command == "doctor":
        from cgm_lite.cli import doctor
        return doctor
    if command == "datasets":
        from cgm_lite.cli import datasets
        return datasets
    if command in ("grid", "results"):
        from cgm_lite.cli import grid
        return grid
    from cgm_lite.cli import agents  # torch, the models and MuJoCo: only for train / evaluate / pipeline
    return agents


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser; the arguments of the command named in ``argv`` only (the others stay empty)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    chosen = next((a for a in argv if a in COMMANDS), None)
    ap = argparse.ArgumentParser(prog="python -m cgm_lite",
                                 description="The CGM workbook's command line (see README).")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, text in COMMANDS.items():
        p = sub.add_parser(name, help=text, description=text)
        if name == chosen:
            command_module(name).add_arguments(name, p)
    return ap


def main(argv=None) -> int:
    args = build_parser(argv).parse_args(argv)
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
