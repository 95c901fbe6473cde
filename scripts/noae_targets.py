"""Issue #19: is the No-AE collapse on walker2d-medium-replay the method or a defect? Evaluate
return-conditioned agents with the test-time target at several quantiles of the data's episode returns
(and the standard target of cgm_lite.experiments.pipeline.TARGET_RETURN), and compare the conditioning
seen in training with the one fed at test time.

    python scripts/noae_targets.py CHECKPOINT [CHECKPOINT ...] [--episodes 10]

For each checkpoint (a cgm-noae or dt run): the normalised score and episode length per target (10
episodes, reset seeds 100-109), the distribution of the training windows' returns-to-go (what the network
saw, divided by 1000 as it sees them) against the test targets. Writes data/results/noae_targets.json and
data/results/noae_targets.png.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.agents.registry import RTG_SCALE
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import EVAL_SEED, TARGET_RETURN, load_agent
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.utils import write_result

ROOT = Path(__file__).resolve().parents[1]
QUANTILES = (0.5, 0.75, 0.9, 0.99, 1.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "results" / "noae_targets.json")
    args = ap.parse_args(argv)
    runs, data_cache = [], {}
    for ckpt in args.checkpoints:
        agent = load_agent(ckpt)
        name = agent.info.get("dataset") or agent.info["env_id"]
        if name not in data_cache:
            ds = load_dataset(name)
            rtg = returns_to_go(ds.rewards, ds.terminals, ds.timeouts)
            data_cache[name] = (ds, rtg)
        ds, rtg = data_cache[name]
        ep = ds.episode_returns()
        targets = {f"episode-return q{q:g}": float(np.quantile(ep, q)) for q in QUANTILES}
        targets["standard"] = float(TARGET_RETURN[ds.env_id])
        rows = []
        for label, target in targets.items():
            agent.target_return = target
            s = evaluate(agent, episodes=args.episodes, seed=EVAL_SEED).summary()
            rows.append({"target": label, "target_return": round(target, 1),
                         "normalized_mean": round(s["normalized_mean"], 2),
                         "normalized_std": round(s["normalized_std"], 2), "length_mean": s["length_mean"]})
            print(f"{agent.algo:9s} {name}: target {label:22s} {target:8.1f} -> normalised "
                  f"{s['normalized_mean']:6.1f} +- {s['normalized_std']:5.1f}, length {s['length_mean']:.0f}",
                  flush=True)
        runs.append({"checkpoint": str(ckpt), "algo": agent.algo, "dataset": name, "updates": agent.info.get("steps"),
                     "episodes": args.episodes, "eval_seed": EVAL_SEED, "results": rows,
                     "training_rtg_over_1000": {f"q{q:g}": round(float(np.quantile(rtg, q)) / RTG_SCALE, 3)
                                                for q in (0.5, 0.9, 0.99, 1.0)},
                     "episode_return_quantiles": {k: round(v, 1) for k, v in targets.items()}})
    write_result(args.out, {"what": "return-conditioned agents evaluated with several test-time targets",
                            "runs": runs})
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    for name, (ds, rtg) in data_cache.items():
        ax[0].hist(rtg / RTG_SCALE, bins=60, alpha=0.6, label=f"{name}: R_t / 1000 in training")
        ax[0].axvline(TARGET_RETURN[ds.env_id] / RTG_SCALE, color="k", ls="--", label="standard test target")
    ax[0].set(xlabel="return-to-go / 1000 (the network's input)", ylabel="transitions", yscale="log")
    ax[0].legend(fontsize=7)
    for r in runs:
        xs = [x["target_return"] for x in r["results"]]
        ax[1].plot(xs, [x["normalized_mean"] for x in r["results"]], "-o", label=f"{r['algo']} ({r['dataset']})")
    ax[1].set(xlabel="test-time target R_1", ylabel="normalised score", xscale="log")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=110)
    print("wrote", args.out, args.out.with_suffix(".png"))


if __name__ == "__main__":
    main()
