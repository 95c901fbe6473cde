"""Why does IQL collapse on halfcheetah-medium-expert? The grid's recipe against one change at a time.

In ``table3`` IQL rises to ~44 on halfcheetah-medium-expert by 5,000 updates, then falls to ~0-2 by
20,000, on both seeds. The lesson recipe differs from the published runs in a few ways that could
matter; this script trains IQL with the recipe and with each of them changed alone, and writes every
learning curve (the grid's: an evaluation every 2,500 updates, 10 episodes, reset seeds 100-109):

- ``cosine actor lr``: the policy's learning rate decays from 3e-4 to 0 over the run (the IQL paper's and
  CORL's schedule, there over 1M updates), ``iql.actor_schedule = "cosine"``;
- ``raw rewards``: no reward scaling (CORL's halfcheetah configs: ``normalize_reward: false``; the recipe
  scales them by 1000 / (max - min episode return), the IQL paper's);
- ``beta 1``: advantage weights exp(1 x A) instead of exp(3 x A) (less weight on the few best actions).

The recipe's runs are the grid's trials again (same seed, data and code path): ``same_as_table3`` says
whether their curve came out equal to the stored trial's. Each run trains in
``cache/iql_diagnosis/<variant>__seed<s>/`` and resumes from there; the store
(data/results/iql_diagnosis.json) is written after each run, and a run already in it is skipped.

    .venv/bin/python scripts/iql_diagnosis.py [--seeds 0 1] [--variants recipe "beta 1"] [--updates 20000]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cgm_lite.config import preset
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import dataset_arrays_hash, train_agent
from cgm_lite.utils import Stopwatch, write_result

ROOT = Path(__file__).resolve().parents[1]
DATASET = "halfcheetah-medium-expert"
EVAL_EVERY, EVAL_EPISODES = 2_500, 10  # the grid's (experiments/table3.toml)
VARIANTS = {
    "recipe": {},
    "cosine actor lr": {"iql": {"actor_schedule": "cosine"}},
    "raw rewards": {"iql": {"reward_scale": 1.0}},
    "beta 1": {"iql": {"beta": 1.0}},
}


def slug(variant: str) -> str:
    """The run folder's name of a variant: 'cosine actor lr' -> 'cosine-actor-lr'."""
    return variant.replace(" ", "-")


def same_as_table3(curve: list[dict], seed: int, arrays: str, results=ROOT / "data" / "results" / "table3") -> bool | None:
    """Whether a recipe run's curve equals the stored table3 trial's (None: no such trial, or one trained on
    other arrays: nothing to compare with)."""
    path = Path(results) / f"{DATASET}__iql__seed{seed}.json"
    if not path.exists():
        return None
    stored = json.loads(path.read_text())
    if stored.get("dataset_arrays") != arrays:
        return None
    key = lambda c: [(p["step"], p["normalized_mean"]) for p in c]  # noqa: E731
    return key(stored["curve"]) == key(curve)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), metavar="VARIANT")
    ap.add_argument("--updates", type=int, default=20_000)
    ap.add_argument("--cache", type=Path, default=ROOT / "cache" / "iql_diagnosis")
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "results" / "iql_diagnosis.json")
    args = ap.parse_args(argv)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {unknown}; valid: {', '.join(repr(v) for v in VARIANTS)}")
    if args.updates < EVAL_EVERY:
        ap.error(f"--updates must be >= {EVAL_EVERY} (one evaluation), got {args.updates}")
    if any(s < 0 for s in args.seeds):
        ap.error(f"--seeds must be >= 0, got {args.seeds}")
    store = json.loads(args.out.read_text()) if args.out.exists() else {"runs": []}
    ds = load_dataset(DATASET, progress=False)
    arrays = dataset_arrays_hash(ds)
    for variant in args.variants:
        for seed in args.seeds:
            key = {"variant": variant, "seed": seed, "updates": args.updates, "dataset_arrays": arrays}
            if any({k: r.get(k) for k in key} == key for r in store["runs"]):
                print(f"{variant}, seed {seed}: already in {args.out}", flush=True)
                continue
            clock = Stopwatch()
            cfg = preset("lesson", "iql").override(VARIANTS[variant]).override({"train": {"steps": args.updates}})
            res = train_agent(ds, "iql", cfg, seed=seed, out_dir=args.cache / f"{slug(variant)}__seed{seed}",
                              progress=False, eval_every=EVAL_EVERY, eval_episodes=EVAL_EPISODES)
            curve = [{"step": p["step"], "normalized_mean": round(p["normalized_mean"], 3)} for p in res.curve]
            scores = [p["normalized_mean"] for p in curve]
            store["runs"].append(key | {"changes": VARIANTS[variant], "curve": curve,
                                        "peak": round(max(scores), 3), "last": round(scores[-1], 3),
                                        "same_as_table3": same_as_table3(res.curve, seed, arrays) if variant == "recipe" else None,
                                        "times": clock.times()})
            write_result(args.out, {"what": f"IQL on {DATASET}: the grids' recipe against one change at a time "
                                            "(scripts/iql_diagnosis.py)", "dataset": DATASET,
                                    "evaluation": {"every": EVAL_EVERY, "episodes": EVAL_EPISODES, "reset_seeds": "100+"},
                                    "runs": store["runs"]})
            print(f"{variant:16s} seed {seed}: peak {max(scores):5.1f}, last {scores[-1]:5.1f}  "
                  f"{' '.join(f'{s:.0f}' for s in scores)}", flush=True)
    rows = [r for r in store["runs"] if r["dataset_arrays"] == arrays]
    for variant in dict.fromkeys(r["variant"] for r in rows):
        last = [r["last"] for r in rows if r["variant"] == variant]
        print(f"{variant:16s} last point {np.mean(last):5.1f} over {len(last)} seed(s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
