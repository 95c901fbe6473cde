"""Checker for the exercise of notebook 04 (the ConvFormer): measured by perturbing the library's blocks."""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.mdi.convformer import ConvFormerBlock
from cgm_lite.exercises.answers import call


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
    cases = [(2, 1), (3, 2), (6, 1), (4, 3), (6, 2)]
    got = {c: call(fn, *c) for c in cases}
    wrong = [c for c in cases if got[c] != measured_receptive_field(*c)]
    if wrong:
        # the likely mistakes, each a formula; the one that explains every answer is named
        mistakes = [(lambda L, n: 2 * n * (L - 1), "you left out the current step: it counts as one of the "
                                                   "steps seen (the + 1)"),
                    (lambda L, n: n * (L - 1) + 1, "each block holds TWO causal convolutions, and each adds "
                                                   "window - 1 steps of past"),
                    (lambda L, n: 2 * n * L + 1, "a causal convolution with L taps reaches L - 1 steps back "
                                                 "(its last tap is the current step)"),
                    (lambda L, n: 2 * n * L, "a causal convolution with L taps reaches L - 1 steps back "
                                             "(its last tap is the current step)")]
        hint = next((h for f, h in mistakes if all(got[c] == f(*c) for c in cases)),
                    "stack the convolutions: each adds window - 1 steps of past, and a block holds two")
        window, n = wrong[0]
        raise AssertionError(f"for window {window} and {n} block(s) the blocks see "
                             f"{measured_receptive_field(window, n)} steps, your function says {got[wrong[0]]}. "
                             f"Hint: {hint}.")
    print("Correct: every causal convolution adds window - 1 steps of past, and each block has two.")
