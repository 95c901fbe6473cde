"""Checkers for the exercises of notebook 05 (dual attention): interleaving the two streams, the causal
rule (measured on the library's block, by perturbation), and the two cross-attentions of Eq. 12-13. Each
names the likely mistakes: concatenating instead of interleaving, actions first; one query projection for
both streams, the two rules swapped, no rule at all, scores not scaled by sqrt(d_head), a missing residual."""
from __future__ import annotations

import math

import numpy as np
import torch

from cgm_lite.exercises.answers import call, checker, compare
from cgm_lite.mdi.dual_attention import DualTransformerBlock, dual_attention_rule, interleave

# ----------------------------------------------------------------------------- interleaving


@checker
def check_interleave(fn) -> None:
    """Exercise 05.1: ``fn(hs, ha)`` -> H_bar (B, 2N, d) in the order s1, a1, s2, a2, ..."""
    g = torch.Generator().manual_seed(0)
    for B, N, d in [(1, 3, 1), (2, 5, 4), (3, 1, 2)]:
        hs, ha = torch.randn(B, N, d, generator=g), torch.randn(B, N, d, generator=g)
        got = call(fn, hs.clone(), ha.clone(), what="my_interleave")
        compare(got, interleave(hs, ha), f"streams ({B}, {N}, {d})",
                [(torch.cat([hs, ha], 1), "that puts all the states first and then all the actions; the order "
                                          "is s1, a1, s2, a2, ... (stack along a new axis after the step axis, "
                                          "then flatten)"),
                 (interleave(ha, hs), "each state comes before its action: s1, a1, s2, a2, ...")])
    print("Correct: H_bar = (s1, a1, s2, a2, ...): torch.stack([hs, ha], dim=2).flatten(1, 2) is one way.")


# ----------------------------------------------------------------------------- Eq. 12-13


def _attend(q, k, v, allowed, heads: int, scale: bool = True):
    B, Lq, d = q.shape
    split = lambda z: z.view(B, -1, heads, d // heads).transpose(1, 2)  # noqa: E731
    scores = split(q) @ split(k).transpose(-2, -1) / (math.sqrt(d // heads) if scale else 1.0)
    if allowed is not None:
        scores = scores.masked_fill(~allowed, float("-inf"))
    return (scores.softmax(-1) @ split(v)).transpose(1, 2).reshape(B, Lq, d)


def _dual_by_hand(blk, hs, ha, q_a=None, rules=None, scale=True, residual=True):
    n = hs.shape[1]
    s_rule, a_rule = dual_attention_rule(n) if rules is None else rules
    ns, na = blk.ln_s(hs), blk.ln_a(ha)
    k, v = blk.kv(interleave(ns, na)).chunk(2, dim=-1)
    xs = _attend(blk.q_s(ns), k, v, s_rule, blk.n_heads, scale)
    xa = _attend((q_a or blk.q_a)(na), k, v, a_rule, blk.n_heads, scale)
    base_s, base_a = (hs, ha) if residual else (0.0, 0.0)
    S = base_s + blk.out_s(xs)
    A = base_a + blk.out_a(xa)
    return torch.cat([S + blk.ffn_s(blk.ln2_s(S)), A + blk.ffn_a(blk.ln2_a(A))], 1)


def dual_mistakes(blk, hs, ha) -> list:
    """(output: the two streams concatenated along the steps, hint) of the likely wrong dual blocks."""
    n = hs.shape[1]
    s_rule, a_rule = dual_attention_rule(n)
    none = torch.ones(n, 2 * n, dtype=torch.bool)
    with torch.no_grad():
        return [(_dual_by_hand(blk, hs, ha, q_a=blk.q_s), "each stream has its own query projection: Q^S from "
                                                          "blk.q_s, Q^A from blk.q_a (keys and values are shared)"),
                (_dual_by_hand(blk, hs, ha, rules=(a_rule, s_rule)), "the two rules are swapped: a STATE query t "
                                                                    "must not see a_t, an action query may"),
                (_dual_by_hand(blk, hs, ha, rules=(none, none)), "without the causal rule every query sees the "
                                                                 "whole window, the future included"),
                (_dual_by_hand(blk, hs, ha, scale=False), "divide the scores by sqrt(d_head) = sqrt(d / heads) "
                                                          "before the softmax"),
                (_dual_by_hand(blk, hs, ha, residual=False), "each stream keeps its residual: S = H^S + "
                                                             "out_s(X_S), then S + FFN(LN(S))")]


@checker
def check_dual_block(fn) -> None:
    """Exercise 05.3: ``fn(blk, HS, HA)`` -> (S, A), each (B, N, d): Eq. 12-13 from ``blk``'s own layers
    (``ln_s``, ``ln_a``, ``kv``, ``q_s``, ``q_a``, ``out_s``, ``out_a``, ``ln2_s``, ``ln2_a``, ``ffn_s``,
    ``ffn_a``), eval mode, no padding."""
    torch.manual_seed(1)
    for B, N, d, heads in [(2, 4, 8, 2), (1, 6, 16, 4), (3, 2, 4, 1)]:
        blk = DualTransformerBlock(d, n_heads=heads).eval()
        hs, ha = torch.randn(B, N, d), torch.randn(B, N, d)
        with torch.no_grad():
            got = call(fn, blk, hs.clone(), ha.clone(), what="dual_block")
            if not (isinstance(got, tuple) and len(got) == 2):
                raise AssertionError("return the pair (S, A): the state stream and the action stream")
            want = torch.cat(blk(hs, ha), 1)
            compare(torch.cat([torch.as_tensor(x) for x in got], 1), want,
                    f"streams ({B}, {N}, {d}) with {heads} head(s) (S and A side by side)", dual_mistakes(blk, hs, ha),
                    atol=1e-4)
    print("Correct: keys and values from the interleaved H_bar, one query projection per stream, each under "
          "its own causal rule, then residual and FFN per stream.")


# ----------------------------------------------------------------------------- the rule, measured


@torch.no_grad()
def measured_dual_dependencies(n: int, dim: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Which keys (s1, a1, ..., sn, an) change each state / action output of a random dual block.

    Returns (state_depends (n, 2n), action_depends (n, 2n)) bool, measured by perturbing one input token
    at a time (no mask is read).
    """
    torch.manual_seed(seed)
    blk = DualTransformerBlock(dim, n_heads=2).double().eval()
    hs = torch.randn(1, n, dim, dtype=torch.float64)
    ha = torch.randn(1, n, dim, dtype=torch.float64)
    s0, a0 = blk(hs, ha)
    dep_s, dep_a = np.zeros((n, 2 * n), bool), np.zeros((n, 2 * n), bool)
    for key in range(2 * n):
        hs2, ha2 = hs.clone(), ha.clone()
        (hs2 if key % 2 == 0 else ha2)[:, key // 2] += torch.randn(dim, dtype=torch.float64)
        s1, a1 = blk(hs2, ha2)
        dep_s[:, key] = ((s1 - s0).abs().amax(-1) > 1e-12)[0].numpy()
        dep_a[:, key] = ((a1 - a0).abs().amax(-1) > 1e-12)[0].numpy()
    return dep_s, dep_a


@checker
def check_dual_rule(fn) -> None:
    """Exercise 05: ``fn(n)`` -> (state_allowed, action_allowed), bool (n, 2n).

    Columns are the keys s1, a1, ..., sn, an; row t is query t."""
    for n in (1, 3, 5):
        want_s, want_a = measured_dual_dependencies(n)
        got = call(fn, n)
        if not (isinstance(got, tuple) and len(got) == 2):
            raise AssertionError("return a pair (state_allowed, action_allowed)")
        got_s, got_a = (np.asarray(g, dtype=bool) for g in got)
        for name, want, have in (("state", want_s, got_s), ("action", want_a, got_a)):
            if have.shape != want.shape:
                raise AssertionError(f"{name} table must have shape {want.shape} for n={n}, got {have.shape}")
            if not np.array_equal(have, want):
                i, j = np.argwhere(have != want)[0]
                what = ["s", "a"][j % 2] + str(j // 2 + 1)
                raise AssertionError(f"n={n}: {name} query {i + 1} {'does' if want[i, j] else 'does not'} "
                                     f"see key {what} in the real block, your table says otherwise")
    print("Correct: a state query sees s<=t and a<t, an action query s<=t and a<=t - the same rule as "
          "'a token sees what comes before it in (s1, a1, s2, a2, ...)'.")
