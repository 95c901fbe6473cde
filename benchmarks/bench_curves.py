"""Issue #17: do the faster training paths learn the same? Learning curves of the plain path ("old":
fp32, torch's dropout, the plain equations: ``--no-bf16 --no-model.fast``) and today's default ("new":
bf16 autocast, cheap dropout masks, the CPU speed paths) on one dataset, a few seeds each.

Each run is the ``train`` command itself (resumable: rerunning this script continues where it stopped),
in ``--root``; the curves (normalised score every ``--eval-every`` updates, 10 episodes, seeds 100-109),
the mean training loss over the last 500 updates and the CPU time are collected into
benchmarks/results/curves.json and drawn in benchmarks/results/curves.png.

    .venv/bin/python benchmarks/bench_curves.py            # cgm, hopper-medium-replay, 10k updates, seeds 0 1
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

import torch

from cgm_lite.utils import write_result

HERE = Path(__file__).parent
PATHS = {"old": ["--no-bf16", "--no-model.fast"], "new": []}


def run_dir(root: Path, algo: str, path: str, seed: int) -> Path:
    return root / f"{algo}-{path}-seed{seed}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="hopper-medium-replay")
    ap.add_argument("--algo", default="cgm")
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--eval-every", type=int, default=2500)
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1])
    ap.add_argument("--root", type=Path, default=Path("cache/bench_curves"))
    ap.add_argument("--out", type=Path, default=HERE / "results" / "curves.json")
    args = ap.parse_args(argv)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    runs = []
    for seed in args.seeds:
        for path, flags in PATHS.items():
            out = run_dir(args.root, args.algo, path, seed)
            cmd = [sys.executable, "-m", "cgm_lite", "train", "--dataset", args.dataset, "--algo", args.algo,
                   "--steps", str(args.steps), "--seed", str(seed), "--eval-every", str(args.eval_every),
                   "--out", str(out), *flags]
            print("==", " ".join(cmd[1:]), flush=True)
            subprocess.run(cmd, check=True, env=env)
            state = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=True)
            runs.append({"path": path, "seed": seed, "flags": flags, "updates": state["step"],
                         "loss_last_500": round(statistics.fmean(state["losses"][-500:]), 5),
                         "cpu_seconds": round(state["clock"]["cpu_seconds"], 1),
                         "curve": [{k: p[k] for k in ("step", "normalized_mean", "normalized_std", "cpu_seconds")}
                                   for p in state["curve"]]})
    summary = {}
    for path in PATHS:
        mine = [r for r in runs if r["path"] == path]
        summary[path] = {"loss_last_500_mean": round(statistics.fmean(r["loss_last_500"] for r in mine), 5),
                         "final_score_mean": round(statistics.fmean(r["curve"][-1]["normalized_mean"] for r in mine), 2),
                         "cpu_seconds_mean": round(statistics.fmean(r["cpu_seconds"] for r in mine), 1)}
    print(summary)
    write_result(args.out, {"what": "learning curves of the old and the new training path",
                            "dataset": args.dataset, "algo": args.algo, "steps": args.steps,
                            "eval_every": args.eval_every, "eval_episodes": 10, "paths": PATHS,
                            "runs": runs, "summary": summary})
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for r in runs:
        xs = [p["step"] for p in r["curve"]]
        ys = [p["normalized_mean"] for p in r["curve"]]
        ax.plot(xs, ys, "-o" if r["path"] == "new" else "--s", color="C0" if r["path"] == "new" else "C1",
                label=f"{r['path']} seed {r['seed']}", alpha=0.8)
    ax.set(xlabel="updates", ylabel="normalised score (10 episodes)",
           title=f"{args.algo} on {args.dataset}: old vs new training path")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=110)
    print("wrote", args.out, args.out.with_suffix(".png"))


if __name__ == "__main__":
    main()
