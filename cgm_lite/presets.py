"""Model configuration of the MDI stage (CGM, DT, BC) and its two presets, ``lesson`` and ``paper``.

One dataclass, :class:`MDIConfig`, sizes every model of this stage, so CGM and its baselines are
compared at equal width. Two presets:

- ``lesson``: small enough that a few hundred updates run in seconds on a 2-core CPU (notebooks).
- ``paper``: the paper's Table 2 (the MDI layer sizes) is **missing from the text we have**, so we
  take the transformer actor of ACT (Gao et al. AAAI 2024), the model CGM builds on and whose
  advantage-module settings the paper says it reuses: embedding 128, 2 layers, 2 heads, dropout 0.1,
  context 20. The convolution window 6 comes from Decision ConvFormer (Kim et al. ICLR 2024).

The training settings the paper does report (batch 64, lr 1e-4, 10k warm-up steps, grad-norm clip 0.25,
weight decay 1e-4, Adam betas (0.9, 0.999), 300k-500k steps) belong to the training loop, not here.

This module also holds :func:`check_inputs`, the input contract every model of the stage shares.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import torch

# Ablation II of the paper (Fig. 7, Table 7): the letter -> what changes in the MDI module.
ABLATIONS: dict[str, str] = {
    "a": "ConvFormer -> plain convolution module (conv block + residual, no LayerNorm, no FFN)",
    "b": "ConvFormer -> DT-style causal self-attention block (per modality)",
    "c": "dual Transformer -> DT (one causal Transformer over the interleaved s1, a1, ..., sN, aN)",
    "d": "no ConvFormer (embeddings go straight into the dual Transformer)",
    "e": "no dual Transformer (the ConvFormer outputs go straight to the decoder)",
    "f": "decoder MLP -> DT-style causal Transformer over (AE_hat_1, H_S_1, ..., AE_hat_N, H_S_N)",
}
CONDITIONINGS = ("advantage", "rtg")


@dataclass
class MDIConfig:
    """Sizes and switches of the MDI models (CGM, DecisionTransformer, BCPolicy).

    ``conditioning`` selects what the scalar per-step input means: ``"advantage"`` (CGM, AE_t) or
    ``"rtg"`` (return-to-go: the paper's No-AE ablation I, and the classic DT). The network is the
    same; the input is divided by ``cond_scale`` (DT divides returns by ~1000; advantages are already
    O(1) after GAE normalisation, so 1.0).

    ``pos_base`` is the base of the sinusoidal positions (Eq. 11). The paper prints 1000^(2i/d); we use
    Vaswani et al.'s 10000 by default: Eq. 11 otherwise copies the standard formula, so 1000 looks like a
    typo, and 10000 keeps the slowest wavelength (2*pi*10000) far above the longest episode (1000 steps),
    so episode timesteps never alias. Set ``pos_base=1000.0`` to follow the printed Eq. 11 literally.
    """
    obs_dim: int
    act_dim: int
    embed_dim: int = 64
    n_layers: int = 1            # ConvFormer blocks per modality, dual-Transformer blocks, DT blocks
    n_heads: int = 2
    context: int = 20            # K, tokens per modality in a window
    dropout: float = 0.1
    conv_window: int = 6         # L, taps of each causal 1-D convolution (Decision ConvFormer: 6)
    depthwise: bool = True       # one filter per channel (Decision ConvFormer); False: full channel mixing
    ffn_mult: int = 4            # hidden width of the feed-forward networks = ffn_mult * embed_dim
    pos_base: float = 10000.0    # Eq. 11 (see the docstring)
    conditioning: str = "advantage"
    cond_scale: float = 1.0
    ablation: str | None = None  # None = full CGM; "a".."f" = ablation II (see ABLATIONS)
    max_timestep: int = 1000     # size of DT's learned timestep table (CGM uses sinusoids, no table)

    def __post_init__(self):
        for name in ("obs_dim", "act_dim", "embed_dim", "n_layers", "n_heads", "context", "conv_window",
                     "ffn_mult", "max_timestep"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.embed_dim % self.n_heads:
            raise ValueError(f"embed_dim ({self.embed_dim}) must be divisible by n_heads ({self.n_heads})")
        if self.embed_dim % 2:
            raise ValueError(f"embed_dim must be even (sine/cosine pairs of Eq. 11), got {self.embed_dim}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.conditioning not in CONDITIONINGS:
            raise ValueError(f"conditioning must be one of {CONDITIONINGS}, got {self.conditioning!r}")
        if not self.cond_scale > 0:
            raise ValueError(f"cond_scale must be > 0, got {self.cond_scale}")
        if not self.pos_base > 1:
            raise ValueError(f"pos_base must be > 1, got {self.pos_base}")
        if self.ablation is not None and self.ablation not in ABLATIONS:
            raise ValueError(f"ablation must be None or one of {sorted(ABLATIONS)}, got {self.ablation!r}")

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, dict] = {
    # trains a few hundred updates in seconds on this 2-core CPU
    "lesson": dict(embed_dim=64, n_layers=1, n_heads=2, context=20, dropout=0.1),
    # Table 2 is missing from our text: ACT's transformer actor (128 wide, 2 layers, 2 heads)
    "paper": dict(embed_dim=128, n_layers=2, n_heads=2, context=20, dropout=0.1),
}


def make_config(preset: str, obs_dim: int, act_dim: int, **overrides) -> MDIConfig:
    """``MDIConfig`` of a named preset ("lesson" or "paper"), with any field overridden by keyword."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    cfg = MDIConfig(obs_dim=obs_dim, act_dim=act_dim, **PRESETS[preset])
    return replace(cfg, **overrides) if overrides else cfg


def lesson(obs_dim: int, act_dim: int, **overrides) -> MDIConfig:
    """The notebook size: embed 64, 1 layer, 2 heads, context 20, dropout 0.1."""
    return make_config("lesson", obs_dim, act_dim, **overrides)


def paper(obs_dim: int, act_dim: int, **overrides) -> MDIConfig:
    """Stand-in for the paper's missing Table 2: ACT's actor size (embed 128, 2 layers, 2 heads)."""
    return make_config("paper", obs_dim, act_dim, **overrides)


def check_inputs(cfg: MDIConfig, states, actions, cond=None, mask=None, timesteps=None):
    """Validate one batch of windows; return (states, actions, cond (B,K,1) or None, mask, timesteps).

    states (B,K,obs_dim), actions (B,K,act_dim), cond (B,K) or (B,K,1), mask (B,K) bool (True = real
    token; padding sits at the left of a window, as in DT), timesteps (B,K) integers. K may be shorter
    than ``cfg.context`` (the first steps of an episode) but not longer.
    """
    if not torch.is_tensor(states) or states.dim() != 3 or states.shape[-1] != cfg.obs_dim:
        raise ValueError(f"states must be a tensor (B, K, obs_dim={cfg.obs_dim}), got "
                         f"{getattr(states, 'shape', type(states))}")
    B, K = states.shape[:2]
    if K < 1 or K > cfg.context:
        raise ValueError(f"window length K must be in [1, context={cfg.context}], got {K}")
    if not torch.is_tensor(actions) or tuple(actions.shape) != (B, K, cfg.act_dim):
        raise ValueError(f"actions must be a tensor ({B}, {K}, act_dim={cfg.act_dim}), got "
                         f"{getattr(actions, 'shape', type(actions))}")
    if cond is not None:
        if not torch.is_tensor(cond):
            raise ValueError(f"cond must be a tensor (B, K) or (B, K, 1), got {type(cond)}")
        if cond.dim() == 2:
            cond = cond.unsqueeze(-1)
        if tuple(cond.shape) != (B, K, 1):
            raise ValueError(f"cond (advantage or return-to-go) must be ({B}, {K}) or ({B}, {K}, 1), "
                             f"got {tuple(cond.shape)}")
        cond = cond.to(states.dtype)
    if mask is not None:
        if not torch.is_tensor(mask) or tuple(mask.shape) != (B, K):
            raise ValueError(f"mask must be a bool tensor ({B}, {K}), got {getattr(mask, 'shape', mask)}")
        if mask.dtype != torch.bool:
            if mask.dtype.is_floating_point or not ((mask == 0) | (mask == 1)).all():
                raise ValueError(f"mask must be bool (True = real token) or 0/1 integers, got {mask.dtype}")
            mask = mask.bool()
    if timesteps is not None:
        if not torch.is_tensor(timesteps) or tuple(timesteps.shape) != (B, K) or \
                timesteps.dtype.is_floating_point:
            raise ValueError(f"timesteps must be an integer tensor ({B}, {K}), got "
                             f"{getattr(timesteps, 'shape', timesteps)}")
        if (timesteps < 0).any():
            raise ValueError("timesteps must be >= 0")
    return states, actions, cond, mask, timesteps
