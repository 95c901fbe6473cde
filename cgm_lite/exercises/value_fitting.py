"""Checker for the exercise of notebook 02 (value fitting): how fast a Polyak target follows (Eq. 5)."""
from __future__ import annotations

import math


def polyak_steps(tau: float = 5e-3, fraction: float = 0.9) -> int:
    """Updates until a Polyak target has covered ``fraction`` of the way to a frozen online network:
    after k updates the remaining gap is (1 - tau)^k, so k = ceil(log(1 - fraction) / log(1 - tau))."""
    return math.ceil(math.log(1 - fraction) / math.log(1 - tau))


def check_polyak_steps(answer: int, tau: float = 5e-3, fraction: float = 0.9) -> None:
    expected = polyak_steps(tau, fraction)
    if answer != expected:
        hint = ("count the calls of polyak_update until |target - online| <= (1 - fraction) * the "
                "starting gap; each call keeps a share (1 - tau) of the gap")
        raise AssertionError(f"not quite: you found {answer}; {hint}")
    print(f"Correct: {expected} updates. With tau = {tau} the target averages the online network over "
          f"roughly the last 1/tau = {1 / tau:.0f} updates, which keeps the bootstrapped targets steady.")


