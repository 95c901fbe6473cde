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


def error_line(e: BaseException, last: bool = False, limit: int = 300) -> str:
    """One line that says what an exception was: its message's first (or ``last``) non-empty line, or its
    type's name when the message is empty (an empty file read as a checkpoint raises with no message)."""
    lines = [ln for ln in str(e).strip().splitlines() if ln.strip()]
    return (lines[-1] if last else lines[0])[:limit] if lines else type(e).__name__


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


def check_writable(path: str | Path, what: str, folder: bool) -> Path:
    """Refuse, before any work, an output that cannot be written: ``path`` is to be a folder (``folder``)
    or a file, and it or the folder it would go in must be writable. Creates nothing: it probes with a
    temporary file in the nearest existing folder and removes it. Returns ``path``."""
    path = Path(path)
    if path.exists() and path.is_dir() != folder:
        kind = "a folder" if path.is_dir() else "a file"
        raise ValueError(f"{what} {path} is {kind}; give {'a folder' if folder else 'a file name'} "
                         f"(nothing was written)")
    base = path if (folder and path.exists()) else path.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"{what} {path} cannot be made: {base} is a file (nothing was written)")
    try:
        fd, probe = tempfile.mkstemp(dir=base, prefix=".write-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ValueError(f"{what} {path} cannot be written ({e.strerror or e}: {base}); choose another "
                         "place (nothing was written)") from None
    return path


def atomic_write_json(path: str | Path, obj) -> None:
    """Atomically write ``obj`` as indented JSON (keys in insertion order, trailing newline)."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def _read_cpuinfo() -> str | None:
    try:
        return Path("/proc/cpuinfo").read_text()
    except OSError:
        return None


def _cpu_flags(cpuinfo: str) -> set[str]:
    """The flags of the first CPU listed in the text of /proc/cpuinfo."""
    return set(next((line.split(":", 1)[1].split() for line in cpuinfo.splitlines()
                     if line.startswith("flags")), []))


def cpu_description(cpuinfo: str | None = None) -> str:
    """The CPU's model name and whether it has bf16 matrix units (AMX or AVX512-BF16): bf16 autocast is
    ~1.25x faster than fp32 with them and several times slower without (measured, README), so every
    timing says which kind of machine it came from. ``cpuinfo``: the text of /proc/cpuinfo (read if None)."""
    if cpuinfo is None and (cpuinfo := _read_cpuinfo()) is None:
        return platform.processor() or "unknown CPU"
    model = next((line.split(":", 1)[1].strip() for line in cpuinfo.splitlines()
                  if line.startswith("model name")), platform.processor() or "unknown CPU")
    fast = sorted(f for f in _cpu_flags(cpuinfo) if f in ("amx_bf16", "avx512_bf16"))
    return f"{model}, {'bf16 units: ' + ' '.join(fast) if fast else 'no bf16 units'}"


# The notebook metadata key under which scripts/stamp_notebooks.py records machine_kind() as "outputs_made_on",
# and tests/nbval_cpu.py reads it
NOTEBOOK_STAMP = "cgm_lite"
SIMD_FLAGS = ("avx512f", "avx512_bf16", "amx_bf16", "avx2", "fma")  # what picks numpy's, OpenBLAS's, torch's kernels


def machine_kind(cpuinfo: str | None = None) -> str:
    """This CPU for numerics: :func:`cpu_description` and the ``SIMD_FLAGS`` it has. Float32 code (matmuls,
    tanh, training) takes other SIMD paths on another kind, so its last bits, and whatever grows from them
    (MuJoCo rollouts, trained weights), can differ (README, "One recipe, other processors")."""
    if cpuinfo is None:
        cpuinfo = _read_cpuinfo() or ""
    simd = " ".join(f for f in SIMD_FLAGS if f in _cpu_flags(cpuinfo)) or "no SIMD flags read"
    return f"{cpu_description(cpuinfo or None)} ({simd})"


def has_bf16_units(cpu: str) -> bool:
    """Whether a CPU, as :func:`cpu_description` words it, has bf16 matrix units."""
    return "bf16 units:" in cpu


def check_precision(setting) -> bool | str:
    """``setting`` if it is a value of ``TrainConfig.bf16`` (True, False or "auto"; 1 or "yes" are not),
    else a ValueError saying what is allowed."""
    if not (isinstance(setting, bool) or setting == "auto"):
        raise ValueError(f"bf16 must be true (bf16 autocast), false (fp32) or 'auto' (bf16 where the CPU has "
                         f"bf16 units, fp32 elsewhere), got {setting!r}")
    return setting


def choose_bf16(setting: bool | str, cpu: str | None = None) -> tuple[bool, str]:
    """The precision rule of the sequence models: (train under bf16 autocast?, why), for a setting of
    ``TrainConfig.bf16``. True / False force bf16 / fp32; "auto" takes bf16 only on a CPU with bf16 matrix
    units (AMX or AVX512-BF16), where it is faster than fp32; without them bf16 is emulated and several times
    slower (benchmarks/bench_precision.py), so "auto" takes fp32. ``cpu``: as :func:`cpu_description`
    words it (this machine's if None)."""
    check_precision(setting)
    if setting is True:
        return True, "bf16 autocast (asked for)"
    if setting is False:
        return False, "fp32 (asked for)"
    cpu = cpu_description() if cpu is None else cpu
    if has_bf16_units(cpu):
        return True, f"bf16 autocast (auto: this CPU has bf16 units, {cpu})"
    return False, f"fp32 (auto: this CPU has no bf16 units, where bf16 is emulated and slower; {cpu})"


PRINT_RESULT_CHARS = 2000  # write_result prints a result up to this size, and only its path above it


def write_result(path: str | Path, result: dict) -> dict:
    """Add where and how a benchmark ran (machine, load, torch threads, command), write it atomically and print
    it (its path alone when it is longer than PRINT_RESULT_CHARS)."""
    import torch  # see set_seed
    result = dict(result) | {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, CPU only, Python {platform.python_version()}",
        "cpu": cpu_description(),
        "torch_threads": torch.get_num_threads(),
        "load_average_at_end": [round(x, 2) for x in os.getloadavg()],
        "command": "python " + " ".join(sys.argv)}
    atomic_write_json(path, result)
    text = json.dumps(result)
    # a benchmark's result is a few lines: show it; a growing store (probes, maze ends) only says where it went
    print(text if len(text) <= PRINT_RESULT_CHARS else f"wrote {path} ({len(text)} characters of JSON)")
    return result


class Stopwatch:
    """Wall-clock and CPU seconds since it was made: what a stored result says it cost.
    CPU seconds are this process's (``time.process_time``), so they exclude a trial beside it on the other core."""

    def __init__(self):
        self.wall0, self.cpu0 = time.time(), time.process_time()

    @property
    def seconds(self) -> float:
        return round(time.time() - self.wall0, 1)

    @property
    def cpu_seconds(self) -> float:
        return round(time.process_time() - self.cpu0, 1)

    def times(self) -> dict:
        """``{"seconds": wall, "cpu_seconds": cpu}``, rounded to 0.1 s: the shape the stores record."""
        return {"seconds": self.seconds, "cpu_seconds": self.cpu_seconds}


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


class StagedProgress:
    """One progress display over the stages of a run, with the time left over all of them.

    ``stages``: ``[(name, opened_by, estimated_seconds), ...]`` in order; ``opened_by`` is the start of the
    ``desc`` of the progress bar that does the stage's work ("fit V", "training"), or ``None`` for a stage
    without one (it is started with :meth:`start`). While the display is active (``with`` block),
    :func:`progress_bar` returns parts of it instead of bars of their own. A stage is finished when a later
    one starts; a stage that is skipped (a cached dataset, a kept advantage stage) takes no time.

    Time left = the running stage's (from its own measured rate) + the estimates of the stages still to
    come, scaled by how much faster or slower than estimated the finished stages of ``calibrate_from``
    estimated seconds or more ran on this machine (short stages say little about long ones: model set-up,
    imports); a stage named in ``measured`` was estimated from a timing on this machine and is not scaled. On a terminal one line is redrawn; in a log file or CI a line is written every ``every``
    percent."""

    def __init__(self, stages: list[tuple[str, str | None, float]], every: float = 5.0, file=None,
                 tty: bool | None = None, calibrate_from: float = 30.0, measured: tuple[str, ...] = ()):
        self.calibrate_from = calibrate_from
        self.measured = set(measured)  # stages whose estimates were timed on this machine: never rescaled
        self.names = [s[0] for s in stages]
        self.opened_by = {s[0]: s[1] for s in stages}
        self.estimate = {s[0]: max(float(s[2]), 0.0) for s in stages}
        self.actual: dict[str, float] = {}
        self.file = file or sys.stderr
        self.tty = self.file.isatty() if tty is None else tty
        self.every, self.t0, self.current, self.started = every, time.time(), None, time.time()
        self.part_n, self.part_total, self.part_t0, self.part_n0, self.desc = 0, 0, 0.0, 0, ""
        self._next, self._last_draw, self._gap_from = every, 0.0, None

    # -- stages
    def start(self, name: str) -> None:
        """Finish the stages before ``name`` and start it. A stage without a bar that ran between the
        end of the last bar and now (relabelling between "fit V" and "fit c(s)") gets that time; stages
        that were skipped (a cached dataset, a kept advantage stage) get 0 s."""
        if name not in self.estimate:
            raise ValueError(f"unknown stage {name!r}; the stages: {', '.join(self.names)}")
        now = time.time()
        for earlier in self.names[:self.names.index(name)]:
            if earlier in self.actual:
                continue
            if earlier == self.current:
                self.actual[earlier] = now - self.started
            elif self.opened_by[earlier] is None and self._gap_from is not None:
                self.actual[earlier], self._gap_from = now - self._gap_from, None
            else:
                self.actual[earlier] = 0.0
        self._gap_from = None
        self.current, self.started, self.part_total, self.desc = name, now, 0, ""
        if self.tty:
            print(file=self.file)
        self._draw(force=True)

    def finish(self) -> None:
        if self.current is not None and self.current not in self.actual:
            self.actual[self.current] = time.time() - self.started
        self.current = None
        if self.tty:
            print(file=self.file, flush=True)

    # -- the estimate
    def speed(self) -> float:
        """Measured / estimated seconds over the finished stages estimated to take ``calibrate_from`` s or more."""
        done = [n for n in self.actual if self.estimate[n] >= self.calibrate_from and self.actual[n] > 0]
        est = sum(self.estimate[n] for n in done)
        return sum(self.actual[n] for n in done) / est if est else 1.0

    def _scaled(self, name: str) -> float:
        """A stage's estimate on this machine: as timed here, or the reference cost x :meth:`speed`."""
        return self.estimate[name] * (1.0 if name in self.measured else self.speed())

    def seconds_left(self) -> float:
        later = [n for n in self.names if n not in self.actual and n != self.current]
        left = sum(self._scaled(n) for n in later)
        if self.current is not None and self.current not in self.actual:
            elapsed = time.time() - self.started
            if self.part_total and self.part_n > self.part_n0:
                rate = (self.part_n - self.part_n0) / max(time.time() - self.part_t0, 1e-9)
                left += (self.part_total - self.part_n) / rate
            else:
                left += max(self._scaled(self.current) - elapsed, 0.0)
        return left

    def fraction(self) -> float:
        spent = time.time() - self.t0
        return spent / max(spent + self.seconds_left(), 1e-9)

    # -- the display
    def line(self) -> str:
        i = self.names.index(self.current) + 1 if self.current else len(self.names)
        part = f" {self.desc} {self.part_n}/{self.part_total}" if self.part_total else ""
        return (f"[{i}/{len(self.names)} {self.current or 'done'}]{part} | all stages {100 * self.fraction():.0f}%,"
                f" {self.seconds_left() / 60:.1f} min left")

    def _draw(self, force: bool = False) -> None:
        now = time.time()
        if self.tty:
            if force or now - self._last_draw >= 0.5:
                print("\r" + self.line().ljust(100), end="", file=self.file, flush=True)
                self._last_draw = now
        elif force or 100 * self.fraction() >= self._next:
            print(self.line(), file=self.file, flush=True)
            self._next = (int(100 * self.fraction() / self.every) + 1) * self.every

    # -- parts: what progress_bar returns while the display is active
    def stage_of(self, desc: str) -> str | None:
        """The stage a progress bar with this ``desc`` does the work of (None: not one of ours)."""
        return next((n for n in self.names if self.opened_by[n] and desc.startswith(self.opened_by[n])), None)

    def part(self, total: int, initial: int, desc: str) -> "StagedProgress":
        stage = self.stage_of(desc)
        if stage != self.current:
            self.start(stage)
        self.part_total, self.part_n, self.part_n0, self.part_t0, self.desc = total, initial, initial, time.time(), desc
        return self

    def update(self, k: int = 1) -> None:
        self.part_n += k
        self._draw()

    def set_postfix(self, **kw) -> None:
        pass

    def close(self) -> None:
        """The end of a part: its stage is finished (the time until the next stage starts belongs to
        the bar-less stage in between, if any)."""
        if self.current is not None and self.current not in self.actual and self.part_total:
            self.actual[self.current] = time.time() - self.started
            self._gap_from = time.time()
        self._draw(force=True)

    def __enter__(self):
        global _STAGED
        _STAGED = self
        return self

    def __exit__(self, *exc):
        global _STAGED
        _STAGED = None
        self.finish()


_STAGED: StagedProgress | None = None  # the active StagedProgress, if any (see progress_bar)


def progress_bar(total: int, initial: int = 0, desc: str = "", disable: bool = False):
    """A tqdm bar on a terminal (or in a notebook); :class:`LineProgress` when stderr is a file or a pipe;
    a part of the :class:`StagedProgress` display while one is active and the bar does one of its stages."""
    if _STAGED is not None and not disable and _STAGED.stage_of(desc) is not None:
        return _STAGED.part(total, initial, desc)
    if disable or sys.stderr.isatty() or "ipykernel" in sys.modules:
        return tqdm(total=total, initial=initial, desc=desc, disable=disable, mininterval=0.5)
    return LineProgress(total, initial, desc)
