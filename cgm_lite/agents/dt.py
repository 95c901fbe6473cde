"""Decision Transformer (and ACT's GPT actor): the sequence-model baseline of CGM.

``DecisionTransformer`` (Chen et al. 2021, paper Eq. 1): one GPT-style causal Transformer over the
interleaved tokens (R_1, s_1, a_1, ..., R_N, s_N, a_N), each token = Linear(input) + a learned timestep
embedding, then LayerNorm; a_t is read off the s_t token, which sees R_<=t, s_<=t, a_<t.
With ``MDIConfig.conditioning = "advantage"`` the R tokens carry advantages instead of returns-to-go:
that is the GPT actor of ACT (Gao et al. AAAI 2024). Only the meaning of the scalar changes.

The sequence models (CGM, DT) share one interface: ``forward(states, actions, cond, mask, timesteps)`` -> (B, K,
act_dim) and ``loss(batch)`` (Eq. 16 over the real tokens).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from cgm_lite.config import MDIConfig, check_sized
from cgm_lite.layers import Dropout, mlp, use_fast_dropout
from cgm_lite.mdi.cgm import action_loss, window_positions
from cgm_lite.mdi.dual_attention import CausalSelfAttentionBlock
from cgm_lite.mdi.windows import check_inputs


class DecisionTransformer(nn.Module):
    """GPT over (R_t, s_t, a_t) triples; ``cfg.n_layers`` blocks of width ``cfg.embed_dim``."""

    def __init__(self, cfg: MDIConfig):
        super().__init__()
        check_sized(cfg, MDIConfig)
        self.cfg = cfg
        d = cfg.embed_dim
        self.embed_t = nn.Embedding(cfg.max_timestep, d)
        self.embed_r = nn.Linear(1, d)
        self.embed_s = nn.Linear(cfg.obs_dim, d)
        self.embed_a = nn.Linear(cfg.act_dim, d)
        self.embed_ln = nn.LayerNorm(d)
        self.drop = Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(CausalSelfAttentionBlock(d, cfg.n_heads, cfg.dropout, cfg.ffn_mult)
                                    for _ in range(cfg.n_layers))
        self.ln_f = nn.LayerNorm(d)
        self.head = mlp(d, d, 0, cfg.act_dim, tanh=True)  # a linear read-out into [-1, 1]
        use_fast_dropout(self, cfg.fast)

    def forward(self, states, actions, cond, mask=None, timesteps=None):
        states, actions, cond, mask, timesteps = check_inputs(self.cfg, states, actions, cond, mask,
                                                              timesteps)
        if cond is None:
            raise ValueError("cond (returns-to-go or advantages, (B, K)) is required")
        B, K = states.shape[:2]
        pos = window_positions(timesteps, K, states.device)
        if int(pos.max()) >= self.cfg.max_timestep:
            raise ValueError(f"timesteps must be < max_timestep={self.cfg.max_timestep}, got "
                             f"{int(pos.max())}")
        te = self.embed_t(pos)
        tokens = torch.stack([self.embed_r(cond / self.cfg.cond_scale) + te, self.embed_s(states) + te,
                              self.embed_a(actions) + te], dim=2).flatten(1, 2)   # (B, 3K, d)
        x = self.drop(self.embed_ln(tokens))
        token_mask = None if mask is None else mask.repeat_interleave(3, dim=1)
        for block in self.blocks:
            x = block(x, token_mask)
        h_state = self.ln_f(x).unflatten(1, (K, 3))[:, :, 1]                      # the s_t tokens
        return self.head(h_state)

    def loss(self, batch) -> torch.Tensor:
        pred = self(batch.states, batch.actions, batch.cond, batch.mask, batch.timesteps)
        return action_loss(pred, batch.actions, batch.mask)
