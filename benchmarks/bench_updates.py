"""Table 4 of the paper, here: the time of one training update of every algorithm of the registry
(CGM, CGM No-AE, DT, ACT-style, BC, RvS, IQL, CQL) at the lesson and paper sizes, fp32 and bf16 autocast,
with the ratios CGM / DT and CGM / ACT the paper's runtime comparison is about.

An update is the training loop's own ``update_step`` (loss, backward, the recipe's clipping, AdamW, the
Polyak targets) with the settings ``train`` uses (``preset(size, algo)``: batch size, clipping), on a
synthetic batch of Hopper's sizes (obs 11, act 3): windows of 20 steps, a quarter left-padded, for the
sequence models; transitions for the MLP agents. The algorithms of one (size, dtype) take turns every
round, in rotating order, so background load on this shared machine hits them alike. Reports the median
milliseconds per update and the seconds per 1k updates. Writes benchmarks/results/updates.json.

    .venv/bin/python benchmarks/bench_updates.py            # --threads 1 by default
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from cgm_lite.agents.registry import ALGOS, build_model, probe_batch
from cgm_lite.config import preset
from cgm_lite.experiments.train import make_optimizer, update_step
from cgm_lite.mdi.cgm import count_parameters
from cgm_lite.utils import set_seed, write_result

OUT = Path(__file__).parent / "results" / "updates.json"
OBS, ACT = 11, 3


def make_update(algo: str, size: str, bf16: bool | str):
    cfg = preset(size, algo).override({"train": {"bf16": bf16}})
    set_seed(0)
    model = build_model(algo, cfg, OBS, ACT).train()
    opt, sched = make_optimizer(model, cfg.train)
    batch = probe_batch(ALGOS[algo].batches, cfg.train.batch_size, cfg.model.context, OBS, ACT)
    return model, cfg, lambda: update_step(model, batch, opt, sched, cfg.train)


def time_round_robin(updates: dict, warmup: int, rounds: int) -> dict[str, list[float]]:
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
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--updates", type=int, default=50)
    ap.add_argument("--algos", nargs="*", default=list(ALGOS))
    ap.add_argument("--sizes", nargs="*", default=["lesson", "paper"])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = []
    for size in args.sizes:
        for dtype in ("fp32", "bf16"):
            made = {a: make_update(a, size, dtype == "bf16") for a in args.algos}
            times = time_round_robin({a: m[2] for a, m in made.items()}, args.warmup, args.updates)
            for algo, (model, cfg, _) in made.items():
                t = times[algo]
                row = {"algo": algo, "size": size, "dtype": dtype, "params": count_parameters(model),
                       "batch_size": cfg.train.batch_size, "ms_median": round(statistics.median(t), 2),
                       "ms_min": round(min(t), 2), "s_per_1k_updates": round(statistics.median(t), 1)}
                rows.append(row)
                print(f"{size:6s} {dtype} {algo:9s} {row['params']:8d} params  batch {row['batch_size']:5d}  "
                      f"median {row['ms_median']:8.2f} ms/update", flush=True)
    ratios = {}
    for size in args.sizes:
        for dtype in ("fp32", "bf16"):
            ms = {r["algo"]: r["ms_median"] for r in rows if r["size"] == size and r["dtype"] == dtype}
            if {"cgm", "dt", "act"} <= ms.keys():
                ratios[f"{size}/{dtype}"] = {"cgm/dt": round(ms["cgm"] / ms["dt"], 3),
                                             "cgm/act": round(ms["cgm"] / ms["act"], 3)}
    print("ratios:", ratios)
    write_result(args.out, {
        "what": "ms per training update (median) of every registered algorithm: update_step with its recipe",
        "method": "the algorithms of a (size, dtype) take turns every round, in rotating order; "
                  "ratio = median / median; s_per_1k_updates = ms_median (1000 updates x ms / 1000)",
        "obs_dim": OBS, "act_dim": ACT, "warmup": args.warmup, "updates": args.updates,
        "results": rows, "ratios": ratios,
        "paper_claim": "Table 4: CGM slower than DT, faster than ACT"})


if __name__ == "__main__":
    main()
