"""Intra-modal interaction: the ConvFormer block (paper Eq. 9-10, Fig. 3).

A ConvFormer is a Transformer block whose token mixer is a convolution instead of attention
(Decision ConvFormer, Kim et al. ICLR 2024). CGM runs one on the state sequence and another on the
action sequence, separately, so each modality first mixes with its own recent past:

    Z1  = X + ConvBlock(LN(X))          conv block = two causal 1-D convolutions, each followed by ReLU
    H   = Z1 + FFN(LN(Z1))              Eq. 10

Causality: Eq. 9 as printed, y_i = sum_j w_j x_{i+j}, looks *forward* (that is what a deep-learning
"convolution", really a correlation, does with symmetric padding). A policy must not see the future, so
we shift the window to end at i: pad L-1 zeros on the left only, so y_i = sum_j w_j x_{i+j-(L-1)} and
output i depends on x_{i-L+1..i}. Two stacked convolutions see 2L-1 steps back (notebook 04 draws it).

Padding: windows are left-padded (mask False). Padded tokens are zeroed right before every convolution,
so a real token sees exactly what it would see at the start of an unpadded sequence (zeros), and the
content of padding slots never reaches a real token.
"""
from __future__ import annotations

import functools

import torch
import torch.nn as nn
import torch.nn.functional as F

from cgm_lite.layers import Dropout


def causal_conv1d(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None,
                  groups: int = 1) -> torch.Tensor:
    """Eq. 9 made causal: y_i = sum_{j=0}^{L-1} w_j x_{i+j-(L-1)} (zeros before the first token).

    x (B, K, C_in), weight (C_out, C_in / groups, L) as in ``nn.Conv1d``; returns (B, K, C_out).
    Output i depends on inputs i-L+1 .. i only.
    """
    if x.dim() != 3:
        raise ValueError(f"x must be (B, K, channels), got shape {tuple(x.shape)}")
    L = weight.shape[-1]
    xt = F.pad(x.transpose(1, 2), (L - 1, 0))  # left padding only
    return F.conv1d(xt, weight, bias, groups=groups).transpose(1, 2)


@functools.lru_cache(maxsize=32)
def _shift_basis(L: int, K: int, device: str) -> torch.Tensor:
    """(L, K*K) 0/1 matrices, flattened: basis[j] has ones where output i reads input i - (L-1-j)."""
    t = torch.arange(K, device=device)
    lag = t[:, None] - t[None, :]                                          # i - j
    return (lag[None] == (L - 1 - torch.arange(L, device=device))[:, None, None]).flatten(1).float()


def causal_conv_matrix(weight: torch.Tensor, K: int) -> torch.Tensor:
    """The depthwise causal convolution over K steps as one matrix per channel, (C, K, K).

    ``weight`` (C, 1, L) as in a depthwise ``nn.Conv1d``. Entry [c, i, j] = w_c[L-1-(i-j)] when
    0 <= i-j < L, else 0: lower triangular (causal) and banded (L taps). Notebook 04 draws it.
    Built as w @ (fixed 0/1 shift matrices), so its gradient is one small matmul too.
    """
    C, _, L = weight.shape
    basis = _shift_basis(L, K, str(weight.device)).to(weight.dtype)
    return (weight[:, 0, :] @ basis).view(C, K, K)


def depthwise_causal_conv(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None):
    """Same result as ``causal_conv1d(x, weight, bias, groups=C)``, computed as a batched matmul.

    The CPU speed path of the convolution (``MDIConfig.fast``): for short windows (K = 20) one (K x K)
    matrix per channel is cheaper on a CPU than the depthwise convolution kernel, mostly in the backward
    pass (see benchmarks/bench_updates.py).
    """
    B, K, C = x.shape
    y = torch.bmm(causal_conv_matrix(weight, K).to(x.dtype), x.permute(2, 1, 0).contiguous())  # (C,K,B)
    y = y.permute(2, 1, 0)
    return y if bias is None else y + bias.to(y.dtype)


def receptive_field(window: int, n_convs: int = 2) -> int:
    """How many steps (the current one included) ``n_convs`` stacked causal convolutions see."""
    if window < 1 or n_convs < 1:
        raise ValueError(f"window and n_convs must be >= 1, got {window} and {n_convs}")
    return n_convs * (window - 1) + 1


def _zero_padding(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    return x if mask is None else x * mask.unsqueeze(-1).to(x.dtype)


class ConvBlock(nn.Module):
    """The paper's conv block: two causal 1-D convolutions, each followed by ReLU (Eq. 9).

    ``depthwise=True`` gives each channel its own L-tap filter (Decision ConvFormer's token mixer,
    cheap); ``False`` mixes all channels in every tap (a full Conv1d). ``fast``: a depthwise convolution
    runs as :func:`depthwise_causal_conv` (the same numbers) instead of :func:`causal_conv1d`.
    """

    def __init__(self, dim: int, window: int = 6, depthwise: bool = True, fast: bool = True):
        super().__init__()
        self.groups = dim if depthwise else 1
        self.fast = fast and depthwise and dim > 1
        self.convs = nn.ModuleList(nn.Conv1d(dim, dim, window, groups=self.groups) for _ in range(2))

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        for conv in self.convs:
            x = _zero_padding(x, mask)
            if self.fast:
                x = depthwise_causal_conv(x, conv.weight, conv.bias)
            else:
                x = causal_conv1d(x, conv.weight, conv.bias, self.groups)
            x = F.relu(x)
        return x


class FeedForward(nn.Module):
    """Position-wise FFN of a Transformer: Linear -> GELU -> Linear -> dropout (also used by Eq. 13)."""

    def __init__(self, dim: int, mult: int = 4, dropout: float = 0.0):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(dim, mult * dim), nn.GELU(), nn.Linear(mult * dim, dim),
                                 Dropout(dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ConvFormerBlock(nn.Module):
    """Eq. 9-10: Z1 = X + ConvBlock(LN(X)); H = Z1 + FFN(LN(Z1)). Input and output (B, K, dim)."""

    def __init__(self, dim: int, window: int = 6, dropout: float = 0.0, ffn_mult: int = 4,
                 depthwise: bool = True, fast: bool = True):
        super().__init__()
        self.ln1 = nn.LayerNorm(dim)
        self.conv = ConvBlock(dim, window, depthwise, fast)
        self.drop = Dropout(dropout)
        self.ln2 = nn.LayerNorm(dim)
        self.ffn = FeedForward(dim, ffn_mult, dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        z1 = x + self.drop(self.conv(self.ln1(x), mask))
        return z1 + self.ffn(self.ln2(z1))


class ConvModule(nn.Module):
    """Ablation II (a): a plain convolution module in place of the ConvFormer: X + ConvBlock(X)."""

    def __init__(self, dim: int, window: int = 6, dropout: float = 0.0, depthwise: bool = True,
                 fast: bool = True):
        super().__init__()
        self.conv = ConvBlock(dim, window, depthwise, fast)
        self.drop = Dropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return x + self.drop(self.conv(x, mask))
