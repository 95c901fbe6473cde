"""RvS-R (Emmons et al. 2022, "RvS: what is essential for offline RL via supervised learning?"): an MLP
policy conditioned on the state and a return target, trained by regression on the dataset's actions.

RvS-R conditions on the *average* reward still to come, omega_t = (sum_{t' >= t} r_t') / (T - t), where
T is the end of t's episode: unlike a return-to-go it does not shrink as the episode goes on, so one
target serves every step. At test time omega is held at a fixed target (:data:`TARGET_QUANTILE`, a
quantile of the omegas of the training data: our choice, documented in README). The policy is
pi(s, omega) = tanh(MLP([s, omega / scale])), ``scale`` = the standard deviation of the omegas.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.config import MLPConfig, check_sized
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.layers import mlp

TARGET_QUANTILE = 0.9  # the test-time target: this quantile of the training data's omega at episode starts


def average_rewards_to_go(dataset: OfflineDataset) -> np.ndarray:
    """omega_t = (reward still to come in t's episode) / (steps left in it, t included), (N,) float32."""
    rtg = returns_to_go(dataset.rewards, dataset.terminals, dataset.timeouts)
    ends = np.flatnonzero(dataset.episode_ends)
    steps_left = np.repeat(ends, np.diff(np.r_[-1, ends])) - np.arange(len(dataset)) + 1
    return (rtg / steps_left).astype(np.float32)


def target_omega(dataset: OfflineDataset, quantile: float = TARGET_QUANTILE) -> float:
    """The test-time target: a quantile of omega over the episodes' first steps (a whole-episode average)."""
    starts = np.r_[0, np.flatnonzero(dataset.episode_ends)[:-1] + 1]
    return float(np.quantile(average_rewards_to_go(dataset)[starts], quantile))


class RvSPolicy(nn.Module):
    """pi(s, omega); ``cond_scale`` (a buffer: saved with the weights) divides omega before the MLP."""

    def __init__(self, cfg: MLPConfig, cond_scale: float = 1.0):
        super().__init__()
        check_sized(cfg, MLPConfig)
        self.cfg = cfg
        self.register_buffer("cond_scale", torch.tensor(float(cond_scale)))
        self.net = mlp(cfg.obs_dim + 1, cfg.hidden, cfg.n_layers, cfg.act_dim, cfg.dropout, tanh=True)

    def forward(self, states: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        if not torch.is_tensor(states) or states.shape[-1] != self.cfg.obs_dim:
            raise ValueError(f"states must be a tensor (B, obs_dim={self.cfg.obs_dim}), got "
                             f"{getattr(states, 'shape', type(states))}")
        cond = torch.as_tensor(cond, dtype=states.dtype).reshape(*states.shape[:-1], 1)
        return self.net(torch.cat([states, cond / self.cond_scale], dim=-1))

    def act(self, states: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self(states, cond)

    def loss(self, batch) -> torch.Tensor:
        return (self(batch.states, batch.cond) - batch.actions).pow(2).mean()
