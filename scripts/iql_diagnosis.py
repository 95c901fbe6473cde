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
whether their curve came out equal to the stored trial's; ``weights`` where the final network's advantage
weights fall (:func:`weight_summary`) (``results.diagnosis_markdown`` tabulates the
store for README). Each run trains in
``cache/iql_diagnosis/<variant>__seed<s>/`` and resumes from there; the store
(data/results/iql_diagnosis.json) is written after each run, and a run already in it is skipped.

    .venv/bin/python scripts/iql_diagnosis.py [--seeds 0 1] [--variants recipe "beta 1"] [--updates 20000]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from cgm_lite.advantage.value import reward_scale_for
from cgm_lite.config import preset
from cgm_lite.data import load_dataset
from cgm_lite.data.regenerated import expert_start
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.experiments.pipeline import dataset_arrays_hash, load_agent, train_agent
from cgm_lite.experiments.results import IQL_DIAGNOSIS_FILE, RESULTS_ROOT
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


def weight_summary(agent, ds) -> dict:
    """Where a trained IQL agent's advantage weights exp(beta A), clipped at max_weight (the policy loss's),
    fall on the whole dataset: the share of their sum on the expert half (the recipe's second segment), the
    share carried by the top 1 % of transitions, and the fraction at the clip."""
    m = agent.model
    sampler = TransitionSampler(ds, 0, agent.normalizer, reward_scale_for(m.iql.reward_scale, ds))
    with torch.no_grad():
        _, adv = m.value_loss(sampler.batch(np.arange(len(ds))))
        w = torch.exp(m.iql.beta * adv).clamp(max=m.iql.max_weight).double().numpy()
    n_medium = expert_start(ds)
    top = np.sort(w)[::-1][:max(1, len(w) // 100)]
    return {"expert_share": round(float(w[n_medium:].sum() / w.sum()), 3),
            "top_1pct_share": round(float(top.sum() / w.sum()), 3),
            "at_clip": round(float(np.mean(w >= m.iql.max_weight)), 4)}


def same_as_table3(curve: list[dict], seed: int, arrays: str, results=RESULTS_ROOT / "table3") -> bool | None:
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
    ap.add_argument("--out", type=Path, default=IQL_DIAGNOSIS_FILE)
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
            folder = args.cache / f"{slug(variant)}__seed{seed}"
            res = train_agent(ds, "iql", cfg, seed=seed, out_dir=folder, progress=False, eval_every=EVAL_EVERY,
                              eval_episodes=EVAL_EPISODES)
            curve = [{"step": p["step"], "normalized_mean": round(p["normalized_mean"], 3)} for p in res.curve]
            scores = [p["normalized_mean"] for p in curve]
            weights = weight_summary(load_agent(folder / "checkpoint.pt"), ds)
            store["runs"].append(key | {"changes": VARIANTS[variant], "curve": curve, "weights": weights,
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
        top = [r["weights"]["top_1pct_share"] for r in rows if r["variant"] == variant and "weights" in r]
        print(f"{variant:16s} last point {np.mean(last):5.1f} over {len(last)} seed(s); the top 1 % of "
              f"transitions carry {', '.join(f'{t:.0%}' for t in top) or '?'} of the final weights", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
