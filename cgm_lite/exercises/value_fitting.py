"""Checker for the exercise of notebook 02 (value fitting): how fast a Polyak target follows (Eq. 5).

It names the likely mistakes: stopping one update early or late, covering 10 % of the way instead of 90 %,
the lesson's faster rate (0.05) instead of ACT's 5e-3, and the 1/tau rule of thumb instead of the count.
"""
from __future__ import annotations

import math

from cgm_lite.exercises.answers import resolve


def polyak_steps(tau: float = 5e-3, fraction: float = 0.9) -> int:
    """Updates until a Polyak target has covered ``fraction`` of the way to a frozen online network:
    after k updates the remaining gap is (1 - tau)^k, so k = ceil(log(1 - fraction) / log(1 - tau))."""
    return math.ceil(math.log(1 - fraction) / math.log(1 - tau))


def check_polyak_steps(answer, tau: float = 5e-3, fraction: float = 0.9) -> None:
    """``answer``: the number of updates, or a function that returns it."""
    answer = resolve(answer)
    expected = polyak_steps(tau, fraction)
    if answer == expected:
        print(f"Correct: {expected} updates. With tau = {tau} the target averages the online network over "
              f"roughly the last 1/tau = {1 / tau:.0f} updates, which keeps the bootstrapped targets steady.")
        return
    if abs(answer - expected) == 1:
        hint = ("one update off: stop as soon as the gap is at most (1 - fraction) of the start, checking "
                "after each call of polyak_update (< versus <=, or checking before the update)")
    elif answer == polyak_steps(tau, 1 - fraction):
        hint = f"that covers {100 * (1 - fraction):.0f}% of the way; the question asks for {100 * fraction:.0f}%"
    elif answer == polyak_steps(0.05, fraction):
        hint = "that is the lesson's faster rate tau = 0.05; the question uses ACT's tau = 5e-3"
    elif answer == round(1 / tau):
        hint = ("1/tau is the averaging window, not the count: the gap shrinks by (1 - tau) per update, "
                "so count the updates until (1 - tau)^k <= 1 - fraction")
    else:
        hint = ("count the calls of polyak_update until |target - online| <= (1 - fraction) * the "
                "starting gap; each call keeps a share (1 - tau) of the gap")
    raise AssertionError(f"not quite: you found {answer}; {hint}")
