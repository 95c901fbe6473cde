"""Behaviour policies: the small tanh-Gaussian MLPs that generate our offline datasets.

A snapshot is a plain ``.npz`` of float32 arrays (no pickle) plus a JSON card::

    w0 (obs, h), b0 (h,), w1 (h, h), b1 (h,), w_mu (h, act), b_mu, w_logstd (h, act), b_logstd

This is the SAC actor of the training run (``scripts/behaviour/train_sac.py``) exported to numpy, so
that students can sample the behaviour policy without JAX: ``a = tanh(mu + exp(log_std) * eps)``.
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgm_lite.utils import atomic_write_bytes, atomic_write_json

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
KEYS = ("w0", "b0", "w1", "b1", "w_mu", "b_mu", "w_logstd", "b_logstd")


@dataclass
class BehaviourPolicy:
    """A tanh-squashed Gaussian MLP policy held as numpy arrays."""

    params: dict[str, np.ndarray]
    card: dict | None = None

    @property
    def obs_dim(self) -> int:
        return int(self.params["w0"].shape[0])

    @property
    def act_dim(self) -> int:
        return int(self.params["w_mu"].shape[1])

    def distribution(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (before the tanh) of the action distribution for a batch of observations."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has size {obs.shape[-1]}, this policy takes {self.obs_dim}")
        p = self.params
        h = np.maximum(obs @ p["w0"] + p["b0"], 0.0)
        h = np.maximum(h @ p["w1"] + p["b1"], 0.0)
        mu = h @ p["w_mu"] + p["b_mu"]
        log_std = np.clip(h @ p["w_logstd"] + p["b_logstd"], LOG_STD_MIN, LOG_STD_MAX)
        return mu, np.exp(log_std)

    def act(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Sample an action (``rng`` given) or take the deterministic mean action (``rng=None``)."""
        mu, std = self.distribution(obs)
        if rng is None:
            return np.tanh(mu)
        return np.tanh(mu + std * rng.standard_normal(mu.shape).astype(np.float32))


def save_policy(path: str | Path, params: dict[str, np.ndarray], card: dict) -> None:
    """Write ``path`` (.npz) and its card (``path`` with .json) atomically."""
    missing = [k for k in KEYS if k not in params]
    if missing:
        raise ValueError(f"policy parameters miss {missing}; expected keys {list(KEYS)}")
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(params[k], dtype=np.float32) for k in KEYS})
    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    atomic_write_json(path.with_suffix(".json"), card)


def load_policy(path: str | Path) -> BehaviourPolicy:
    """Load a snapshot written by :func:`save_policy` (``allow_pickle=False``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no behaviour-policy snapshot at {path}")
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in KEYS if k not in z.files]
        if missing:
            raise ValueError(f"{path} is not a behaviour-policy snapshot: it misses {missing}")
        params = {k: z[k] for k in KEYS}
    card_path = path.with_suffix(".json")
    card = json.loads(card_path.read_text()) if card_path.exists() else None
    return BehaviourPolicy(params, card)
