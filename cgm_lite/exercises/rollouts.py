"""Checker for the exercise of notebook 07: the return-to-go a DT is conditioned on, step by step."""
from __future__ import annotations

import numpy as np


def return_to_go_sequence(target: float, rewards) -> np.ndarray:
    """R_1 = target and R_{t+1} = R_t - r_t: the conditioning of steps 1..T (DT's test-time loop)."""
    r = np.asarray(rewards, dtype=np.float64)
    return target - np.concatenate([[0.0], np.cumsum(r)[:-1]])


def check_return_to_go(target: float, rewards, answer) -> None:
    expected = return_to_go_sequence(target, rewards)
    answer = np.asarray(answer, dtype=np.float64)
    if answer.shape != expected.shape:
        raise AssertionError(f"one value per step: expected {expected.shape[0]} values, got {answer.shape}")
    if not np.allclose(answer, expected):
        t = int(np.argmax(~np.isclose(answer, expected)))
        raise AssertionError(f"step {t} is off ({answer[t]:.3f}); R_1 is the target itself and each later "
                             "R subtracts the reward just received")
    print(f"Correct: after {len(expected)} steps the model is asked for {expected[-1]:.1f} more reward.")
