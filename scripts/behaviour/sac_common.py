"""What the SAC behaviour-training scripts share: the actor exported to numpy, the resume state (flax
msgpack, no pickle), the buffer refill after a resume, and the library versions for the cards.

Used by ``train_sac.py`` (MuJoCo locomotion levels) and ``train_ant_goal.py`` (the goal-reaching ant).
"""
from __future__ import annotations

import argparse
import importlib
import json
import platform
from pathlib import Path

import jax
import numpy as np
from flax import serialization
from sbx import SAC

from cgm_lite.utils import atomic_write_bytes, atomic_write_json


def actor_numpy(model: SAC) -> dict[str, np.ndarray]:
    """SBX's SquashedGaussianActor: Dense_0, Dense_1 (relu), Dense_2 = mean, Dense_3 = log-std."""
    p = jax.device_get(model.policy.actor_state.params)["params"]
    names = [("w0", "b0"), ("w1", "b1"), ("w_mu", "b_mu"), ("w_logstd", "b_logstd")]
    out = {}
    for i, (w, b) in enumerate(names):
        out[w] = np.asarray(p[f"Dense_{i}"]["kernel"], np.float32)
        out[b] = np.asarray(p[f"Dense_{i}"]["bias"], np.float32)
    return out


def _states(model: SAC) -> dict:
    return {"actor": model.policy.actor_state, "qf": model.policy.qf_state, "ent": model.ent_coef_state,
            "key": model.key, "policy_key": model.policy.key, "noise_key": model.policy.noise_key}


def save_resume(model: SAC, out: Path) -> None:
    blob = serialization.to_bytes(_states(model))
    atomic_write_bytes(out / "resume" / "state.msgpack", blob)
    atomic_write_json(out / "resume" / "counters.json",
                      {"num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
                       "episode_num": int(model._episode_num)})


def load_resume(model: SAC, out: Path) -> int:
    counters = json.loads((out / "resume" / "counters.json").read_text())
    states = serialization.from_bytes(_states(model), (out / "resume" / "state.msgpack").read_bytes())
    model.policy.actor_state, model.policy.qf_state = states["actor"], states["qf"]
    model.ent_coef_state, model.key = states["ent"], states["key"]
    model.policy.key, model.policy.noise_key = states["policy_key"], states["noise_key"]
    model.num_timesteps = counters["num_timesteps"]
    model._n_updates = counters["n_updates"]
    model._episode_num = counters["episode_num"]
    return counters["num_timesteps"]


def refill(model: SAC, steps: int, seed: int) -> None:
    """Fill the (empty) replay buffer with ``steps`` transitions of the current stochastic policy."""
    env = model.get_env()
    env.seed(seed)
    obs = env.reset()
    for _ in range(steps):
        action, _ = model.predict(obs, deterministic=False)
        new_obs, rew, done, infos = env.step(action)
        next_obs = new_obs.copy()
        for i, d in enumerate(done):
            if d and infos[i].get("terminal_observation") is not None:
                next_obs[i] = infos[i]["terminal_observation"]
        model.replay_buffer.add(obs, next_obs, action, rew, done, infos)
        obs = new_obs
    model._last_obs = obs


def versions(*extra: str) -> dict:
    """Versions of the libraries a card depends on (plus the modules named in ``extra``)."""
    names = ("sbx", "flax", "gymnasium", "mujoco") + extra
    return {"python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__} | {
        n: importlib.import_module(n).__version__ for n in names}


def add_sac_args(ap: argparse.ArgumentParser, snapshot_every: int) -> None:
    """The command-line options both training scripts take."""
    ap.add_argument("--total-steps", type=int, required=True, help="train until this many env steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--snapshot-every", type=int, default=snapshot_every)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--learning-starts", type=int, default=10_000)
    ap.add_argument("--refill", type=int, default=10_000, help="policy steps to refill the buffer on resume")
    ap.add_argument("--buffer-size", type=int, default=1_000_000)


def check_sac_args(ap: argparse.ArgumentParser, args) -> None:
    if args.total_steps <= 0 or args.snapshot_every <= 0 or args.eval_episodes < 10:
        ap.error("--total-steps and --snapshot-every must be > 0 and --eval-episodes >= 10")
