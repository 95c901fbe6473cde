"""Why did the shipped BC score 1.5 on hopper-medium-replay? One factor at a time, from the old settings.

The first shipped BC trained with the sequence models' lesson settings: batches of 64, lr 1e-3 with a
200-step warm-up, weight decay 1e-4, gradient-norm clip 0.25, dropout 0.1, bf16, 5000 updates. The
standard recipe (CORL) is batches of 256, Adam 3e-4, no clip, no dropout. This script trains BC with the
old settings, then with each one changed to the recipe's alone, then with the recipe, and writes the
normalised scores (10 episodes, seeds 100-109) to data/results/bc_diagnosis.json.

    .venv/bin/python scripts/bc_diagnosis.py [--steps 5000] [--seeds 0 1 2]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from cgm_lite.config import preset
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import EVAL_SEED, load_agent, train_agent
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.utils import Stopwatch, write_result

ROOT = Path(__file__).resolve().parents[1]
OLD = {"train": {"batch_size": 64, "lr": 1e-3, "warmup_steps": 200, "weight_decay": 1e-4, "grad_clip": 0.25,
                 "bf16": True}, "mlp": {"dropout": 0.1}}
RECIPE = preset("lesson", "bc")
VARIANTS = {
    "old settings": OLD,
    "no clip": {"train": OLD["train"] | {"grad_clip": None}, "mlp": OLD["mlp"]},
    "batch 256": {"train": OLD["train"] | {"batch_size": 256}, "mlp": OLD["mlp"]},
    "lr 3e-4, no warm-up": {"train": OLD["train"] | {"lr": 3e-4, "warmup_steps": 0}, "mlp": OLD["mlp"]},
    "no dropout": {"train": OLD["train"], "mlp": {"dropout": 0.0}},
    "fp32": {"train": OLD["train"] | {"bf16": False}, "mlp": OLD["mlp"]},
    "recipe (CORL)": {},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="hopper-medium-replay")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "results" / "bc_diagnosis.json")
    args = ap.parse_args(argv)
    ds = load_dataset(args.dataset)
    rows = []
    for name, changes in VARIANTS.items():
        scores, clock = [], Stopwatch()
        for seed in args.seeds:
            cfg = RECIPE.override(changes).override({"train": {"steps": args.steps}})
            with tempfile.TemporaryDirectory() as tmp:
                train_agent(ds, "bc", cfg, seed=seed, out_dir=tmp, progress=False)
                res = evaluate(load_agent(Path(tmp) / "checkpoint.pt"), episodes=10, seed=EVAL_SEED)
            scores.append(float(res.normalized.mean()))
        rows.append({"variant": name, "changes": changes, "scores": [round(s, 2) for s in scores],
                     "mean": round(float(np.mean(scores)), 2), "std": round(float(np.std(scores)), 2),
                     "cpu_seconds": clock.cpu_seconds})
        print(f"{name:22s} {np.mean(scores):6.1f} +- {np.std(scores):5.1f}   {scores}", flush=True)
    write_result(args.out, {"what": "BC on " + args.dataset + ": old shipped settings vs the recipe, one factor "
                            "at a time", "updates": args.steps, "seeds": args.seeds, "episodes": 10,
                            "evaluation_seeds": f"{EVAL_SEED}-{EVAL_SEED + 9}", "results": rows})


if __name__ == "__main__":
    main()
