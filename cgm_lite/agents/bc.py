"""Behaviour cloning: an MLP s_t -> a_t (tanh output), the simplest baseline of the paper's Table 3.

It is applied to every real token of a window, so it trains on the same batches and through the same
loop as the sequence models (``forward(states, actions, cond, mask, timesteps)``, ``loss(batch)``).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from cgm_lite.config import MDIConfig
from cgm_lite.layers import mlp
from cgm_lite.mdi.cgm import action_loss, check_sized
from cgm_lite.utils import check_arg


class BCPolicy(nn.Module):
    """MLP s -> a with ``n_hidden`` hidden layers of width ``hidden`` (default 4 * cfg.embed_dim).

    forward accepts (B, obs_dim) or (B, K, obs_dim); ``actions``, ``cond``, ``mask`` and ``timesteps``
    are accepted for a common interface and ignored (the mask matters only in :meth:`loss`).
    """

    def __init__(self, cfg: MDIConfig, hidden: int | None = None, n_hidden: int = 2):
        super().__init__()
        check_sized(cfg)
        self.cfg = cfg
        hidden = 4 * cfg.embed_dim if hidden is None else hidden
        check_arg("hidden", hidden, integer=True, lo=1)
        check_arg("n_hidden", n_hidden, integer=True, lo=1)
        self.net = mlp(cfg.obs_dim, hidden, n_hidden, cfg.act_dim, cfg.dropout, tanh=True)

    def forward(self, states, actions=None, cond=None, mask=None, timesteps=None):
        if not torch.is_tensor(states) or states.dim() not in (2, 3) or states.shape[-1] != self.cfg.obs_dim:
            raise ValueError(f"states must be (B, obs_dim={self.cfg.obs_dim}) or (B, K, obs_dim), got "
                             f"{getattr(states, 'shape', type(states))}")
        return self.net(states)

    def loss(self, batch) -> torch.Tensor:
        return action_loss(self(batch.states), batch.actions, batch.mask)
