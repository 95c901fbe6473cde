"""Import one file of ``scripts/`` as a module (the scripts are programs, not a package), for their tests.

A plain module (no pytest), imported as ``from tests.scripts import load_script`` like tests/toys.py.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name: str):
    """A fresh module made from ``scripts/<name>.py`` (each call executes the file again)."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
