"""Small helpers shared by every stage: argument checks, seeding, atomic file writes, benchmark results."""
from __future__ import annotations

import json
import math
import os
import platform
import random
import sys
import tempfile
from numbers import Integral, Real
from pathlib import Path

import numpy as np


def check_arg(name: str, value, *, integer: bool = False, lo=None, hi=None, lo_open: bool = False,
              hi_open: bool = False, choices=None, what: str = ""):
    """Return ``value`` if it is allowed, else raise ValueError saying what was wrong and what is allowed.

    ``choices``: the allowed values. Otherwise a number (an integer if ``integer``; bools are refused),
    finite, within [lo, hi] (an open end with ``lo_open`` / ``hi_open``). ``what`` adds a hint.
    """
    hint = f" ({what})" if what else ""
    if choices is not None:
        if value not in choices:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}{hint}, got {value!r}")
        return value
    kind = Integral if integer else Real
    ok = isinstance(value, kind) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        if integer and lo == 1 and hi is None:
            rule = "a positive integer"
        elif integer and lo == 0 and hi is None:
            rule = "a non-negative integer"
        else:
            rule = "an integer" if integer else "a number"
            if lo is not None and hi is not None:
                rule += f" in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
            elif lo is not None:
                rule += f" {'>' if lo_open else '>='} {lo}"
            elif hi is not None:
                rule += f" {'<' if hi_open else '<='} {hi}"
        raise ValueError(f"{name} must be {rule}{hint}, got {value!r}")
    return value


def set_seed(seed: int) -> None:
    """Seed Python, numpy and torch so the same seed gives the same numbers."""
    import torch  # here, not at the top: cgm_lite.config imports this module and stays torch-free
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A reader never sees a half-written file, and an interrupted write leaves the old file intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path: str | Path, obj) -> None:
    """Atomically write ``obj`` as indented JSON (keys in insertion order, trailing newline)."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def write_result(path: str | Path, result: dict) -> dict:
    """Add where and how a benchmark ran (machine, load, torch threads, command) and write it atomically."""
    import torch  # see set_seed
    result = dict(result) | {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU only, Python {platform.python_version()}",
        "torch_threads": torch.get_num_threads(),
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "command": "python " + " ".join(sys.argv)}
    atomic_write_json(path, result)
    print(result)
    return result
