"""Checkers for the exercises of notebooks 04-06 (the MDI module). Nothing is hard-coded: each checker
measures the answer on the library's own modules (by perturbation) or recomputes it with the library.
"""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.cgm import action_loss
from cgm_lite.convformer import ConvFormerBlock
from cgm_lite.dual_attention import DualTransformerBlock


@torch.no_grad()
def measured_receptive_field(window: int, n_blocks: int, dim: int = 16, seed: int = 0) -> int:
    """How many steps a stack of ``n_blocks`` ConvFormer blocks sees, measured by perturbation:
    perturb input 0 of a long sequence and find the farthest output that moves (over a batch of 8
    random sequences, so a ReLU that happens to be off on one path does not hide the dependency)."""
    torch.manual_seed(seed)
    blocks = [ConvFormerBlock(dim, window).double().eval() for _ in range(n_blocks)]
    K = 2 * n_blocks * window + 4
    x = torch.randn(8, K, dim, dtype=torch.float64)

    def run(z):
        for b in blocks:
            z = b(z)
        return z
    x2 = x.clone()
    x2[:, 0] += torch.randn(8, dim, dtype=torch.float64)
    moved = ((run(x2) - run(x)).abs().amax(dim=(0, 2)) > 1e-12)
    return int(torch.nonzero(moved).max()) + 1


def check_receptive_field(fn) -> None:
    """Exercise 04: ``fn(window, n_blocks)`` -> steps seen by n stacked ConvFormer blocks.

    The current step counts as one of them."""
    for window, n in [(2, 1), (3, 2), (6, 1), (4, 3), (6, 2)]:
        expected = measured_receptive_field(window, n)
        got = fn(window, n)
        if got != expected:
            raise AssertionError(f"for window {window} and {n} block(s) the blocks see {expected} steps, "
                                 f"your function says {got}. Hint: each block holds TWO causal convolutions.")
    print("Correct: every causal convolution adds window - 1 steps of past, and each block has two.")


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
        got = fn(n)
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


def check_action_loss(fn) -> None:
    """Exercise 06: ``fn(pred, target, mask)`` -> Eq. 16 averaged over the real (mask True) tokens."""
    g = torch.Generator().manual_seed(0)
    for B, K, A in [(1, 3, 1), (4, 5, 3), (2, 20, 6)]:
        pred, target = torch.randn(B, K, A, generator=g), torch.randn(B, K, A, generator=g)
        mask = torch.rand(B, K, generator=g) > 0.4
        mask[:, -1] = True
        expected = float(action_loss(pred, target, mask))
        got = float(fn(pred, target, mask))
        if not np.isclose(got, expected, rtol=1e-5):
            raise AssertionError(f"for shapes ({B}, {K}, {A}) the loss is {expected:.5f}, yours {got:.5f}. "
                                 "Average the squared error over action dimensions, then over real tokens "
                                 "only.")
    print("Correct: padded tokens carry no action, so they must not enter the mean.")


