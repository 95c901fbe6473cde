"""The whole MDI model of CGM: modal decomposition, encoder, decoder, action loss (Eq. 8-16, Fig. 2).

    Eq. 8    split a window into AE = (AE_1..AE_N), S = (s_1..s_N), A = (a_1..a_N)
    Eq. 9-10 H^S = ConvFormer_S(Embed(S)),  H^A = ConvFormer_A(Embed(A))          (intra-modal)
    Eq. 11-13 H_bar^S, H_bar^A = DualTransformer(H^S + PE, H^A + PE)               (inter-modal)
    Eq. 14-15 a_hat = Decoder(AE, H_bar^S)
    Eq. 16   L = E || a_t - a_hat_t ||^2 over the real (unpadded) tokens

``MDIConfig.conditioning = "rtg"`` feeds returns-to-go instead of advantages (ablation I, "No-AE"); the
network is unchanged. ``MDIConfig.ablation`` in "a".."f" builds the variants of ablation II (see
``cgm_lite.config.ABLATIONS``, built from the table :data:`VARIANTS`); every variant keeps the causal rule (tests/test_cgm.py checks it by
perturbation). Positions: the episode timesteps when given (so a left-padded window and the same
unpadded window agree), else the window index 0..K-1. Both encoder streams end in a LayerNorm (the usual
final norm of a pre-LN Transformer; the paper does not say).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from cgm_lite.mdi.convformer import ConvFormerBlock, ConvModule
from cgm_lite.mdi.decoder import AdvantageDecoder
from cgm_lite.mdi.dual_attention import CausalSelfAttentionBlock, DualTransformerBlock, deinterleave, \
    interleave, sinusoidal_positions
from cgm_lite.config import MDIConfig, check_sized
from cgm_lite.layers import Dropout, use_fast_dropout
from cgm_lite.mdi.windows import check_inputs


def action_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None):
    """Eq. 16: mean squared error between predicted and dataset actions over the real tokens.

    pred, target (B, K, act_dim); mask (B, K) bool, True = real. The square is averaged over action
    dimensions too (as DT's loss), so the value does not grow with act_dim.
    """
    if pred.shape != target.shape:
        raise ValueError(f"pred and target must have the same shape, got {tuple(pred.shape)} and "
                         f"{tuple(target.shape)}")
    err = (pred.float() - target.float()).pow(2).mean(-1)
    if mask is None:
        return err.mean()
    if mask.shape != err.shape:
        raise ValueError(f"mask must be {tuple(err.shape)}, got {tuple(mask.shape)}")
    if not mask.any():
        raise ValueError("mask has no real token: the loss is undefined")
    m = mask.to(err.dtype)
    return (err * m).sum() / m.sum()


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def window_positions(timesteps: torch.Tensor | None, K: int, device=None) -> torch.Tensor:
    """Position of each token: its episode timestep if known, else its index 0..K-1 in the window."""
    return timesteps if timesteps is not None else torch.arange(K, device=device)


# Ablation II (Fig. 7, Table 7) as a table: letter -> (intra-modal block, inter-modal block, decoder head);
# None = no block (the stream passes through). What each letter means: cgm_lite.config.ABLATIONS.
VARIANTS = {
    None: ("convformer", "dual", "mlp"),
    "a": ("conv", "dual", "mlp"),
    "b": ("attention", "dual", "mlp"),
    "c": ("convformer", "dt", "mlp"),
    "d": (None, "dual", "mlp"),
    "e": ("convformer", None, "mlp"),
    "f": ("convformer", "dual", "transformer"),
}
INTRA = {  # Eq. 9-10 and its replacements, one block per layer and modality
    "convformer": lambda c: ConvFormerBlock(c.embed_dim, c.conv_window, c.dropout, c.ffn_mult, c.depthwise,
                                            c.fast),
    "conv": lambda c: ConvModule(c.embed_dim, c.conv_window, c.dropout, c.depthwise, c.fast),
    "attention": lambda c: CausalSelfAttentionBlock(c.embed_dim, c.n_heads, c.dropout, c.ffn_mult),
}
INTER = {  # Eq. 11-13 and its replacement, one block per layer
    "dual": lambda c: DualTransformerBlock(c.embed_dim, c.n_heads, c.dropout, c.ffn_mult, c.pos_base, c.fast),
    "dt": lambda c: CausalSelfAttentionBlock(c.embed_dim, c.n_heads, c.dropout, c.ffn_mult),
}


class CGM(nn.Module):
    """The MDI network. forward(states, actions, cond, mask, timesteps) -> predicted actions (B,K,act).

    The prediction at step t depends on s_<=t, a_<t and cond_<=t only (never on a_t).
    """

    def __init__(self, cfg: MDIConfig):
        super().__init__()
        check_sized(cfg, MDIConfig)
        self.cfg = cfg
        d, n = cfg.embed_dim, cfg.n_layers
        intra, inter, head = VARIANTS[cfg.ablation]
        self.inter_kind = inter
        self.embed_s = nn.Linear(cfg.obs_dim, d)
        self.embed_a = nn.Linear(cfg.act_dim, d)
        self.mask_token = nn.Parameter(torch.zeros(d))  # replaces hidden actions (pre-training only)
        self.drop = Dropout(cfg.dropout)
        self.intra_s = nn.ModuleList(INTRA[intra](cfg) for _ in range(n if intra else 0))   # Eq. 9-10
        self.intra_a = nn.ModuleList(INTRA[intra](cfg) for _ in range(n if intra else 0))
        self.inter = nn.ModuleList(INTER[inter](cfg) for _ in range(n if inter else 0))     # Eq. 11-13
        self.ln_s, self.ln_a = nn.LayerNorm(d), nn.LayerNorm(d)
        self.decoder = AdvantageDecoder(d, cfg.act_dim, cfg.conv_window, cfg.dropout, cfg.depthwise,
                                        cfg.pos_base, head=head, n_layers=n, n_heads=cfg.n_heads,
                                        ffn_mult=cfg.ffn_mult, fast=cfg.fast)               # Eq. 14-15
        use_fast_dropout(self, cfg.fast)

    def encode(self, states, actions, mask=None, timesteps=None, hide_actions=None, causal: bool = True,
               need_actions: bool = True):
        """Eq. 8-13: (H_bar^S, H_bar^A), each (B, K, embed_dim).

        ``hide_actions`` (B, K) bool replaces those action tokens by a learned mask token (SMART's
        masked objectives); ``causal=False`` lifts the time rule in the inter-modal attention (masked
        hindsight control only). ``need_actions=False`` says only H_bar^S is needed (the decoder reads it
        alone, so :meth:`forward` does this): with ``cfg.fast`` the model then skips what only H_bar^A
        needs (the action half of the last dual block; the whole action stream in ablation (e)) and
        returns (H_bar^S, None). Inputs are assumed validated.
        """
        B, K = states.shape[:2]
        positions = window_positions(timesteps, K, states.device)
        hs, ha = self.embed_s(states), self.embed_a(actions)                # Eq. 8: one stream each
        if hide_actions is not None:
            ha = torch.where(hide_actions.unsqueeze(-1), self.mask_token.to(ha.dtype), ha)
        hs, ha = self.drop(hs), self.drop(ha)
        skip_a = self.cfg.fast and not need_actions and self.inter_kind is None  # (e): H^A feeds nothing
        for block_s, block_a in zip(self.intra_s, self.intra_a):            # Eq. 9-10
            hs, ha = block_s(hs, mask), (ha if skip_a else block_a(ha, mask))
        if self.inter_kind == "dt":
            pe = sinusoidal_positions(positions, hs.shape[-1], self.cfg.pos_base).to(hs.dtype)
            x = interleave(hs + pe, ha + pe)
            token_mask = None if mask is None else mask.repeat_interleave(2, dim=1)
            for block in self.inter:
                x = block(x, token_mask, causal)
            hs, ha = deinterleave(x)
        else:
            last = len(self.inter) - 1
            for i, block in enumerate(self.inter):                          # Eq. 11-13
                hs, ha = block(hs, ha, mask, positions if i == 0 else None, causal,
                               need_actions=need_actions or i < last)
        return self.ln_s(hs), (self.ln_a(ha) if need_actions or not self.cfg.fast else None)

    def forward(self, states, actions, cond, mask=None, timesteps=None):
        states, actions, cond, mask, timesteps = check_inputs(self.cfg, states, actions, cond, mask,
                                                              timesteps)
        if cond is None:
            raise ValueError("cond (advantages or returns-to-go, (B, K)) is required")
        hs, _ = self.encode(states, actions, mask, timesteps, need_actions=False)
        positions = window_positions(timesteps, states.shape[1], states.device)
        return self.decoder(cond / self.cfg.cond_scale, hs, mask, positions)   # Eq. 14-15

    def loss(self, batch) -> torch.Tensor:
        """Eq. 16 on a :class:`cgm_lite.mdi.windows.WindowBatch` (or anything with the same fields)."""
        pred = self(batch.states, batch.actions, batch.cond, batch.mask, batch.timesteps)
        return action_loss(pred, batch.actions, batch.mask)
