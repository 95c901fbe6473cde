"""The one MLP builder, shared by V(s) and c(s), the decoder of Eq. 15, the pre-training heads, DT's
read-out, and the MLP agents (BC, RvS, IQL, CQL)."""
from __future__ import annotations

from torch import nn


def mlp(in_dim: int, hidden: int, n_hidden: int, out_dim: int, dropout: float = 0.0,
        tanh: bool = False) -> nn.Sequential:
    """``n_hidden`` layers Linear -> ReLU (-> Dropout when ``dropout`` > 0), then Linear to ``out_dim``;
    ``tanh`` squashes the output into [-1, 1] (MuJoCo's action box). ACT's V and c(s): 3 x 256."""
    layers, d = [], in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(d, hidden), nn.ReLU()] + ([nn.Dropout(dropout)] if dropout > 0 else [])
        d = hidden
    layers.append(nn.Linear(d, out_dim))
    if tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)
