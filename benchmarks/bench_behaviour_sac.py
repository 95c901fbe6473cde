"""Env steps/s of behaviour-policy training: SBX SAC (what train_sac.py uses) vs Stable-Baselines3 SAC.

One run, the same process, the same settings (MlpPolicy 256x256, batch 256, 1 gradient step per env
step), one thread each (torch threads 1, XLA single-threaded). Writes results/behaviour_sac.json.

    python benchmarks/bench_behaviour_sac.py [--steps 3000] [--learning-starts 1000]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
HERE = Path(__file__).resolve().parent


def rate(algo_cls, steps: int, learning_starts: int) -> dict:
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback

    marks = {}

    class Clock(BaseCallback):
        def _on_step(self):
            if self.num_timesteps == learning_starts + 200:  # after warm-up and JIT compilation
                marks["t0"] = time.perf_counter()
            return True

    model = algo_cls("MlpPolicy", gym.make("Hopper-v5"), learning_starts=learning_starts, seed=0, verbose=0)
    model.learn(total_timesteps=steps, callback=Clock())
    sec = time.perf_counter() - marks["t0"]
    n = steps - learning_starts - 200
    return {"learning_steps_timed": n, "seconds": round(sec, 2), "env_steps_per_s": round(n / sec, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--learning-starts", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "behaviour_sac.json")
    args = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    import sbx
    import stable_baselines3 as sb3
    from cgm_lite.utils import atomic_write_json
    res = {"sbx_sac": rate(sbx.SAC, args.steps, args.learning_starts),
           "sb3_sac": rate(sb3.SAC, args.steps, args.learning_starts)}
    res["speedup_sbx_over_sb3"] = round(res["sbx_sac"]["env_steps_per_s"] / res["sb3_sac"]["env_steps_per_s"], 2)
    res |= {"env": "Hopper-v5", "versions": {"sbx": sbx.__version__, "stable_baselines3": sb3.__version__,
                                             "torch": torch.__version__},
            "machine": f"{platform.machine()}, {os.cpu_count()} cores", "load_average_at_end":
            [round(x, 2) for x in os.getloadavg()], "command": "python " + " ".join(sys.argv),
            "note": "the behaviour-training job was running on the other core during this run"}
    atomic_write_json(args.out, res)
    print(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
