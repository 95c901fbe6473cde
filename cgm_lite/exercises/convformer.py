"""Checker for the exercise of notebook 04 (the ConvFormer): measured by perturbing the library's blocks."""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.mdi.convformer import ConvFormerBlock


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
