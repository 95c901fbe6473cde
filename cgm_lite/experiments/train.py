"""The training loop of every algorithm: AdamW, linear warm-up, grad clipping, bf16, checkpoints, exact
resume, learning curves.

    cfg = preset("lesson")
    model = CGM(cfg.model.sized(obs_dim, act_dim))
    sampler = WindowSampler(dataset, cond=ae.advantages, context=20)
    result = train(model, sampler, cfg.train, seed=0, out_dir="runs/cgm")

Every ``checkpoint_every`` updates (and on Ctrl-C or a kill, once the update under way is whole, and at the
end) ``out_dir/checkpoint.pt`` is written
atomically with everything a resume needs: model and optimiser weights, the warm-up schedule, the
sampler's numpy RNG and torch's RNG (dropout). Calling ``train`` again on the same ``out_dir`` continues
from there, and ends with exactly the weights of an uninterrupted run with the same seed.
``extra`` (a dict of tensors / numbers / strings) is stored alongside: the rollout stage keeps there
what it needs at test time (state statistics, the predictor, the return target).
"""
from __future__ import annotations

import copy
import io
import math
import signal
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from cgm_lite.config import SCHEDULES, RunConfig, TrainConfig
from cgm_lite.utils import atomic_write_bytes, check_arg, choose_bf16, error_line, progress_bar

CHECKPOINT_FORMAT = "cgm_lite-checkpoint-3"  # 3: every algorithm of the registry, learning curves


def cosine_factor(step: int, steps: int) -> float:
    """The cosine schedule's factor on a learning rate after ``step`` of ``steps`` updates:
    (1 + cos(pi t / T)) / 2, from 1 to 0 at t = T (and 0 after; torch's CosineAnnealingLR, eta_min 0)."""
    return 0.5 * (1.0 + math.cos(math.pi * min(step, steps) / max(steps, 1)))


def make_optimizer(model: torch.nn.Module, cfg: TrainConfig):
    """AdamW with the paper's betas and weight decay, and a linear warm-up to ``cfg.lr``.

    A model with several networks may say how their learning rates relate: ``model.optimizer_groups()``
    returns ``[{"params": ..., "lr_scale": 0.1, "schedule": "cosine"}, ...]`` (CQL's slower actor; IQL's
    decaying one): a group's rate is ``cfg.lr`` x its scale x the warm-up, and x :func:`cosine_factor` over
    ``cfg.steps`` for a "cosine" group. The default is one constant group.
    """
    groups = model.optimizer_groups() if hasattr(model, "optimizer_groups") else [{"params": model.parameters()}]
    schedules = [check_arg("schedule", g.get("schedule", "constant"), choices=SCHEDULES) for g in groups]
    groups = [{"params": list(g["params"]), "lr": cfg.lr * g.get("lr_scale", 1.0)} for g in groups]
    # fused: one kernel over all the weights (the same update as the per-tensor loop, to rounding; ~4x less
    # time in the optimiser step at the lesson size here, benchmarks/bench_throughput.py)
    opt = torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay, fused=True)
    warm = max(cfg.warmup_steps, 1)

    def factor(schedule: str):
        cosine = schedule == "cosine"
        return lambda s: min(1.0, (s + 1) / warm) * (cosine_factor(s, cfg.steps) if cosine else 1.0)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, [factor(s) for s in schedules])
    return opt, sched


def update_step(model: torch.nn.Module, batch, opt, sched, cfg: TrainConfig) -> torch.Tensor:
    """One update: ``model.loss(batch)`` (under bf16 autocast where ``cfg.bf16`` is True, or "auto" on a CPU
    with bf16 units: :func:`cgm_lite.utils.choose_bf16`), backward, gradient-norm clip, optimiser and
    schedule step, then ``model.after_update()`` if the model has one (Polyak targets).
    Returns the loss (detached)."""
    bf16 = cfg.bf16 if isinstance(cfg.bf16, bool) else choose_bf16(cfg.bf16)[0]
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        loss = model.loss(batch)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.grad_clip is not None:
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
    opt.step()
    sched.step()
    if hasattr(model, "after_update"):
        model.after_update()
    return loss.detach()


def seconds_per_update(model: torch.nn.Module, batch, cfg: TrainConfig, updates: int = 8, warmup: int = 2) -> float:
    """Wall seconds one update of ``model`` on ``batch`` takes on this machine in ``cfg``'s precision (the
    median of ``updates`` timed updates after ``warmup``), measured on a copy: ``model`` and the RNGs are
    left as they were. The pipeline's time-left display estimates its training stage from it."""
    check_arg("updates", updates, integer=True, lo=1)
    probe, rng = copy.deepcopy(model), torch.get_rng_state()
    opt, sched = make_optimizer(probe, cfg)
    probe.train()
    times = []
    try:
        for i in range(warmup + updates):
            t = time.perf_counter()
            update_step(probe, batch, opt, sched, cfg)
            if i >= warmup:
                times.append(time.perf_counter() - t)
    finally:
        torch.set_rng_state(rng)
    return float(np.median(times))


def save_checkpoint(path: str | Path, model, opt, sched, sampler, step: int, cfg: TrainConfig, seed: int,
                    losses: list[float], extra: dict | None = None, curve: list | None = None,
                    clock: dict | None = None, precision: dict | None = None) -> Path:
    """Write a resumable checkpoint atomically (loadable with ``torch.load(weights_only=True)``).
    ``precision``: the run's chosen precision, {"bf16": bool, "why": str} (:func:`run_precision`)."""
    state = {"format": CHECKPOINT_FORMAT, "step": int(step), "train_config": asdict(cfg), "seed": int(seed),
             "precision": dict(precision or run_precision(cfg)),
             "model_class": type(model).__name__,
             "model_config": model.cfg.to_dict() if hasattr(model, "cfg") else {},
             "model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
             "rng": {"numpy": sampler.rng.bit_generator.state, "torch": torch.get_rng_state()},
             "losses": [float(x) for x in losses], "extra": extra or {}, "curve": list(curve or []),
             "clock": dict(clock or {"seconds": 0.0, "cpu_seconds": 0.0})}
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint safely; a missing, truncated or foreign file raises a clear ValueError."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated zip, not a torch file, unsafe pickle...
        raise ValueError(f"{path} is not a readable cgm_lite checkpoint ({type(e).__name__}: "
                         f"{error_line(e, limit=200)})") from e
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a cgm_lite checkpoint (format "
                         f"{state.get('format') if isinstance(state, dict) else type(state).__name__!r}, "
                         f"expected {CHECKPOINT_FORMAT!r})")
    return state


def run_precision(cfg: TrainConfig, state: dict | None = None) -> dict:
    """The precision a run trains in, {"bf16": bool, "why": str}: the one its checkpoint ``state`` records (a
    resumed run keeps what it started with, on any machine), else :func:`cgm_lite.utils.choose_bf16` of
    ``cfg.bf16`` on this machine. A checkpoint written before the rule recorded it had a True / False
    setting, which is what it trained in."""
    if state is not None:
        if isinstance(state.get("precision"), dict):
            return {"bf16": bool(state["precision"]["bf16"]),
                    "why": f"{state['precision']['why']}, kept from the checkpoint"}
        saved = (state.get("train_config") or {}).get("bf16", False)
        if isinstance(saved, bool):
            return {"bf16": saved, "why": f"{'bf16 autocast' if saved else 'fp32'}, as the checkpoint trained"}
    use, why = choose_bf16(cfg.bf16)
    return {"bf16": use, "why": why}


def peek_precision(cfg: TrainConfig, out_dir: str | Path | None) -> dict:
    """:func:`run_precision` of the run that ``train(..., out_dir=out_dir)`` would start or resume: what a
    command says on its first line, before any work."""
    ckpt = Path(out_dir) / "checkpoint.pt" if out_dir is not None else None
    state = None
    if ckpt is not None and ckpt.exists():
        try:
            state = load_checkpoint(ckpt)
        except ValueError:
            state = None  # train() itself names what is wrong with it
    return run_precision(cfg, state)


def check_compatible(state: dict, model, what: str = "checkpoint") -> None:
    """Raise ValueError listing what differs between a checkpoint's model and ``model``."""
    diffs = []
    if state["model_class"] != type(model).__name__:
        diffs.append(f"model class {state['model_class']} != {type(model).__name__}")
    mine = model.cfg.to_dict() if hasattr(model, "cfg") else {}
    for k in sorted(set(mine) | set(state["model_config"])):
        if mine.get(k) != state["model_config"].get(k):
            diffs.append(f"{k}: {state['model_config'].get(k)!r} in the {what}, {mine.get(k)!r} here")
    if diffs:
        raise ValueError(f"the {what} was made for another model: " + "; ".join(diffs))


# settings a resumed run may change: how long it trains, how often it saves and reports
RESUMABLE_CHANGES = {("train", "steps"), ("train", "checkpoint_every"), ("train", "log_every")}


def check_same_settings(saved: dict, given: dict, ckpt) -> None:
    """Refuse to resume a run with other settings, other data or another evaluation than it started with
    (``saved`` and ``given``: the checkpoint's ``extra`` and this call's). A longer run is allowed; any
    other change is refused, also in a section the algorithm does not read (the check does not guess).
    A setting the checkpoint does not record was added to the code after it was written: the run had
    that setting's default (``RunConfig.from_dict`` reads it so), so only another value is a change."""
    diffs = []
    run_s, run_g = saved.get("run_config") or {}, given.get("run_config") or {}
    defaults = RunConfig().to_dict()
    for sec, fields_ in run_g.items():
        if isinstance(fields_, dict) and isinstance(run_s.get(sec), dict):
            had = defaults.get(sec, {}) | run_s[sec]
            diffs += [f"{sec}.{k}: {had.get(k)!r} in the checkpoint, {v!r} now" for k, v in fields_.items()
                      if (sec, k) not in RESUMABLE_CHANGES and had.get(k) != v]
    for key in ("dataset_fingerprint", "dataset_arrays", "evaluation"):  # each: where both record it
        if key in saved and key in given and saved[key] != given[key]:
            diffs.append(f"{key}: {saved[key]!r} in the checkpoint, {given[key]!r} now")
    if diffs:
        raise ValueError(f"{ckpt} was trained with other settings (" + "; ".join(diffs) + "): resume it with "
                         "the same ones or choose another out_dir (nothing is overwritten)")


class HeldSignals:
    """While active, SIGINT and SIGTERM do not interrupt: they are noted, and :meth:`check` raises
    KeyboardInterrupt at the next safe point (the end of an update). An update interrupted half-way would
    leave the weights of step t with the random-number state of step t+1, and a resume would then drift
    from an uninterrupted run; held, the checkpoint written on the interrupt is that of a whole update. A
    second signal while one is pending interrupts at once. Outside the main thread (where Python cannot
    set handlers) it holds nothing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.pending: int | None = None
        self.active = threading.current_thread() is threading.main_thread()
        self.previous: dict = {}

    def _note(self, signum, frame):
        if self.pending is not None:
            raise KeyboardInterrupt(f"signal {signum}")
        self.pending = signum

    def __enter__(self):
        if self.active:
            self.previous = {sig: signal.signal(sig, self._note) for sig in self.SIGNALS}
        return self

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}
        return False

    def check(self) -> None:
        """Raise KeyboardInterrupt if a signal arrived while held."""
        if self.pending is not None:
            signum, self.pending = self.pending, None
            raise KeyboardInterrupt(f"signal {signum}")


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


@dataclass
class TrainResult:
    steps: int
    losses: list[float]
    seconds: float                 # wall time of this call
    checkpoint: Path | None
    curve: list = field(default_factory=list)  # the evaluations along the run (see train's ``evaluate``)
    precision: dict = field(default_factory=dict)  # {"bf16": bool, "why": str}: what the run trained in


def train(model: torch.nn.Module, sampler, cfg: TrainConfig, seed: int = 0, out_dir: str | Path | None = None,
          resume: bool = True, progress: bool = True, extra: dict | None = None,
          stop_after: int | None = None, evaluate=None, eval_every: int = 0) -> TrainResult:
    """Minimise ``model.loss(batch)`` (Eq. 16 for CGM) over batches drawn by ``sampler``.

    ``out_dir``: where ``checkpoint.pt`` lives (None: no checkpoints). ``resume``: continue from an
    existing checkpoint there (its model must match ``model``). ``stop_after``: stop after this many
    updates of *this call* (as an interruption would), keeping the checkpoint: used by the tests.
    A model may define ``after_update()`` (run after every optimiser step: Polyak targets).
    ``evaluate(model, step) -> dict``, called every ``eval_every`` updates and after the last one (when
    ``eval_every`` > 0), gives
    the learning curve: each point gets ``step``, ``seconds`` and ``cpu_seconds`` of training so far
    and is stored in the checkpoint, so a resumed run ends with the same curve.
    ``cfg.bf16`` "auto" is decided once, when the run starts (:func:`run_precision`), and recorded in the
    checkpoint: a resumed run trains in the precision it started with.
    """
    if not isinstance(cfg, TrainConfig):
        raise ValueError(f"cfg must be a TrainConfig, got {type(cfg).__name__}")
    torch.manual_seed(seed)
    sampler.rng = np.random.default_rng(seed)
    opt, sched = make_optimizer(model, cfg)
    step, losses, curve, clock = 0, [], [], {"seconds": 0.0, "cpu_seconds": 0.0}
    ckpt = Path(out_dir) / "checkpoint.pt" if out_dir is not None else None
    state = None
    if ckpt is not None and ckpt.exists():
        if not resume:
            raise ValueError(f"{ckpt} exists: pass resume=True to continue it or choose another out_dir "
                             "(nothing is overwritten)")
        state = load_checkpoint(ckpt)
        check_compatible(state, model)
        check_same_settings(state["extra"], extra or {}, ckpt)
        if state.get("seed", seed) != seed:
            raise ValueError(f"{ckpt} was trained with seed {state['seed']}, not {seed}: resume it with "
                             "the same seed or choose another out_dir (nothing is overwritten)")
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        sampler.rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])
        step, losses = state["step"], list(state["losses"])
        curve, clock = list(state.get("curve", [])), dict(state.get("clock", clock))
    precision = run_precision(cfg, state)
    run_cfg = replace(cfg, bf16=precision["bf16"])  # what each update uses
    model.train()
    t0, c0, done_here = time.time(), time.process_time(), 0
    base = dict(clock)
    bar = progress_bar(cfg.steps, step, f"training {type(model).__name__}", disable=not progress)

    spent = {"seconds": 0.0, "cpu_seconds": 0.0}  # evaluation time of this call: not training time

    def tick():  # training time so far, this call included
        clock["seconds"] = base["seconds"] + time.time() - t0 - spent["seconds"]
        clock["cpu_seconds"] = base["cpu_seconds"] + time.process_time() - c0 - spent["cpu_seconds"]

    def save():
        tick()
        if ckpt:
            save_checkpoint(ckpt, model, opt, sched, sampler, step, cfg, seed, losses, extra, curve, clock,
                            precision)

    def point():
        model.eval()
        tick()
        w, c = time.time(), time.process_time()
        result = evaluate(model, step)
        spent["seconds"] += time.time() - w
        spent["cpu_seconds"] += time.process_time() - c
        curve.append({"step": step, **result, "seconds": round(clock["seconds"], 2),
                      "cpu_seconds": round(clock["cpu_seconds"], 2)})
        model.train()
        bar.set_postfix(score=result.get("normalized_mean"))

    held = HeldSignals()
    on_term = signal.getsignal(signal.SIGTERM) if held.active else None
    if held.active:  # a kill (SIGTERM) saves and stops like Ctrl-C
        signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        due = evaluate is not None and eval_every and step and step % eval_every == 0
        if due and (not curve or curve[-1]["step"] != step):
            point()  # an interruption during this point's evaluation saved the step without it
        while step < cfg.steps and (stop_after is None or done_here < stop_after):
            with held:  # a signal during the update takes effect once the update is whole
                loss = update_step(model, sampler.sample(cfg.batch_size), opt, sched, run_cfg)
                step, done_here = step + 1, done_here + 1
                losses.append(float(loss.detach()))
            held.check()
            bar.update(1)
            if step % cfg.log_every == 0:
                bar.set_postfix(loss=f"{np.mean(losses[-cfg.log_every:]):.4f}")
            if evaluate is not None and eval_every and (step % eval_every == 0 or step == cfg.steps):
                point()
            if step % cfg.checkpoint_every == 0:
                save()
    except KeyboardInterrupt:
        with held:  # the checkpoint is written whole, whatever arrives meanwhile
            save()
        bar.close()
        print(f"interrupted at step {step}; checkpoint saved to {ckpt} (run again to resume)"
              if ckpt else f"interrupted at step {step} (no out_dir: nothing saved)")
        raise
    finally:
        if held.active:
            signal.signal(signal.SIGTERM, on_term)
    bar.close()
    save()
    model.eval()
    return TrainResult(step, losses, time.time() - t0, ckpt, curve, precision)
