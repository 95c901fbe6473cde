"""Time one training update of CGM, DT and BC at lesson and paper size, fp32 and bf16 autocast.

An update = zero_grad, loss (Eq. 16) on a batch of 64 windows of K=20 (Hopper sizes: obs 11, act 3,
a quarter of the windows left-padded), backward, grad-norm clip 0.25, AdamW step: the paper's settings.
Reports the median milliseconds over ``--updates`` updates after ``--warmup`` updates, and CGM / DT at
equal width. Writes benchmarks/results/mdi_update.json.

    .venv/bin/python benchmarks/bench_mdi_update.py            # --threads 1 by default
"""
from __future__ import annotations

import argparse
import contextlib
import os
import platform
import statistics
import time
from pathlib import Path

import torch

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.config import preset
from cgm_lite.mdi.cgm import CGM, count_parameters
from cgm_lite.utils import atomic_write_json, set_seed
from cgm_lite.mdi.windows import WindowBatch

MODELS = {"CGM": CGM, "DT": DecisionTransformer, "BC": BCPolicy}
OUT = Path(__file__).parent / "results" / "mdi_update.json"


def synthetic_batch(cfg, batch_size: int = 64) -> WindowBatch:
    g = torch.Generator().manual_seed(0)
    B, K = batch_size, cfg.context
    mask = torch.ones(B, K, dtype=torch.bool)
    for b in range(B // 4):                      # a quarter of the windows start mid-window
        mask[b, : int(torch.randint(1, K, (1,), generator=g))] = False
    starts = (~mask).sum(1, keepdim=True)
    timesteps = (torch.arange(K) - starts).clamp(min=0) + 100 * (starts == 0)
    m = mask.unsqueeze(-1)
    return WindowBatch(states=torch.randn(B, K, cfg.obs_dim, generator=g) * m,
                       actions=(torch.rand(B, K, cfg.act_dim, generator=g) * 2 - 1) * m,
                       cond=torch.randn(B, K, generator=g) * mask, mask=mask, timesteps=timesteps,
                       index=torch.zeros(B, K, dtype=torch.long))


def make_update(model, batch, dtype: str):
    """One training step of ``model`` on ``batch``, as a closure (AdamW, grad-norm clip 0.25)."""
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-4)
    model.train()

    def update():
        ctx = torch.autocast("cpu", dtype=torch.bfloat16) if dtype == "bf16" else contextlib.nullcontext()
        with ctx:
            loss = model.loss(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 0.25)
        opt.step()
    return update


def time_round_robin(updates: dict, warmup: int, rounds: int) -> dict[str, list[float]]:
    """Milliseconds per update of each model, the models taking turns (rotating order) every round.

    Interleaving puts the models under the same background load, so their ratio is fairer than
    timing one model after the other on a busy machine.
    """
    names = list(updates)
    for _ in range(warmup):
        for name in names:
            updates[name]()
    times = {name: [] for name in names}
    for r in range(rounds):
        for name in names[r % len(names):] + names[:r % len(names)]:
            t0 = time.perf_counter()
            updates[name]()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    rows = []
    for size in ("lesson", "paper"):
        cfg = preset(size).model.sized(11, 3)
        batch = synthetic_batch(cfg, args.batch)
        for dtype in ("fp32", "bf16"):
            models, updates = {}, {}
            for name, cls in MODELS.items():
                set_seed(0)
                models[name] = cls(cfg)
                updates[name] = make_update(models[name], batch, dtype)
            times = time_round_robin(updates, args.warmup, args.updates)
            for name, model in models.items():
                t = times[name]
                row = {"model": name, "size": size, "dtype": dtype, "params": count_parameters(model),
                       "ms_median": round(statistics.median(t), 3), "ms_min": round(min(t), 3),
                       "ms_max": round(max(t), 3)}
                rows.append(row)
                print(f"{size:6s} {dtype} {name:3s} {row['params']:8d} params  median "
                      f"{row['ms_median']:8.2f} ms  (min {row['ms_min']:.2f}, max {row['ms_max']:.2f})",
                      flush=True)
    ratios = {}
    for size in ("lesson", "paper"):
        for dtype in ("fp32", "bf16"):
            ms = {r["model"]: r["ms_median"] for r in rows if r["size"] == size and r["dtype"] == dtype}
            ratios[f"{size}/{dtype}"] = round(ms["CGM"] / ms["DT"], 3)
    print("CGM / DT:", ratios)
    result = {"what": "ms per training update (median), batch of windows, AdamW + clip 0.25",
              "method": "the three models of a (size, dtype) take turns every round, in rotating order, so "
                        "background load on this shared machine hits them alike; ratio = median / median",
              "batch_size": args.batch, "context": 20, "obs_dim": 11, "act_dim": 3,
              "warmup": args.warmup, "updates": args.updates, "torch_threads": torch.get_num_threads(),
              "machine": {"platform": platform.platform(), "processor": _cpu_name(),
                          "python": platform.python_version(), "torch": torch.__version__,
                          "cpus": os.cpu_count(), "load_average_1_5_15min_before": load_before,
                          "load_average_1_5_15min_after": os.getloadavg()},
              "configs": {s: preset(s).model.sized(11, 3).to_dict() for s in ("lesson", "paper")},
              "results": rows, "ratio_cgm_over_dt": ratios, "target_ratio": 1.2}
    atomic_write_json(args.out, result)
    print(f"wrote {args.out}")


def _cpu_name() -> str:
    with contextlib.suppress(OSError):
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


if __name__ == "__main__":
    main()
