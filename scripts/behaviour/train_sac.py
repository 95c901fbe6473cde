"""Train a SAC behaviour policy for one MuJoCo env, resumably, keeping snapshots along the way.

    python scripts/behaviour/train_sac.py --env Hopper-v5 --total-steps 1000000

Uses SBX (the JAX port of Stable-Baselines3, pinned in requirements-behaviour.txt): on this 2-core CPU it
runs ~1.8x the env steps/s of SB3's torch SAC. Students never run this; they use the snapshots.

Every ``--snapshot-every`` env steps (and at step 0, the untrained "random" actor) it writes, atomically:
  data/policies/<env>/step_<N>.npz + .json   the actor weights (numpy) and a card: env steps, seed,
                                             mean/std return of >= 10 stochastic episodes, normalised
                                             score, measured env steps/s, library versions
  data/policies/<env>/resume/state.msgpack   actor, critics, targets, optimiser states, entropy
                                             coefficient, RNG key and counters (flax msgpack, no pickle)
After an interruption the same command resumes from resume/: the replay buffer is not stored, so it is
refilled with ``--refill`` steps of the current policy before updates continue.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from sbx import SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from cgm_lite.data.policies import load_policy, save_policy  # noqa: E402
from cgm_lite.data.scores import env_family, normalized_score  # noqa: E402
from cgm_lite.utils import atomic_write_json  # noqa: E402
from sac_common import actor_numpy, add_sac_args, check_sac_args, load_resume, refill, save_resume, versions  # noqa: E402  (this folder)

ROOT = Path(__file__).resolve().parents[2]


def evaluate_snapshot(path: Path, env_id: str, episodes: int, seed: int) -> np.ndarray:
    """Returns of ``episodes`` stochastic episodes of the exported numpy policy (the one datasets use)."""
    policy = load_policy(path)
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(episodes)])
    obs, _ = envs.reset(seed=seed)
    rng = np.random.default_rng(seed)
    returns = np.zeros(episodes)
    alive = np.ones(episodes, bool)
    while alive.any():
        obs, rew, term, trunc, _ = envs.step(policy.act(obs, rng))
        returns += rew * alive
        alive &= ~(term | trunc)  # finished envs auto-reset; their later rewards are masked out
    envs.close()
    return returns


class Snapshots(BaseCallback):
    """Writes a snapshot + card and the resume state every ``every`` env steps; logs progress."""

    def __init__(self, out: Path, args, t0_steps: int):
        super().__init__()
        self.out, self.args = out, args
        self.t_last, self.steps_last = time.time(), t0_steps
        self.seg_start_t, self.seg_start_steps = time.time(), t0_steps
        self.ep_returns: list[float] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.ep_returns.append(float(info["episode"]["r"]))
        n = self.num_timesteps
        if n % 5000 == 0:
            rate = (n - self.steps_last) / max(time.time() - self.t_last, 1e-9)
            self.t_last, self.steps_last = time.time(), n
            last = np.mean(self.ep_returns[-10:]) if self.ep_returns else float("nan")
            print(f"[{self.args.env}] step {n:>8d}  {rate:6.1f} steps/s  train-episode return "
                  f"(last 10) {last:8.1f}", flush=True)
        if n % self.args.snapshot_every == 0:
            write_snapshot(self.model, self.out, self.args,
                           rate=(n - self.seg_start_steps) / max(time.time() - self.seg_start_t, 1e-9))
            save_resume(self.model, self.out)
        return True


def write_snapshot(model: SAC, out: Path, args, rate: float | None) -> None:
    n = int(model.num_timesteps)
    path = out / f"step_{n:07d}.npz"
    card = {"env": args.env, "algorithm": "SAC (sbx-rl)", "env_steps": n, "seed": args.seed,
            "hyperparameters": {"learning_starts": args.learning_starts, "batch_size": 256,
                                "learning_rate": 3e-4, "gamma": 0.99, "tau": 0.005,
                                "net_arch": [256, 256], "buffer_size": args.buffer_size},
            "train_env_steps_per_s": None if rate is None else round(rate, 1),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, 1 used (taskset), CPU only",
            "versions": versions()}
    save_policy(path, actor_numpy(model), card)
    rets = evaluate_snapshot(path, args.env, args.eval_episodes, seed=10_000 + n)
    card["evaluation"] = {"episodes": args.eval_episodes, "sampling": "stochastic (as datasets use)",
                          "seed": 10_000 + n, "return_mean": round(float(rets.mean()), 1),
                          "return_std": round(float(rets.std()), 1),
                          "normalized_score": round(float(normalized_score(env_family(args.env),
                                                                           rets.mean())), 1)}
    atomic_write_json(path.with_suffix(".json"), card)
    print(f"[{args.env}] snapshot {path.name}: return {rets.mean():.1f} +- {rets.std():.1f} "
          f"(normalised {card['evaluation']['normalized_score']})", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", required=True, choices=["Hopper-v5", "HalfCheetah-v5", "Walker2d-v5"])
    add_sac_args(ap, snapshot_every=25_000)
    ap.add_argument("--out", type=Path, default=None, help="default data/policies/<env family>")
    args = ap.parse_args(argv)
    check_sac_args(ap, args)
    out = args.out or ROOT / "data" / "policies" / env_family(args.env)
    out.mkdir(parents=True, exist_ok=True)

    from stable_baselines3.common.monitor import Monitor
    env = Monitor(gym.make(args.env))
    model = SAC("MlpPolicy", env, seed=args.seed, learning_starts=args.learning_starts,
                buffer_size=args.buffer_size, verbose=0)
    start = 0
    if (out / "resume" / "counters.json").exists():
        start = load_resume(model, out)
        print(f"[{args.env}] resuming at step {start}; refilling the buffer with {args.refill} "
              "policy steps", flush=True)
        refill(model, args.refill, seed=args.seed + start)
    else:
        model._setup_learn(total_timesteps=0)
        write_snapshot(model, out, args, rate=None)  # step 0: the untrained actor ("random" level)
    if start >= args.total_steps:
        print(f"[{args.env}] already at {start} >= {args.total_steps} steps; nothing to do")
        return 0
    model.learn(total_timesteps=args.total_steps - start, callback=Snapshots(out, args, start),
                reset_num_timesteps=False, progress_bar=False)
    save_resume(model, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
