"""The decoder: advantage embedding, conv block, and the action MLP (paper Eq. 14-15, Fig. 5).

    AE_bar = Embed(AE) + PE                              Eq. 14 (PE: the sinusoids of Eq. 11)
    AE_hat = Conv(LN(AE_bar)) + AE_bar                   Eq. 14 (Conv: the ConvFormer's conv block)
    a_hat_t = MLP(AE_hat_t, H_bar^S_t)                    Eq. 15, one token at a time

Why H_bar^S and not H_bar^A: the state stream's causal rule lets H_bar^S_t see s_<=t and a_<t, never
a_t, so predicting a_t from it is honest. (H_bar^A_t has seen a_t; it serves the pre-training objectives.)
AE_hat_t sees AE_<=t through the causal convolutions; the MLP itself looks at one time step.

Ablation II (f) replaces the MLP with a DT-style causal Transformer over the interleaved sequence
(AE_hat_1, H_bar^S_1, ..., AE_hat_N, H_bar^S_N), reading a_t off the H_bar^S_t token (Eq. 15's "single
sequence"): that token sees AE_<=t and H_bar^S_<=t, so the rule still holds.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from cgm_lite.layers import Dropout, mlp
from cgm_lite.mdi.convformer import ConvBlock
from cgm_lite.mdi.dual_attention import CausalSelfAttentionBlock, deinterleave, interleave, \
    sinusoidal_positions


class AdvantageDecoder(nn.Module):
    """Eq. 14-15: (AE (B,K,1), H_bar^S (B,K,dim), mask, positions) -> predicted actions (B,K,act_dim).

    ``head="mlp"`` is the paper's decoder; ``head="transformer"`` is ablation (f) with ``n_layers``
    causal blocks. Actions are squashed by tanh into [-1, 1] (MuJoCo's action box).
    """

    def __init__(self, dim: int, act_dim: int, window: int = 6, dropout: float = 0.0,
                 depthwise: bool = True, pos_base: float = 10000.0, head: str = "mlp",
                 n_layers: int = 1, n_heads: int = 2, ffn_mult: int = 4, fast: bool = True):
        super().__init__()
        if head not in ("mlp", "transformer"):
            raise ValueError(f"head must be 'mlp' or 'transformer', got {head!r}")
        self.head, self.pos_base = head, pos_base
        self.embed = nn.Linear(1, dim)                       # Embed(AE)
        self.ln = nn.LayerNorm(dim)
        self.conv = ConvBlock(dim, window, depthwise, fast)
        self.drop = Dropout(dropout)
        if head == "mlp":                                    # Eq. 15
            self.mlp = mlp(2 * dim, dim, 1, act_dim, dropout, tanh=True)
        else:                                                # ablation (f)
            self.blocks = nn.ModuleList(CausalSelfAttentionBlock(dim, n_heads, dropout, ffn_mult)
                                        for _ in range(n_layers))
            self.ln_f = nn.LayerNorm(dim)
            self.out = mlp(dim, dim, 0, act_dim, tanh=True)

    def embed_advantage(self, cond, mask=None, positions=None) -> torch.Tensor:
        """Eq. 14: AE_hat (B, K, dim) from the advantages (B, K, 1)."""
        if positions is None:
            positions = torch.arange(cond.shape[1], device=cond.device)
        ae_bar = self.embed(cond) + sinusoidal_positions(positions, self.embed.out_features,
                                                         self.pos_base).to(cond.dtype)
        return ae_bar + self.drop(self.conv(self.ln(ae_bar), mask))

    def forward(self, cond, hs, mask=None, positions=None) -> torch.Tensor:
        if cond.dim() == 2:
            cond = cond.unsqueeze(-1)
        ae_hat = self.embed_advantage(cond, mask, positions)
        if self.head == "mlp":
            return self.mlp(torch.cat([ae_hat, hs], dim=-1))  # Eq. 15
        x = interleave(ae_hat, hs)
        token_mask = None if mask is None else mask.repeat_interleave(2, dim=1)
        for block in self.blocks:
            x = block(x, token_mask)
        _, h_state = deinterleave(self.ln_f(x))
        return self.out(h_state)
