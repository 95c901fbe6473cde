"""Notebook cells whose printed numbers depend on the kind of CPU, for the nbval run (see conftest.py).

Float32 training, fitting and simulation take other SIMD code paths on another kind of processor, and the
last-bit differences grow (a value fit, a MuJoCo rollout): the same cell prints, say, "AE mean +0.537" on one
kind and "+0.542" on another. Such a cell carries the tag ``output-depends-on-cpu`` (cell metadata, as
nbval's own ``nbval-ignore-output``: nothing a student reads); its committed output is compared only on the kind of machine that made it (the notebook's metadata
``cgm_lite.outputs_made_on``, written by ``scripts/stamp_notebooks.py`` after ``make notebooks``, as
``cgm_lite.utils.machine_kind`` words it). Elsewhere the cell still runs, and its asserts still check it.

A plain module (no pytest), imported as ``from tests.nbval_cpu import ...`` like tests/toys.py.
"""
from __future__ import annotations

from cgm_lite.utils import NOTEBOOK_STAMP as STAMP  # the notebook metadata key: {"outputs_made_on": machine kind}

MARKER = "output-depends-on-cpu"  # the cell tag


def marked(cell) -> bool:
    """Whether a cell (a notebook's cell: a dict or an nbformat node) carries the tag."""
    metadata = cell.get("metadata", {}) if isinstance(cell, dict) else getattr(cell, "metadata", {})
    return MARKER in (metadata.get("tags") or [])


def made_on(metadata: dict) -> str | None:
    """The machine kind a notebook's committed outputs were made on (None: not recorded)."""
    return (metadata.get(STAMP) or {}).get("outputs_made_on")


def relax(items, here: str) -> list[str]:
    """Turn off the output comparison of the marked nbval cells among ``items`` whose notebook's outputs were
    made on another kind of machine than ``here`` (or on an unrecorded one); returns their node ids. Other
    items (unit tests, unmarked cells, cells of a notebook made here) are left as they are."""
    relaxed = []
    for item in items:
        cell, nb = getattr(item, "cell", None), getattr(getattr(item, "parent", None), "nb", None)
        if cell is None or nb is None or not marked(cell):
            continue
        if made_on(nb.metadata) != here:
            item.options["check"] = False
            relaxed.append(item.nodeid)
    return relaxed
