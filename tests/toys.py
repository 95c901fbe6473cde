"""Tiny synthetic data for the unit tests of the MLP agents and the training loop (no MuJoCo, no cache).

A plain module (no pytest), imported as ``from tests.toys import ...`` like tests/reference.py.
"""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.config import MLPConfig
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.transitions import TransitionBatch

OBS, ACT = 5, 2


def toy_dataset(n: int = 400, obs_dim: int = OBS, act_dim: int = ACT, episode: int = 50, seed: int = 0,
                env_id: str | None = None) -> OfflineDataset:
    """``n`` transitions in episodes of ``episode`` steps (falls: terminals), a learnable policy
    a = tanh(0.8 s[:act_dim]) and rewards that differ between episodes."""
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    act = np.tanh(obs[:, :act_dim] * 0.8).astype(np.float32)
    term = np.zeros(n, bool)
    term[episode - 1::episode] = True
    rew = rng.normal(size=n) + np.repeat(np.arange(n // episode + 1), episode)[:n] * 0.1
    return OfflineDataset(obs, act, rew, rng.normal(size=(n, obs_dim)), term, np.zeros(n, bool),
                          name="toy", env_id=env_id)


def mlp_cfg(hidden: int = 16, n_layers: int = 2, obs_dim: int = OBS, act_dim: int = ACT, **kw) -> MLPConfig:
    return MLPConfig(hidden=hidden, n_layers=n_layers, **kw).sized(obs_dim, act_dim)


def transition_batch(B: int = 8, obs_dim: int = OBS, act_dim: int = ACT, seed: int = 0,
                     dtype=None) -> TransitionBatch:
    """A fixed batch of B transitions (actions inside the box, a quarter of them terminal)."""
    g = torch.Generator().manual_seed(seed)
    dtype = dtype or torch.get_default_dtype()
    t = lambda *s: torch.randn(*s, generator=g).to(dtype)  # noqa: E731
    terminals = torch.zeros(B, dtype=dtype)
    terminals[::4] = 1.0
    return TransitionBatch(states=t(B, obs_dim), actions=torch.tanh(t(B, act_dim)), rewards=t(B),
                           next_states=t(B, obs_dim), terminals=terminals, cond=t(B))


def linear(in_dim: int, weight, bias: float) -> torch.nn.Linear:
    """A Linear(in_dim, 1) with the given weights: a network whose outputs a test computes by hand."""
    lin = torch.nn.Linear(in_dim, 1)
    with torch.no_grad():
        lin.weight.copy_(torch.as_tensor(np.asarray(weight, dtype=np.float64).reshape(1, in_dim)))
        lin.bias.fill_(bias)
    return lin


def state_dicts_equal(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def run_updates(model: torch.nn.Module, batches, steps: int, batch_size: int = 16, lr: float = 1e-3,
                weight_decay: float = 1e-4) -> torch.nn.Module:
    """``steps`` updates of ``model`` through the training loop's own update_step (AdamW, no clip), on
    batches drawn from a sampler or, given a batch, on that fixed batch every time."""
    from cgm_lite.config import TrainConfig
    from cgm_lite.experiments.train import make_optimizer, update_step
    tcfg = TrainConfig(lr=lr, warmup_steps=0, grad_clip=None, weight_decay=weight_decay)
    opt, sched = make_optimizer(model, tcfg)
    for _ in range(steps):
        update_step(model, batches.sample(batch_size) if hasattr(batches, "sample") else batches, opt, sched, tcfg)
    return model
