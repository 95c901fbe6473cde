"""Time the vectorised GAE (cgm_lite.advantage.gae.gae) on 1M transitions against the plain Python loop.

The data are synthetic but shaped like D4RL MuJoCo data: float32 rewards and values, episodes of 1 to
1000 steps ending in a terminal (the agent fell) or a 1000-step timeout. Each lambda is timed
``--repeats`` times (best, median and the first call reported); the loop, which takes a good part of a
second, runs once. Both results are compared (max abs difference). Target: <= 0.02 s for 1M.
Writes benchmarks/results/gae.json.

    .venv/bin/python benchmarks/bench_gae.py
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository, for tests/reference.py
from cgm_lite.advantage.gae import gae  # noqa: E402
from cgm_lite.utils import atomic_write_json  # noqa: E402
from tests.reference import reference_gae  # noqa: E402  (the plain loop the unit tests compare with)

OUT = Path(__file__).parent / "results" / "gae.json"


def synthetic_transitions(n: int, seed: int = 0):
    """Rewards, V(s), V(s'), terminals, timeouts for n transitions in D4RL-like episodes."""
    rng = np.random.default_rng(seed)
    lengths = []
    while sum(lengths) < n:
        lengths.append(1000 if rng.random() < 0.3 else int(rng.integers(1, 1000)))
    ends = np.cumsum(lengths) - 1
    ends = ends[ends < n]
    terminals, timeouts = np.zeros(n, bool), np.zeros(n, bool)
    full = np.asarray(lengths[:len(ends)]) == 1000
    timeouts[ends[full]] = True
    terminals[ends[~full]] = True
    rewards = rng.normal(3.0, 1.0, n).astype(np.float32)
    values = rng.normal(100.0, 10.0, n).astype(np.float32)
    next_values = np.append(values[1:], values[-1]).astype(np.float32)
    return rewards, values, next_values, terminals, timeouts


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--lams", type=float, nargs="+", default=[0.0, 0.3, 0.95, 1.0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()

    data = synthetic_transitions(args.n)
    gamma = 0.99
    rows = []
    for lam in args.lams:
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            fast = gae(*data, gamma=gamma, lam=lam)
            times.append(time.perf_counter() - t)
        t = time.perf_counter()
        slow = reference_gae(*data, gamma=gamma, lam=lam)
        loop_s = time.perf_counter() - t
        row = {"lam": lam, "vectorised_first_s": round(times[0], 5),
               "vectorised_median_s": round(statistics.median(times), 5),
               "vectorised_best_s": round(min(times), 5), "python_loop_s": round(loop_s, 3),
               "speedup_median": round(loop_s / statistics.median(times), 1),
               "max_abs_diff": float(np.max(np.abs(fast - slow)))}
        rows.append(row)
        print(f"lam={lam:<4}  vectorised median {row['vectorised_median_s'] * 1e3:6.2f} ms "
              f"(best {row['vectorised_best_s'] * 1e3:5.2f}, first {row['vectorised_first_s'] * 1e3:5.2f})  "
              f"python loop {loop_s:6.2f} s  x{row['speedup_median']:<6} max|diff| {row['max_abs_diff']:.1e}")
    result = {
        "what": "cgm_lite.advantage.gae.gae on synthetic D4RL-like transitions vs a plain Python loop (reference_gae)",
        "transitions": args.n, "episodes": int((data[3] | data[4]).sum()), "gamma": gamma,
        "repeats": args.repeats, "target_s": 0.02,
        # best of the repeats is timeit's measure of the code's own cost (slower repeats were interrupted
        # by other processes); the median shows what a user on a busy machine sees
        "meets_target_best": all(r["vectorised_best_s"] <= 0.02 for r in rows),
        "meets_target_median": all(r["vectorised_median_s"] <= 0.02 for r in rows),
        "results": rows,
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
                    "python": platform.python_version(), "numpy": np.__version__},
        "command": "python benchmarks/bench_gae.py " + " ".join(
            f"--{k} {v}" for k, v in vars(args).items() if k not in ("out", "lams")),
    }
    atomic_write_json(args.out, result)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
