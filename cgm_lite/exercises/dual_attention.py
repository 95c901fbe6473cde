"""Checker for the exercise of notebook 05 (dual attention): the causal rule, measured on the library's block."""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.mdi.dual_attention import DualTransformerBlock
from cgm_lite.exercises.answers import call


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
