"""Record in each notebook's metadata the kind of machine its outputs were just made on.

    python scripts/stamp_notebooks.py notebooks/01_offline_data.ipynb [...]     (make notebooks runs it)

nbval compares a cell tagged ``output-depends-on-cpu`` only on that kind (tests/nbval_cpu.py): its numbers
come from float32 training or simulation, whose last bits differ between kinds of processor.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from anywhere: the repository's cgm_lite
from cgm_lite.utils import NOTEBOOK_STAMP as STAMP, atomic_write_bytes, machine_kind  # noqa: E402


def stamp(path: Path, kind: str) -> None:
    nb = nbformat.read(str(path), as_version=4)
    nb.metadata[STAMP] = dict(nb.metadata.get(STAMP, {}), outputs_made_on=kind)
    atomic_write_bytes(path, (nbformat.writes(nb) + "\n").encode())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="+", type=Path)
    args = ap.parse_args(argv)
    missing = [str(p) for p in args.notebooks if not p.is_file() or p.suffix != ".ipynb"]
    if missing:
        ap.error(f"not a notebook file: {', '.join(missing)} (give .ipynb files, e.g. notebooks/01_offline_data.ipynb)")
    kind = machine_kind()
    for p in args.notebooks:
        stamp(p, kind)
        print(f"{p}: outputs made on {kind}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
