"""Checker for the exercise of notebook 07: the return-to-go a DT is conditioned on, step by step.

The checker replays the same episode itself (the agent is deterministic, the env seeded), so it knows
the rewards and the sequence R_1..R_T the student's loop must have fed the model; inputs that merely
agree with each other cannot pass. It names the likely mistakes: adding the reward instead of
subtracting it, subtracting it one step early, and the reward scaled by the DT's 1000.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from cgm_lite.experiments.rollout import Agent, act
from cgm_lite.exercises.answers import resolve


def return_to_go_sequence(target: float, rewards) -> np.ndarray:
    """R_1 = target and R_{t+1} = R_t - r_t: the conditioning of steps 1..T (DT's test-time loop)."""
    r = np.asarray(rewards, dtype=np.float64)
    return target - np.concatenate([[0.0], np.cumsum(r)[:-1]])


def replay_rewards(agent: Agent, target: float, steps: int, seed: int = 0) -> np.ndarray:
    """The rewards of the first ``steps`` steps of ``agent`` from ``env.reset(seed)``, conditioned on the
    right return-to-go sequence (the loop of the notebook, done right)."""
    env = gym.make(agent.env_id)
    obs, _ = env.reset(seed=seed)
    S = np.zeros((1, steps + 1, len(obs)), np.float32)
    A = np.zeros((1, steps + 1, env.action_space.shape[0]), np.float32)
    R = np.zeros((1, steps + 1), np.float32)
    S[0, 0], R[0, 0] = obs, target
    rewards = []
    for t in range(steps):
        a_t = act(agent, S, A, R, t)[0]
        obs, r, term, trunc, _ = env.step(a_t)
        A[0, t], S[0, t + 1] = a_t, obs
        R[0, t + 1] = R[0, t] - r
        rewards.append(r)
        if term or trunc:
            break
    env.close()
    return np.asarray(rewards)


def check_return_to_go(agent: Agent, answer, target: float = 3600.0, seed: int = 0) -> None:
    """``answer``: the R_1..R_T your loop fed ``agent`` from ``env.reset(seed=seed)`` (or the function that
    runs the loop and returns them)."""
    answer = np.asarray(resolve(answer), dtype=np.float64)
    if answer.ndim != 1 or len(answer) == 0:
        raise AssertionError(f"one value per step: give R_1..R_T as a 1-D sequence, got shape {answer.shape}")
    rewards = replay_rewards(agent, target, len(answer), seed)
    expected = return_to_go_sequence(target, rewards)
    if answer.shape != expected.shape:
        raise AssertionError(f"one value per step: expected {expected.shape[0]} values, got {answer.shape}")
    if np.allclose(answer, expected, atol=1e-3):
        print(f"Correct: after {len(expected)} steps the model is asked for {expected[-1]:.1f} more reward.")
        return
    if answer[0] != target:
        hint = f"R_1 is the target itself ({target})"
    elif np.allclose(answer, target + (target - expected), atol=1e-3):
        hint = "you added the reward: each later R subtracts the reward just received"
    elif np.allclose(answer[1:], target - np.cumsum(rewards)[1:len(answer)], atol=1e-3):
        hint = "you subtracted each reward one step early: R_{t+1} = R_t - r_t uses the reward of step t"
    elif np.allclose(answer, return_to_go_sequence(target, np.asarray(rewards) * 1000.0), atol=1e-2) or \
            np.allclose(answer, return_to_go_sequence(target, np.asarray(rewards) / 1000.0), atol=1e-3):
        hint = "the reward enters in env units: the model divides R by 1000 itself (cond_scale)"
    else:
        t = int(np.argmax(~np.isclose(answer, expected, atol=1e-3)))
        hint = (f"step {t + 1} is off ({answer[t]:.3f}, expected {expected[t]:.3f}); R_1 is the target and "
                "each later R subtracts the reward just received")
    raise AssertionError(f"not quite: {hint}")
