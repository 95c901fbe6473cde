"""The layers every network shares: the one MLP builder (V(s) and c(s), the decoder of Eq. 15, the
pre-training heads, DT's read-out, the MLP agents) and the one dropout (every sequence model)."""
from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F

_LANES = 4  # 16-bit random lanes per 64-bit draw


def dropout_keep_mask(shape, p: float, device=None) -> torch.Tensor:
    """A bool mask of ``shape``, True (keep) with probability 1 - p, each element independent.

    The CPU speed path of dropout: ``torch.bernoulli`` draws one random number per element; here one
    64-bit draw of torch's generator gives four independent 16-bit lanes, each compared with a threshold,
    so p is rounded to a multiple of 1/65536 (0.1 -> 0.100006). Seeded and checkpointed with torch's RNG.
    """
    n = 1
    for s in shape:
        n *= int(s)
    draws = torch.randint(-2**63, 2**63 - 1, ((n + _LANES - 1) // _LANES,), dtype=torch.int64, device=device)
    lanes = draws.view(torch.int16)[:n].view(shape)            # uniform over [-32768, 32767]
    return lanes >= round(p * 65536) - 32768


class Dropout(nn.Module):
    """Inverted dropout: in training, zero each element with probability p and scale the rest by
    1 / (1 - p); the identity in eval mode (Srivastava et al. 2014).

    ``fast=True`` draws the mask with :func:`dropout_keep_mask` (about half the time of
    ``nn.Dropout`` forward and backward on this CPU, see benchmarks/bench_throughput.py); ``False`` is
    ``torch.nn.functional.dropout``. The two give the same distribution, not the same masks.
    """

    def __init__(self, p: float = 0.0, fast: bool = True):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout p must be in [0, 1), got {p!r}")
        self.p, self.fast = float(p), fast

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if not self.fast:
            return F.dropout(x, self.p, True)
        keep = dropout_keep_mask(x.shape, self.p, x.device)
        return x * keep.to(x.dtype).mul_(1.0 / (1.0 - self.p))

    def extra_repr(self) -> str:
        return f"p={self.p}, fast={self.fast}"


def use_fast_dropout(model: nn.Module, fast: bool) -> nn.Module:
    """Set ``fast`` on every :class:`Dropout` of ``model`` (the sequence models follow ``MDIConfig.fast``)."""
    for m in model.modules():
        if isinstance(m, Dropout):
            m.fast = fast
    return model


def mlp(in_dim: int, hidden: int, n_hidden: int, out_dim: int, dropout: float = 0.0,
        tanh: bool = False) -> nn.Sequential:
    """``n_hidden`` layers Linear -> ReLU (-> Dropout when ``dropout`` > 0), then Linear to ``out_dim``;
    ``tanh`` squashes the output into [-1, 1] (MuJoCo's action box). ACT's V and c(s): 3 x 256."""
    layers, d = [], in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(d, hidden), nn.ReLU()] + ([Dropout(dropout)] if dropout > 0 else [])
        d = hidden
    layers.append(nn.Linear(d, out_dim))
    if tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)
