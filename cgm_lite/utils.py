"""Small helpers shared by every stage: seeding and atomic file writes."""
from __future__ import annotations

import json
import os
import random
import tempfile
from pathlib import Path

import numpy as np


def set_seed(seed: int) -> None:
    """Seed Python, numpy and torch (if imported) so the same seed gives the same numbers."""
    random.seed(seed)
    np.random.seed(seed)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a hard requirement of the workbook
        return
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
    import os
    import platform
    import sys
    import torch
    result = dict(result) | {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU only, Python {platform.python_version()}",
        "torch_threads": torch.get_num_threads(),
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "command": "python " + " ".join(sys.argv)}
    atomic_write_json(path, result)
    print(result)
    return result
