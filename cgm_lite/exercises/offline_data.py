"""Checker for the exercise of notebook 01 (recomputes the answer from the dataset itself)."""
from __future__ import annotations

import numpy as np

from cgm_lite.data.dataset import OfflineDataset


def timeout_share(ds: OfflineDataset) -> float:
    """Fraction of episodes that were cut by the time limit (or the collection) rather than ended."""
    ends = ds.episode_ends
    return float(ds.timeouts[ends].sum() / ends.sum())


def check_timeout_share(ds: OfflineDataset, answer: float) -> None:
    expected = timeout_share(ds)
    if not np.isclose(answer, expected, atol=1e-9):
        hint = ("count episode ends (terminal, timeout, or the dataset's last row) and, among them, the "
                "timeouts; a terminal is not a timeout")
        raise AssertionError(f"not quite: you found {answer:.4f}; {hint}")
    print(f"Correct: {100 * expected:.1f}% of the episodes in {ds.name} were cut, not ended by a fall.")
