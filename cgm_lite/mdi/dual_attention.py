"""Inter-modal interaction: the dual Transformer (paper Eq. 11-13, Fig. 4), and a plain causal block.

After the ConvFormers, the state stream H^S and the action stream H^A exchange information:

1. Eq. 11: sinusoidal positions are added to both streams.
2. LayerNorm, then interleave: H_bar = (H^S_1, H^A_1, ..., H^S_N, H^A_N)  (2N tokens).
3. Eq. 12: keys and values from H_bar (one f_k, one f_v); queries from H^S and from H^A.
4. Eq. 13: two multi-head cross-attentions, X_S = MHA(Q^S, K, V), X_A = MHA(Q^A, K, V), under the
   causal rule: state query t sees s_<=t and a_<t; action query t sees s_<=t and a_<=t.
5. Residual, then LN + FFN + residual per stream, giving H_bar^S and H_bar^A.

Eq. 12 writes a single f_q while the text speaks of "two independent Transformer modules": we give each
stream its own query projection, output projection and FFN, and share f_k, f_v as Eq. 12 writes.

Implementation trick (also a lesson of notebook 05): put state query t at position 2t and action query t
at position 2t+1 of the interleaved order. Then both causal rules are one rule, "a query sees the keys at
positions <= its own", so the two cross-attentions run as ONE batched attention call with an ordinary
causal mask over 2N positions. (With all weights shared the block would be exactly causal
self-attention over the interleaved sequence, which is ablation (c)'s DT block.)
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from cgm_lite.layers import Dropout
from cgm_lite.mdi.convformer import FeedForward


def sinusoidal_positions(positions: torch.Tensor, dim: int, base: float = 10000.0) -> torch.Tensor:
    """Eq. 11: PE(pos, 2i) = sin(pos / base^(2i/d)), PE(pos, 2i+1) = cos(pos / base^(2i/d)).

    ``positions`` is any integer or float tensor (window index 0..K-1 or the episode timestep);
    returns ``positions.shape + (dim,)``. The paper prints base 1000; the default 10000 is explained in
    :class:`cgm_lite.config.MDIConfig`.
    """
    if dim % 2:
        raise ValueError(f"dim must be even (sine/cosine pairs), got {dim}")
    i2 = torch.arange(0, dim, 2, device=positions.device, dtype=torch.float32)  # the 2i of Eq. 11
    freq = torch.exp(-math.log(base) * i2 / dim)                                  # base^(-2i/d)
    angle = positions.to(torch.float32).unsqueeze(-1) * freq
    return torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1).flatten(-2)  # sin, cos, sin, ...


def interleave(hs: torch.Tensor, ha: torch.Tensor) -> torch.Tensor:
    """(B, N, d) and (B, N, d) -> H_bar = (B, 2N, d) in the order s1, a1, s2, a2, ..."""
    if hs.shape != ha.shape:
        raise ValueError(f"state and action streams must have the same shape, got {tuple(hs.shape)} "
                         f"and {tuple(ha.shape)}")
    return torch.stack([hs, ha], dim=2).flatten(1, 2)


def deinterleave(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`interleave`: (B, 2N, d) -> (states (B, N, d), actions (B, N, d))."""
    h = h.unflatten(1, (-1, 2))
    return h[:, :, 0], h[:, :, 1]


def dual_attention_rule(n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The causal rule of Eq. 13 as two bool tables over the keys (s1, a1, ..., sN, aN).

    Returns (state_allowed (N, 2N), action_allowed (N, 2N)): state query t may see s_<=t and a_<t,
    action query t may see s_<=t and a_<=t (t counted from 0 here).
    """
    key_t = torch.arange(2 * n) // 2          # time step of each key
    key_is_action = torch.arange(2 * n) % 2 == 1
    t = torch.arange(n).unsqueeze(1)
    state_allowed = (key_t <= t) & ~(key_is_action & (key_t == t))
    action_allowed = key_t <= t
    return state_allowed, action_allowed


def allowed_keys(q_order: torch.Tensor, k_order: torch.Tensor, q_real: torch.Tensor | None = None,
                 k_real: torch.Tensor | None = None, causal: bool = True) -> torch.Tensor | None:
    """Bool (B or 1, 1, Lq, Lk) table of which key each query may attend to (None: all of them).

    ``q_order`` (Lq,) and ``k_order`` (Lk,) place queries and keys on one time line (the interleaved
    order s1=0, a1=1, s2=2, ...); causal means a query sees the keys at or before its own place.
    ``q_real`` (B, Lq) / ``k_real`` (B, Lk) mark real tokens: a real query never sees a padded key, a
    padded query may see every key it is causally allowed to (it always has one, itself), so no softmax
    row is empty and padded outputs stay finite (they are ignored downstream).
    """
    if not causal and k_real is None:
        return None
    allowed = torch.ones(1, len(q_order), len(k_order), dtype=torch.bool, device=q_order.device)
    if causal:
        allowed = allowed & (k_order[None, :] <= q_order[:, None])
    if k_real is not None:
        allowed = allowed & (k_real.unsqueeze(1) | ~q_real.unsqueeze(2))  # (B, Lq, Lk)
    return allowed.unsqueeze(1)


def causal_keys(length: int, mask: torch.Tensor | None, causal: bool = True, device=None):
    """:func:`allowed_keys` for self-attention over one sequence of ``length`` tokens."""
    order = torch.arange(length, device=device if mask is None else mask.device)
    return allowed_keys(order, order, mask, mask, causal)


def multihead_attention(q, k, v, n_heads: int, allowed=None, causal=False, dropout_p: float = 0.0,
                        need_weights: bool = False):
    """Scaled dot-product attention with ``n_heads`` heads; q (B, Lq, d), k and v (B, Lk, d).

    Returns (output (B, Lq, d), weights (B, heads, Lq, Lk) or None). ``causal=True`` with
    ``allowed=None`` uses the lower-triangular mask without materialising it.
    """
    B, Lq, d = q.shape
    split = lambda x: x.unflatten(-1, (n_heads, d // n_heads)).transpose(1, 2)  # noqa: E731
    q, k, v = split(q), split(k), split(v)
    if need_weights:  # explicit path, for the attention maps of notebook 05
        scores = q @ k.transpose(-2, -1) / math.sqrt(d // n_heads)
        if allowed is None and causal:
            allowed = torch.ones(Lq, k.shape[2], dtype=torch.bool, device=q.device).tril()
        if allowed is not None:
            scores = scores.masked_fill(~allowed, float("-inf"))
        w = scores.softmax(-1)
        out = F.dropout(w, dropout_p) @ v
    else:
        w = None
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed, dropout_p=dropout_p,
                                             is_causal=causal and allowed is None)
    return out.transpose(1, 2).flatten(2), w


class DualTransformerBlock(nn.Module):
    """Eq. 11-13: two parallel causal cross-attentions (state queries, action queries) over H_bar.

    forward(hs, ha, mask, positions, causal) -> (H_bar^S, H_bar^A), each (B, N, dim). ``positions``
    (B, N) or (N,): if given, Eq. 11's sinusoids are added first (the encoder passes them to its first
    block only). ``causal=False`` lifts the time rule (bidirectional; used only by SMART's masked
    hindsight control in :mod:`cgm_lite.mdi.pretrain`).
    """

    def __init__(self, dim: int, n_heads: int = 2, dropout: float = 0.0, ffn_mult: int = 4,
                 pos_base: float = 10000.0, fast: bool = True):
        super().__init__()
        if dim % n_heads:
            raise ValueError(f"dim ({dim}) must be divisible by n_heads ({n_heads})")
        self.n_heads, self.dropout, self.pos_base, self.fast = n_heads, dropout, pos_base, fast
        self.ln_s, self.ln_a = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.q_s, self.q_a = nn.Linear(dim, dim), nn.Linear(dim, dim)  # f_q of each Transformer
        self.kv = nn.Linear(dim, 2 * dim)                                # f_k, f_v (shared, Eq. 12)
        self.out_s, self.out_a = nn.Linear(dim, dim), nn.Linear(dim, dim)
        self.drop = Dropout(dropout)
        self.ln2_s, self.ln2_a = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.ffn_s = FeedForward(dim, ffn_mult, dropout)
        self.ffn_a = FeedForward(dim, ffn_mult, dropout)

    def _run(self, hs, ha, mask, positions, causal, need_weights, need_actions=True):
        # The CPU speed paths (self.fast; the same numbers, tested): without the action queries when only
        # H_bar^S is needed, and the built-in causal mask when there is no padding to mask.
        need_actions = need_actions or not self.fast
        if positions is not None:  # Eq. 11
            pe = sinusoidal_positions(positions, hs.shape[-1], self.pos_base).to(hs.dtype)
            hs, ha = hs + pe, ha + pe
        N = hs.shape[1]
        ns, na = self.ln_s(hs), self.ln_a(ha)
        k, v = self.kv(interleave(ns, na)).chunk(2, dim=-1)              # Eq. 12, keys/values of H_bar
        k_order = torch.arange(2 * N, device=hs.device)
        k_real = None if mask is None else mask.repeat_interleave(2, dim=1)
        if need_actions:
            q, q_order, q_real = interleave(self.q_s(ns), self.q_a(na)), k_order, k_real  # Q^S, Q^A
        else:  # the state queries alone (at places 2t): all the decoder needs from the last block
            q, q_order, q_real = self.q_s(ns), 2 * torch.arange(N, device=hs.device), mask
        fast_causal = self.fast and causal and mask is None and need_actions  # lower-triangular mask
        allowed = None if fast_causal else allowed_keys(q_order, k_order, q_real, k_real, causal)
        x, w = multihead_attention(q, k, v, self.n_heads, allowed, fast_causal,
                                   self.dropout if self.training else 0.0, need_weights)  # Eq. 13
        xs, xa = deinterleave(x) if need_actions else (x, None)
        hs = hs + self.drop(self.out_s(xs))
        hs = hs + self.ffn_s(self.ln2_s(hs))
        if need_actions:
            ha = ha + self.drop(self.out_a(xa))
            ha = ha + self.ffn_a(self.ln2_a(ha))
        return hs, (ha if need_actions else None), w

    def forward(self, hs, ha, mask=None, positions=None, causal: bool = True, need_actions: bool = True):
        """(H_bar^S, H_bar^A); ``need_actions=False`` says H_bar^A is not needed (the fast path then skips
        it and returns None in its place)."""
        hs, ha, _ = self._run(hs, ha, mask, positions, causal, False, need_actions)
        return hs, ha

    def attention_maps(self, hs, ha, mask=None, positions=None, causal: bool = True) -> torch.Tensor:
        """Attention weights (B, heads, 2N, 2N): row 2t is state query t, row 2t+1 action query t."""
        return self._run(hs, ha, mask, positions, causal, True)[2]


class CausalSelfAttentionBlock(nn.Module):
    """A GPT / Decision-Transformer block: x + MHA(LN x) under a causal mask, then x + FFN(LN x).

    Used by the DT baseline and by ablations (b), (c), (f). Input (B, L, dim), ``mask`` (B, L).
    """

    def __init__(self, dim: int, n_heads: int = 2, dropout: float = 0.0, ffn_mult: int = 4):
        super().__init__()
        if dim % n_heads:
            raise ValueError(f"dim ({dim}) must be divisible by n_heads ({n_heads})")
        self.n_heads, self.dropout = n_heads, dropout
        self.ln1, self.ln2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.drop = Dropout(dropout)
        self.ffn = FeedForward(dim, ffn_mult, dropout)

    def forward(self, x, mask=None, causal: bool = True):
        q, k, v = self.qkv(self.ln1(x)).chunk(3, dim=-1)
        allowed = causal_keys(x.shape[1], mask, causal) if mask is not None else None
        a, _ = multihead_attention(q, k, v, self.n_heads, allowed, causal and allowed is None,
                                   self.dropout if self.training else 0.0)
        x = x + self.drop(self.out(a))
        return x + self.ffn(self.ln2(x))
