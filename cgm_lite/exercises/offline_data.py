"""Checker for the exercise of notebook 01 (recomputes the answer from the dataset itself).

It accepts the answer at the precision the notebook prints (4 decimals) and names the likely mistakes:
dividing by transitions instead of episodes, forgetting that the dataset's last row ends an episode,
and counting the falls (terminals) instead of the cuts (timeouts).
"""
from __future__ import annotations

import numpy as np

from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.exercises.answers import checker, resolve


def timeout_share(ds: OfflineDataset) -> float:
    """Fraction of episodes that were cut by the time limit (or the collection) rather than ended."""
    ends = ds.episode_ends
    return float(ds.timeouts[ends].sum() / ends.sum())


@checker
def check_timeout_share(ds: OfflineDataset, answer) -> None:
    """``answer``: the share, or a function of the dataset that returns it."""
    answer = float(resolve(answer, ds))
    expected = timeout_share(ds)
    close = lambda x: abs(answer - x) <= 5e-5  # noqa: E731  (4 printed decimals)
    if close(expected):
        print(f"Correct: {100 * expected:.1f}% of the episodes in {ds.name} were cut, not ended by a fall.")
        return
    flagged = ds.terminals | ds.timeouts
    if close(ds.timeouts.sum() / len(ds)):
        hint = "you divided by the number of transitions: the share is over episodes (their ends)"
    elif flagged.sum() and close(ds.timeouts[flagged].sum() / flagged.sum()) and not flagged[-1]:
        hint = ("you left out the dataset's last row: it ends an episode too (ds.episode_ends counts it), "
                "although it is neither a terminal nor a timeout")
    elif close(ds.terminals[ds.episode_ends].sum() / ds.episode_ends.sum()):
        hint = "that is the share of falls (terminals); the question asks for the cut episodes (timeouts)"
    else:
        hint = ("count episode ends (terminal, timeout, or the dataset's last row) and, among them, the "
                "timeouts; a terminal is not a timeout")
    raise AssertionError(f"not quite: you found {answer:.4f}; {hint}")
