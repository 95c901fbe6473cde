"""RvS-R (Emmons et al. 2022, "RvS: what is essential for offline RL via supervised learning?"): an MLP
policy conditioned on the state and a return target, trained by regression on the dataset's actions.

RvS-R conditions on the *average* reward still to come, omega_t = (sum_{t' >= t} r_t') / (H - t), with
t the step within the episode and H the env's time limit (1000 for MuJoCo), as in the authors' code: the
reward still to come spread over the time the episode could still last. Unlike a return-to-go it does not
shrink along a good episode, so one target serves every step; near a fall it goes to 0. At test time
omega is held at a fixed target (:data:`TARGET_QUANTILE`, a quantile of the omegas at the episodes'
first steps: our choice, documented in README). The policy is pi(s, omega) = tanh(MLP([s, omega /
scale])), ``scale`` = the standard deviation of the omegas.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.config import MLPConfig, check_sized
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.layers import mlp
from cgm_lite.mdi.windows import episode_starts

TARGET_QUANTILE = 0.9  # the test-time target: this quantile of the training data's omega at episode starts


HORIZON = 1000  # the time limit of the MuJoCo envs (H of omega)


def average_rewards_to_go(dataset: OfflineDataset, horizon: int = HORIZON) -> np.ndarray:
    """omega_t = (reward still to come in t's episode) / (horizon - t), t the step within the episode
    (steps at or past the horizon divide by 1), (N,) float32."""
    rtg = returns_to_go(dataset.rewards, dataset.terminals, dataset.timeouts)
    t = np.arange(len(dataset)) - episode_starts(dataset)
    return (rtg / np.maximum(horizon - t, 1)).astype(np.float32)


def target_omega(dataset: OfflineDataset, quantile: float = TARGET_QUANTILE, horizon: int = HORIZON) -> float:
    """The test-time target: a quantile of omega over the episodes' first steps (an episode's return over
    the horizon)."""
    starts = np.r_[0, np.flatnonzero(dataset.episode_ends)[:-1] + 1]
    return float(np.quantile(average_rewards_to_go(dataset, horizon)[starts], quantile))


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
        with torch.autocast("cpu", enabled=False):  # the MLP agents train in fp32 (README, Table 4)
            return (self(batch.states, batch.cond) - batch.actions).pow(2).mean()
