"""Dataset generation time per 200k transitions (one run, no cache), written to results/generation.json.

    python benchmarks/bench_generation.py [--name hopper-medium] [--size 200000]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--name", default="hopper-medium")
    ap.add_argument("--size", type=int, default=200_000)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "generation.json")
    args = ap.parse_args(argv)
    from cgm_lite.data.regenerated import generate
    from cgm_lite.utils import write_result
    t = time.perf_counter()
    ds = generate(args.name, size=args.size, progress=False)
    sec = time.perf_counter() - t
    out = {"benchmark": "dataset generation (cgm_lite.data.regenerated.generate, 8 envs in lockstep, numpy policy)",
           "dataset": args.name, "transitions": len(ds), "episodes": ds.summary()["episodes"],
           "seconds": round(sec, 2), "transitions_per_s": round(len(ds) / sec, 1),
           "seconds_per_200k": round(sec * 200_000 / len(ds), 2)}
    write_result(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
