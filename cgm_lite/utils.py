"""Small helpers shared by every stage: argument checks, seeding, atomic file writes, benchmark results."""
from __future__ import annotations

import json
import math
import os
import platform
import random
import sys
import tempfile
import time
from numbers import Integral, Real
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm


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


class LineProgress:
    """Progress for a log file or CI: one line every ``every`` percent, instead of a redrawn bar."""

    def __init__(self, total: int, initial: int = 0, desc: str = "", every: float = 5.0, file=None):
        self.total, self.n, self.desc, self.every = total, initial, desc, every
        self.file = file or sys.stderr
        self.t0, self.n0, self.postfix, self._next = time.time(), initial, "", 0.0
        self._next = self._mark(initial)

    def _mark(self, n: int) -> float:
        return (int(100 * n / max(self.total, 1) / self.every) + 1) * self.every

    def update(self, k: int = 1) -> None:
        self.n += k
        if 100 * self.n / max(self.total, 1) >= self._next or self.n >= self.total:
            rate = (self.n - self.n0) / max(time.time() - self.t0, 1e-9)
            left = (self.total - self.n) / rate if rate > 0 else float("nan")
            print(f"{self.desc}: {self.n}/{self.total} ({100 * self.n / max(self.total, 1):.0f}%), "
                  f"{rate:.1f}/s, {left / 60:.1f} min left{self.postfix}", file=self.file, flush=True)
            self._next = self._mark(self.n)

    def set_postfix(self, **kw) -> None:
        self.postfix = "".join(f", {k}={v}" for k, v in kw.items())

    def close(self) -> None:
        pass


def progress_bar(total: int, initial: int = 0, desc: str = "", disable: bool = False):
    """A tqdm bar on a terminal (or in a notebook); :class:`LineProgress` when stderr is a file or a pipe."""
    if disable or sys.stderr.isatty() or "ipykernel" in sys.modules:
        return tqdm(total=total, initial=initial, desc=desc, disable=disable, mininterval=0.5)
    return LineProgress(total, initial, desc)
