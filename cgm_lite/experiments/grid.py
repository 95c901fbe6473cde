"""The experiment grid: dataset x algo x variant x seed, one training trial each, run by Ray.

    python -m cgm_lite grid experiments/table3.toml            # local Ray, one trial per core
    python -m cgm_lite grid SPEC --address HEAD:6379           # an existing Ray cluster
    python -m cgm_lite results experiments/table3.toml         # mean +- std over seeds: Markdown + CSV

A SPEC is a small TOML file (see experiments/tiny.toml); :func:`load_spec` checks every key and name.
Each trial is :func:`cgm_lite.experiments.pipeline.train_agent` (the code of ``train``), evaluated every
``eval_every`` updates on ``eval_episodes`` episodes with fixed seeds: its learning curve, the paper's
Fig. 6/7. Its score is the last point of the curve ("last iteration", as CORL reports).

One results store: ``data/results/<spec name>/`` (committed, small) holds ``spec.json`` and one JSON
per trial (spec, seed, dataset fingerprint and array hash, library versions, curve, score, times, CPU); the
checkpoints live
in ``cache/grid/<spec name>/`` (git-ignored). Resumable: running the same command again skips every trial
with a readable result, and a trial that was cut off continues from its last checkpoint and ends with the
weights and curve of an uninterrupted run (``train``'s exact resume). To continue on another machine (a
fresh clone has no cache), ``grid SPEC --park`` copies the cut-off trials' checkpoints to
``data/parked/<spec name>/`` (a few MB, to commit); the grid continues a trial from there when its cache
has no newer checkpoint, and removes the parked copy once the trial has finished. Trials that continue
from a checkpoint run before the fresh ones (:func:`run_order`).

Network: the local Ray starts no dashboard and no client server; its own gRPC services (gcs_server,
raylet, workers) listen on the machine's interfaces, not on 127.0.0.1 only -- Ray 2.61 offers no switch
for that (``_node_ip_address="127.0.0.1"`` is rewritten to the host's address by Ray itself). On a machine
other people can reach, run the grid behind a firewall.

Why Ray core tasks and not Ray Tune: the grid is fixed (no search, no early stopping), and ``train``
already checkpoints and resumes exactly; Tune would add a second checkpoint format, its own result
folders and pandas / pyarrow to the install, for nothing this grid uses.
"""
from __future__ import annotations

import csv
import io
import json
import os
import platform
import shutil
import signal
import socket
import statistics
import sys
import time
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from cgm_lite.agents.registry import ALGOS
from cgm_lite.config import ABLATIONS, PRESETS, RunConfig, preset
from cgm_lite.data.regenerated import NAMES, ROOT, parse_name
from cgm_lite.utils import (Stopwatch, atomic_write_bytes, atomic_write_json, check_arg, cpu_description, error_line,
                            has_bf16_units)

RESULTS_ROOT = ROOT / "data" / "results"
CACHE_ROOT = ROOT / "cache" / "grid"
PARKED_ROOT = ROOT / "data" / "parked"   # cut-off trials' checkpoints, committed to move between machines
RESULT_FORMAT = "cgm_lite-trial-1"
CGM_ALGOS = ("cgm", "cgm-noae")  # the algorithms built on the CGM network: ablation II applies to them
FULL = "full"  # the variant without an ablation


@dataclass(frozen=True)
class GridSpec:
    """What a grid runs: every (dataset, algo, variant, seed); variants apply to the CGM algorithms."""
    name: str                             # the results folder: data/results/<name>/
    datasets: tuple[str, ...]             # dataset names (python -m cgm_lite datasets list)
    algos: tuple[str, ...]                # registry names (cgm, cgm-noae, dt, act, bc, rvs, iql, cql)
    seeds: tuple[int, ...] = (0,)         # one trial per seed
    variants: tuple[str, ...] = (FULL,)   # "full" and / or ablation II letters "a".."f" (CGM algos only)
    preset: str = "lesson"                # the starting settings (with each algo's recipe)
    updates: int = 20_000                 # training updates of every trial
    eval_every: int = 2_500               # updates between the points of the learning curve
    eval_episodes: int = 10               # episodes per point (reset seeds 100, 101, ...)
    dataset_size: int | None = None       # transitions per dataset (None: the level's default)
    overrides: dict = field(default_factory=dict)  # config changes for every trial: {"train": {"lr": 1e-3}}

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


@dataclass(frozen=True)
class Trial:
    dataset: str
    algo: str
    variant: str
    seed: int

    @property
    def column(self) -> str:
        """The table column of the trial: the algo, or algo-variant for an ablation ("cgm-a")."""
        return self.algo if self.variant == FULL else f"{self.algo}-{self.variant}"

    @property
    def id(self) -> str:
        return f"{self.dataset}__{self.column}__seed{self.seed}"


def _names(key: str, value, allowed) -> tuple:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"spec key {key!r} must be a non-empty list, got {value!r}")
    for v in value:
        if v not in allowed:
            raise ValueError(f"spec key {key!r}: unknown value {v!r}; valid values: {', '.join(map(str, allowed))}")
    if len(set(value)) != len(value):
        raise ValueError(f"spec key {key!r} lists a value twice: {value!r}")
    return tuple(value)


def spec_from_dict(d: dict, name: str) -> GridSpec:
    """A checked :class:`GridSpec` from the TOML's table; unknown keys and names list the valid ones."""
    allowed = [f.name for f in fields(GridSpec) if f.name != "name"]
    for k in d:
        if k not in allowed:
            raise ValueError(f"unknown spec key {k!r}; valid keys: {', '.join(allowed)}")
    for k in ("datasets", "algos"):
        if k not in d:
            raise ValueError(f"the spec needs {k!r} (a list)")
    for k in d["datasets"] if isinstance(d["datasets"], list) else []:
        if k not in NAMES:
            parse_name(k)  # raises with the valid names and a close match
    datasets = _names("datasets", d["datasets"], NAMES)
    algos = _names("algos", d["algos"], tuple(ALGOS))
    variants = _names("variants", d.get("variants", [FULL]), (FULL, *ABLATIONS))
    if set(variants) != {FULL} and not set(algos) & set(CGM_ALGOS):
        raise ValueError(f"spec variants {list(variants)} are ablations of CGM, but no CGM algorithm "
                         f"({', '.join(CGM_ALGOS)}) is in algos {list(algos)}")
    seeds = d.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds) or \
            not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ValueError(f"spec key 'seeds' must be a non-empty list of distinct integers >= 0, got {seeds!r}")
    check_arg("preset", d.get("preset", "lesson"), choices=tuple(PRESETS))
    for k in ("updates", "eval_every", "eval_episodes"):
        if k in d:
            check_arg(k, d[k], integer=True, lo=1)
    if d.get("dataset_size") is not None:
        check_arg("dataset_size", d["dataset_size"], integer=True, lo=100)
    overrides = d.get("overrides", {})
    if not isinstance(overrides, dict):
        raise ValueError(f"spec key 'overrides' must be a table of config sections, got {overrides!r}")
    spec = GridSpec(name=name, datasets=datasets, algos=algos, seeds=tuple(seeds), variants=variants,
                    **{k: d[k] for k in ("preset", "updates", "eval_every", "eval_episodes", "dataset_size")
                       if k in d}, overrides=overrides)
    for trial in trials(spec):
        trial_config(spec, trial)  # every trial's settings are valid (a bad override fails now)
    return spec


def load_spec(path: str | Path) -> GridSpec:
    """Read a TOML spec; its name is the ``name`` key if given, else the file's stem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no grid spec at {path}")
    try:
        d = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path} is not valid TOML: {e}") from e
    name = d.pop("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ ") or name.startswith("."):
        raise ValueError(f"spec name must be a plain folder name, got {name!r}")
    return spec_from_dict(d, name)


def trials(spec: GridSpec) -> list[Trial]:
    """Every trial of the grid, seed by seed: one seed of every (dataset, algo, variant) before the next
    seed, so a grid cut short is already a table."""
    return [Trial(ds, algo, variant, seed) for seed in spec.seeds for ds in spec.datasets for algo in spec.algos
            for variant in (spec.variants if algo in CGM_ALGOS else (FULL,))]


def columns(spec: GridSpec) -> list[str]:
    """The grid's table columns in grid order: each algo, a CGM algo once per variant ("cgm", "cgm-a", ...)."""
    return list(dict.fromkeys(t.column for t in trials(spec)))


SELECT_KEYS = ("dataset", "algo", "variant", "seed")  # what ``--only`` can pick a part of the grid by


def select(spec: GridSpec, only: dict | None) -> list[Trial]:
    """The trials of ``spec`` whose fields are in ``only`` ({"dataset": [...], "seed": [...]} ...), in grid
    order; ``None`` or ``{}`` is the whole grid. A key or value the spec does not have is refused, naming it
    and listing what the spec allows (a part of the grid, never a trial outside it)."""
    chosen = trials(spec)
    allowed = {key: list(dict.fromkeys(getattr(t, key) for t in chosen)) for key in SELECT_KEYS}
    for key, values in (only or {}).items():
        if key not in allowed:
            raise ValueError(f"--only: unknown key {key!r}; valid keys: {', '.join(SELECT_KEYS)}")
        if key == "seed":
            try:
                values = [int(v) for v in values]
            except ValueError:
                raise ValueError(f"--only seed: seeds are integers, got {values!r}") from None
        for v in values:
            if v not in allowed[key]:
                raise ValueError(f"--only {key}: {v!r} is not in the spec; the spec's values: "
                                 f"{', '.join(map(str, allowed[key]))}")
        chosen = [t for t in chosen if getattr(t, key) in values]
    if not chosen:
        raise ValueError(f"--only {only}: no trial of {spec.name!r} has all of these (variants other than "
                         f"'{FULL}' apply to {', '.join(CGM_ALGOS)} only)")
    return chosen


def parse_only(items: list[str] | None) -> dict:
    """``["dataset=a,b", "seed=0"]`` (the ``--only`` options) -> {"dataset": ["a", "b"], "seed": ["0"]}."""
    only: dict = {}
    for item in items or []:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ValueError(f"--only takes KEY=VALUE[,VALUE...] (keys: {', '.join(SELECT_KEYS)}), got {item!r}")
        only.setdefault(key.strip(), []).extend(v.strip() for v in values.split(",") if v.strip())
    return only


def trial_config(spec: GridSpec, trial: Trial) -> RunConfig:
    """The preset with the algo's recipe, the spec's overrides, its length and the trial's ablation."""
    cfg = preset(spec.preset, trial.algo).override(spec.overrides)
    ablation = None if trial.variant == FULL else trial.variant
    return cfg.override({"train": {"steps": spec.updates}, "model": {"ablation": ablation}})


def versions() -> dict:
    import gymnasium
    import mujoco
    import numpy
    import torch

    import cgm_lite
    return {"cgm_lite": cgm_lite.__version__, "torch": torch.__version__, "numpy": numpy.__version__,
            "mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__,
            "python": platform.python_version()}


def read_result(path: Path) -> dict | None:
    """A trial's result, or None if missing; a truncated or foreign file is reported and ignored."""
    if not path.exists():
        return None
    try:
        r = json.loads(path.read_text())
        if r.get("format") != RESULT_FORMAT:
            raise ValueError(f"format {r.get('format')!r}")
        return r
    except (ValueError, AttributeError) as e:
        print(f"[grid] {path.name} is not a readable result ({e}): taken as missing", flush=True)
        return None


def _usable_step(folder: Path, spec: GridSpec, trial: Trial) -> int:
    """The step of ``folder/checkpoint.pt`` if it is a readable checkpoint of ``trial`` with the settings
    ``spec`` gives it (``train``'s resume check), else -1: none there, or one that is unreadable or was
    trained otherwise (said, with the file, and left alone)."""
    import torch  # here, not at the top: `cgm_lite results` reads JSON only and starts without torch

    from cgm_lite.experiments.train import check_same_settings

    ckpt = folder / "checkpoint.pt"
    if not ckpt.exists():
        return -1
    try:
        state = torch.load(ckpt, map_location="cpu", weights_only=True)
        check_same_settings(state.get("extra") or {}, {"run_config": trial_config(spec, trial).to_dict()}, ckpt)
        return int(state["step"])
    except Exception as e:  # noqa: BLE001 - a bad copy must not stop the grid: it is named and skipped
        print(f"[grid] {ckpt} not used: {error_line(e, last=True)}", flush=True)
        return -1


def _copy_folder(src: Path, dst: Path) -> None:
    """Copy the files of ``src`` into ``dst``, each written atomically, the checkpoint last (a copy cut
    short has no checkpoint, so it is never taken for a usable one)."""
    for f in sorted(src.iterdir(), key=lambda f: f.name == "checkpoint.pt"):
        if f.is_file() and not f.name.startswith("."):
            atomic_write_bytes(dst / f.name, f.read_bytes())


def _drop_parked(folder: Path) -> bool:
    """Remove a parked trial folder; False (and said) if that fails: a stale copy is never worth a crash."""
    try:
        shutil.rmtree(folder)
        return True
    except OSError as e:
        print(f"[grid] could not remove the parked copy {folder} ({e}); remove it by hand", flush=True)
        return False


def drop_finished_parked(spec: GridSpec, results_root: str | Path = RESULTS_ROOT,
                         parked_root: str | Path = PARKED_ROOT) -> list[str]:
    """Remove the parked copies of ``spec``'s trials that have a result; returns their ids."""
    results_dir, parked_dir = Path(results_root) / spec.name, Path(parked_root) / spec.name
    return [t.id for t in trials(spec) if (parked_dir / t.id).exists()
            and read_result(results_dir / f"{t.id}.json") is not None and _drop_parked(parked_dir / t.id)]


def park(spec: GridSpec, results_root: str | Path = RESULTS_ROOT, cache_root: str | Path = CACHE_ROOT,
         parked_root: str | Path = PARKED_ROOT) -> dict:
    """Copy the cut-off trials of ``spec`` (a usable checkpoint in the cache, no result yet) from
    ``cache_root/<spec>/<id>/`` to ``parked_root/<spec>/<id>/`` unless the parked copy is as far on, and
    remove the parked copies of trials that have a result now. Commit the parked folder and a grid on
    another machine continues those trials (:func:`unpark`). Returns {"parked": {id: step}, "removed":
    [id], "bytes": total parked size}."""
    results_dir, cache_dir = Path(results_root) / spec.name, Path(cache_root) / spec.name
    parked_dir = Path(parked_root) / spec.name
    check_spec_unchanged(spec, results_dir)
    out = {"parked": {}, "removed": drop_finished_parked(spec, results_root, parked_root), "bytes": 0}
    for t in trials(spec):
        src, dst = cache_dir / t.id, parked_dir / t.id
        if read_result(results_dir / f"{t.id}.json") is not None:
            continue
        step, parked_step = _usable_step(src, spec, t), _usable_step(dst, spec, t)
        if step > parked_step:
            _copy_folder(src, dst)
            parked_step = step
        if parked_step >= 0:
            out["parked"][t.id] = parked_step
            out["bytes"] += sum(f.stat().st_size for f in dst.iterdir())
    return out


def unpark(spec: GridSpec, todo: list[Trial], cache_root: str | Path = CACHE_ROOT,
           parked_root: str | Path = PARKED_ROOT) -> dict[str, int]:
    """Before a grid runs ``todo``: copy each parked trial whose usable checkpoint is further on than the
    cache's (or the cache has none) into the cache. A cache folder holding a checkpoint that is not usable
    (other settings, unreadable) is renamed ``<id>.replaced-<time>``, not overwritten. Returns {id: step}
    of the trials taken from there."""
    cache_dir, parked_dir = Path(cache_root) / spec.name, Path(parked_root) / spec.name
    taken = {}
    for t in todo:
        if not (parked_dir / t.id).exists():
            continue
        step, cached = _usable_step(parked_dir / t.id, spec, t), _usable_step(cache_dir / t.id, spec, t)
        if step > cached:
            if cached < 0 and (cache_dir / t.id / "checkpoint.pt").exists():
                aside = cache_dir / f"{t.id}.replaced-{time.strftime('%Y%m%d-%H%M%S')}"
                (cache_dir / t.id).rename(aside)
                print(f"[grid] {t.id}: the cache's checkpoint is not usable; kept as {aside}", flush=True)
            _copy_folder(parked_dir / t.id, cache_dir / t.id)
            taken[t.id] = step
    return taken


def run_order(spec: GridSpec, todo: list[Trial], cache_root: str | Path = CACHE_ROOT) -> list[tuple[Trial, int]]:
    """The order a grid runs ``todo`` in, each trial with the step of its usable checkpoint in the cache (-1:
    none): the trials that continue from one (cut off, or unparked) first, the furthest on first, then the
    others in grid order. Work already paid for finishes first, so a session cut off again leaves fewer
    half-done trials to park, and parked copies leave the repository sooner."""
    cache_dir = Path(cache_root) / spec.name
    steps = [(t, _usable_step(cache_dir / t.id, spec, t)) for t in todo]
    return sorted(steps, key=lambda ts: -max(ts[1], 0))  # a stable sort: ties keep grid order


def run_trial(spec_dict: dict, trial: dict, results_dir: str, cache_dir: str) -> dict:
    """Train and evaluate one trial (resuming its checkpoint), write its result JSON, return it."""
    import torch

    from cgm_lite.data.regenerated import load_dataset
    from cgm_lite.experiments.pipeline import (EVAL_SEED, dataset_arrays_hash, dataset_fingerprint,
                                               made_on_other_data, train_agent)

    torch.set_num_threads(1)
    spec, trial = GridSpec(**spec_dict), Trial(**trial)
    clock = Stopwatch()
    ds = load_dataset(trial.dataset, size=spec.dataset_size, seed=0, progress=False)
    folder = Path(cache_dir) / trial.id
    if why := made_on_other_data(folder, ds):  # e.g. parked on another kind of processor: start again here
        aside = folder.with_name(f"{trial.id}.other-data-{time.strftime('%Y%m%d-%H%M%S')}")
        folder.rename(aside)
        print(f"[grid] {trial.id}: not continued ({why}); kept as {aside}, the trial starts again", flush=True)
    res = train_agent(ds, trial.algo, trial_config(spec, trial), seed=trial.seed,
                      out_dir=folder, progress=False, eval_every=spec.eval_every,
                      eval_episodes=spec.eval_episodes)
    last = res.curve[-1]
    state = torch.load(res.checkpoint, map_location="cpu", weights_only=True)
    result = {"format": RESULT_FORMAT, "trial": asdict(trial), "id": trial.id, "spec": spec.to_dict(),
              "dataset_fingerprint": dataset_fingerprint(ds), "dataset_arrays": dataset_arrays_hash(ds),
              "versions": versions(),
              "updates": res.steps, "curve": res.curve, "eval_seed": EVAL_SEED, "precision": res.precision,
              "score": {"normalized_mean": last["normalized_mean"], "normalized_std": last["normalized_std"],
                        "return_mean": last["return_mean"], "step": last["step"],
                        "rule": "last point of the learning curve (no checkpoint selection)"}
                       | ({"success_rate": last["success_rate"]} if "success_rate" in last else {}),
              "times": {"train_seconds": round(state["clock"]["seconds"], 1),
                        "train_cpu_seconds": round(state["clock"]["cpu_seconds"], 1),
                        "this_call_seconds": clock.seconds,
                        "this_call_cpu_seconds": clock.cpu_seconds},
              "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch threads 1", "cpu": cpu_description()}
    atomic_write_json(Path(results_dir) / f"{trial.id}.json", result)
    return result


GROWABLE = ("datasets", "algos", "variants", "seeds")  # lists a grid may extend (new trials only)


def check_spec_unchanged(spec: GridSpec, results_dir: Path) -> None:
    """Refuse a spec that changed under an existing results folder, naming the difference.

    A grid may grow: more datasets, algos, variants or seeds add trials and leave the finished ones
    valid. Any other change (updates, preset, evaluation, overrides, a removed entry) would mix results
    of two settings in one table, and is refused."""
    saved_path = results_dir / "spec.json"
    if not saved_path.exists():
        return
    saved, now = json.loads(saved_path.read_text()), spec.to_dict()
    diffs = []
    for k in sorted(set(saved) | set(now)):
        old, new = saved.get(k), now.get(k)
        if k in GROWABLE and isinstance(old, list) and isinstance(new, list) and set(old) <= set(new):
            continue
        if old != new:
            diffs.append(f"{k}: {old!r} there, {new!r} now")
    if diffs:
        raise ValueError(f"the spec changed under {results_dir} (" + "; ".join(diffs) + "): restore it, or "
                         "give the new grid another name (nothing is overwritten; adding datasets, algos, "
                         "variants or seeds is allowed)")


def check_address(address: str, timeout: float = 3.0) -> None:
    """Fail within seconds, with a clear message, when a Ray head at ``host:port`` cannot be reached."""
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--address must be HOST:PORT (or ray://HOST:PORT, or auto), got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise ValueError(f"cannot reach a Ray cluster at {address} ({e}); start one with "
                         "`ray start --head` there, or leave --address out for a local run") from None


def _status(done: int, running: list[str], left: int, durations: list[float], slots: int) -> str:
    eta = ""
    if durations:
        mean = statistics.fmean(durations)
        eta = f"; ~{mean * (left + len(running)) / max(1, slots) / 60:.0f} min left (mean trial {mean / 60:.1f} min)"
    return f"[grid] {done} done, {len(running)} running, {left} waiting{eta}"


def bf16_warning(spec: GridSpec, trials: list[Trial], cpu: str) -> str | None:
    """A warning when some of ``trials`` train with bf16 autocast on a CPU (``cpu``, as
    :func:`cgm_lite.utils.cpu_description` words it) that has no bf16 units, where bf16 is emulated and
    several times slower (README, "bf16 needs bf16 units"); None otherwise. The spec's recipe is kept:
    its finished trials used it, and one table should not mix precisions."""
    if has_bf16_units(cpu):
        return None
    slow = [t for t in trials if trial_config(spec, t).train.bf16 is True]  # "auto" takes fp32 on such a CPU
    if not slow:
        return None
    return (f"[grid] warning: {len(slow)} of the {len(trials)} trials to run train with bf16 autocast, and this "
            f"CPU ({cpu}) has none: here bf16 is emulated, several times slower per update than fp32. The "
            f"spec's recipe is kept; run this spec on a CPU with amx_bf16 or avx512_bf16 (`python -m cgm_lite "
            f"doctor` says), or start a new spec with [overrides.train] bf16 = false (or \"auto\").")


def run_grid(spec: GridSpec, results_root: str | Path = RESULTS_ROOT, cache_root: str | Path = CACHE_ROOT,
             address: str | None = None, max_concurrent: int | None = None, ray_temp: str | Path | None = None,
             heartbeat: float = 60.0, only: dict | None = None, parked_root: str | Path = PARKED_ROOT) -> dict:
    """Run every trial of ``spec`` (or of the part ``only`` selects, see :func:`select`) that has no result
    yet on Ray, continuing parked trials (:func:`unpark`); returns {"done", "ran", "failed"} over those
    trials."""
    import ray

    results_dir, cache_dir = Path(results_root) / spec.name, Path(cache_root) / spec.name
    check_spec_unchanged(spec, results_dir)
    if address:
        check_address(address)
    all_trials = select(spec, only)
    todo = [t for t in all_trials if read_result(results_dir / f"{t.id}.json") is None]
    part = " ".join(f"{k}={','.join(map(str, v))}" for k, v in (only or {}).items())
    part = f" (the part {part})" if part else ""
    print(f"[grid] {spec.name}{part}: {len(all_trials)} trials, {len(all_trials) - len(todo)} done, "
          f"{len(todo)} to run", flush=True)
    results_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(results_dir / "spec.json", spec.to_dict())
    for tid in drop_finished_parked(spec, results_root, parked_root):
        print(f"[grid] {tid}: finished, its parked copy removed", flush=True)
    if not todo:
        return {"done": len(all_trials), "ran": 0, "failed": []}
    warning = bf16_warning(spec, todo, cpu_description())
    if warning:
        print(warning, flush=True)
    for tid, step in unpark(spec, todo, cache_root, parked_root).items():
        print(f"[grid] {tid}: continues from its parked checkpoint (step {step})", flush=True)
    from cgm_lite.data.regenerated import load_dataset
    for name in sorted({t.dataset for t in todo}):  # generated once, here, not by two workers at once
        load_dataset(name, size=spec.dataset_size, seed=0)
    slots = max_concurrent or (os.cpu_count() or 1)
    check_arg("max_concurrent", slots, integer=True, lo=1)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report (and no internet here)
    # Ray starts its workers at niceness 15: behind any other busy process they starve (measured here:
    # 44 s to import torch in a worker while two trainings ran, 2.4 s at niceness 0). The trials are the work.
    os.environ.setdefault("RAY_worker_niceness", "0")
    init = dict(include_dashboard=False, log_to_driver=False, configure_logging=True, logging_level="warning")
    if address:
        try:
            ray.init(address=address, **init)
        except ConnectionError as e:
            raise ValueError(f"cannot connect to Ray at {address}: {e}") from None
    else:
        temp = Path(ray_temp) if ray_temp else ROOT / "cache" / "ray"
        temp.mkdir(parents=True, exist_ok=True)
        ray.init(num_cpus=slots, _temp_dir=str(temp.resolve()), **init)
    # Ctrl-C and kill (SIGTERM) both stop the grid cleanly: the running trials keep their last checkpoint.
    # SIGINT is set explicitly because a process started in the background by a script inherits it ignored;
    # SIGTERM after ray.init, which installs its own handler.
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    remote = ray.remote(num_cpus=1, max_calls=1)(run_trial)  # a fresh process per trial
    order = run_order(spec, todo, cache_root)  # each checkpoint read once, here
    queue = [t for t, _ in order]
    resumed = {t.id for t, step in order if step > 0}  # a resumed trial's time says little about a whole one
    pending, running, durations, failed, ran = {}, {}, [], [], 0
    try:
        while queue or pending:
            while queue and len(pending) < slots:
                t = queue.pop(0)
                ref = remote.remote(spec.to_dict(), asdict(t), str(results_dir), str(cache_dir))
                pending[ref], running[t.id] = t, time.time()
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=heartbeat)
            for ref in ready:
                t = pending.pop(ref)
                took = time.time() - running.pop(t.id)
                try:
                    r = ray.get(ref)
                    if t.id not in resumed:
                        durations.append(took)
                    ran += 1
                    print(f"[grid] {t.id}: {r['score']['normalized_mean']:.1f} +- {r['score']['normalized_std']:.1f}"
                          f" after {r['updates']} updates ({took / 60:.1f} min)", flush=True)
                    if (Path(parked_root) / spec.name / t.id).exists():  # finished: the parked copy is stale
                        _drop_parked(Path(parked_root) / spec.name / t.id)
                except Exception as e:  # noqa: BLE001 - a failed trial is reported, the others go on
                    failed.append(t.id)
                    print(f"[grid] {t.id} FAILED: {error_line(e, last=True)}", flush=True)
            done = len(all_trials) - len(queue) - len(pending) - len(failed)
            print(_status(done, list(running), len(queue), durations, slots), flush=True)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        print(f"[grid] interrupted: {len(pending)} running trial(s) stopped at their last checkpoint; "
              "run the same command again to finish the rest", flush=True)
        raise
    finally:
        ray.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return {"done": len(all_trials) - len(failed), "ran": ran, "failed": failed}


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def cell_scores(spec: GridSpec, results_root: str | Path = RESULTS_ROOT) -> dict[tuple[str, str], list[float]]:
    """{(dataset, column): [score of each finished seed]} over the grid's trials, in grid order; a cell with
    no finished trial is an empty list (counted, never guessed)."""
    results_dir = Path(results_root) / spec.name
    cells: dict[tuple[str, str], list[float]] = {}
    for t in trials(spec):
        r = read_result(results_dir / f"{t.id}.json")
        cells.setdefault((t.dataset, t.column), [])
        if r is not None:
            cells[(t.dataset, t.column)].append(r["score"]["normalized_mean"])
    return cells


def mean_std(xs: list[float]) -> tuple[float | None, float | None]:
    """Mean and population std over seeds (std None for one seed: no spread measured; None, None for
    none)."""
    if not xs:
        return None, None
    return statistics.fmean(xs), statistics.pstdev(xs) if len(xs) > 1 else None


def mean_pm_std(xs: list[float], fmt: str = "{:.1f}") -> str:
    """"mean ± std" (:func:`mean_std`) of ``xs`` formatted with ``fmt``; the value alone for one (no spread
    to show). ``xs`` must not be empty."""
    if not xs:
        raise ValueError("mean_pm_std needs at least one value")
    m, sd = mean_std(xs)
    return fmt.format(m) if len(xs) == 1 else f"{fmt.format(m)} ± {fmt.format(sd)}"


def aggregate(spec: GridSpec, results_root: str | Path = RESULTS_ROOT, write: bool = True) -> tuple[str, list[dict]]:
    """Mean +- std over seeds of each (dataset, algo, variant): a Markdown table and CSV rows.

    Writes ``table.md`` and ``table.csv`` into the results folder (unless ``write`` is False); missing
    trials are counted, not guessed.
    """
    results_dir = Path(results_root) / spec.name
    cells = cell_scores(spec, results_root)
    names = columns(spec)
    rows, md = [], [f"| dataset | {' | '.join(names)} |", "|---" * (len(names) + 1) + "|"]
    for ds in spec.datasets:
        line = []
        for c in names:
            xs = cells.get((ds, c), [])
            mean, std = mean_std(xs)
            rows.append({"dataset": ds, "algo": c, "n": len(xs), "of": len(spec.seeds),
                         "mean": None if mean is None else round(mean, 2),
                         "std": None if std is None else round(std, 2)})
            line.append("—" if mean is None else f"{mean_pm_std(xs)} ({len(xs)}/{len(spec.seeds)})")
        md.append(f"| {ds} | {' | '.join(line)} |")
    text = (f"Normalised score (last point of the learning curve, {spec.eval_episodes} episodes), mean ± std "
            f"over seeds (the value alone for one; done/planned); {spec.preset} preset, {spec.updates} "
            f"updates.\n\n" + "\n".join(md) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["dataset", "algo", "n", "of", "mean", "std"])
    writer.writeheader()
    writer.writerows(rows)
    if write and results_dir.exists():
        atomic_write_bytes(results_dir / "table.md", text.encode())
        atomic_write_bytes(results_dir / "table.csv", buf.getvalue().encode())
    return text, rows


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: python -m cgm_lite grid SPEC")
