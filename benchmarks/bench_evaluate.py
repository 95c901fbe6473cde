"""Batched against sequential evaluation of the same episodes, one run: results/evaluate.json.

    python benchmarks/bench_evaluate.py [--checkpoint data/checkpoints/hopper-medium-replay/cgm/checkpoint.pt]
                                        [--episodes 10] [--seed 100]
Target (rollout issue): batched >= 4x faster than sequential for 10 episodes.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent / "data" / "checkpoints" / "hopper-medium-replay" / "cgm" / "checkpoint.pt"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "evaluate.json")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: the other core may be busy)")
    args = ap.parse_args(argv)
    import numpy as np
    import torch
    torch.set_num_threads(args.threads)
    from cgm_lite.experiments.pipeline import load_agent
    from cgm_lite.experiments.rollout import evaluate
    from cgm_lite.utils import write_result
    agent = load_agent(args.checkpoint)
    evaluate(agent, episodes=1, seed=0, max_steps=20)  # warm-up (imports, first env)
    t = time.perf_counter()
    b = evaluate(agent, episodes=args.episodes, seed=args.seed, batched=True)
    tb = time.perf_counter() - t
    t = time.perf_counter()
    s = evaluate(agent, episodes=args.episodes, seed=args.seed, batched=False)
    ts = time.perf_counter() - t
    out = {"benchmark": "cgm_lite.experiments.rollout.evaluate, batched vs sequential", "checkpoint": str(args.checkpoint),
           "algo": agent.algo, "episodes": args.episodes, "seed": args.seed,
           "env_steps": int(b.lengths.sum()), "batched_s": round(tb, 2), "sequential_s": round(ts, 2),
           "speedup": round(ts / tb, 2), "same_returns": bool(np.allclose(b.returns, s.returns, rtol=1e-4)),
           "return_mean": round(float(b.returns.mean()), 1)}
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
