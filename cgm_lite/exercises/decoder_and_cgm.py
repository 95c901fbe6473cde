"""Checker for the exercise of notebook 06 (decoder and CGM): Eq. 16 over the real tokens."""
from __future__ import annotations

import numpy as np
import torch

from cgm_lite.mdi.cgm import action_loss
from cgm_lite.exercises.answers import call


def check_action_loss(fn) -> None:
    """Exercise 06: ``fn(pred, target, mask)`` -> Eq. 16 averaged over the real (mask True) tokens."""
    g = torch.Generator().manual_seed(0)
    for B, K, A in [(1, 3, 1), (4, 5, 3), (2, 20, 6)]:
        pred, target = torch.randn(B, K, A, generator=g), torch.randn(B, K, A, generator=g)
        mask = torch.rand(B, K, generator=g) > 0.4
        mask[:, -1] = True
        expected = float(action_loss(pred, target, mask))
        got = float(call(fn, pred, target, mask))
        if not np.isclose(got, expected, rtol=1e-5):
            raise AssertionError(f"for shapes ({B}, {K}, {A}) the loss is {expected:.5f}, yours {got:.5f}. "
                                 "Average the squared error over action dimensions, then over real tokens "
                                 "only.")
    print("Correct: padded tokens carry no action, so they must not enter the mean.")
