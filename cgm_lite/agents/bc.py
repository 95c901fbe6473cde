"""Behaviour cloning: an MLP s_t -> a_t (tanh output), the simplest baseline of the paper's Table 3.

CORL's recipe: 2 x 256 ReLU, Adam 3e-4, batches of 256 transitions, mean squared error to the dataset's
action (Eq. 16 with one token). It trains on transitions (:mod:`cgm_lite.data.transitions`).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from cgm_lite.config import MLPConfig, check_sized
from cgm_lite.layers import mlp


class BCPolicy(nn.Module):
    """pi(s) = tanh(MLP(s)); ``act(states, cond)`` is the test-time call (``cond`` is ignored)."""

    def __init__(self, cfg: MLPConfig):
        super().__init__()
        check_sized(cfg, MLPConfig)
        self.cfg = cfg
        self.net = mlp(cfg.obs_dim, cfg.hidden, cfg.n_layers, cfg.act_dim, cfg.dropout, tanh=True)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        if not torch.is_tensor(states) or states.shape[-1] != self.cfg.obs_dim:
            raise ValueError(f"states must be a tensor (..., obs_dim={self.cfg.obs_dim}), got "
                             f"{getattr(states, 'shape', type(states))}")
        return self.net(states)

    def act(self, states: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        return self(states)

    def loss(self, batch) -> torch.Tensor:
        """Mean squared error to the dataset's actions, averaged over action dimensions and the batch."""
        with torch.autocast("cpu", enabled=False):  # the MLP agents train in fp32 (README, Table 4)
            return (self(batch.states) - batch.actions).pow(2).mean()
