"""Checker for the exercise of notebook 00 (it recomputes the answer; nothing is hard-coded).

The checker recognises the likely mistakes and names the one made: counting one step too many or too
few, the total instead of the mean, and (otherwise) different seeding.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from cgm_lite.exercises.answers import checker, resolve

EPISODES = 20


def random_survival(episodes: int = EPISODES, env_id: str = "Hopper-v5") -> float:
    """Mean episode length of uniform random actions, episode i seeded with i (env and actions)."""
    env = gym.make(env_id)
    act_dim = env.action_space.shape[0]
    lengths = []
    for i in range(episodes):
        rng = np.random.default_rng(i)
        env.reset(seed=i)
        n, done = 0, False
        while not done:
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, size=act_dim))
            n, done = n + 1, term or trunc
        lengths.append(n)
    env.close()
    return float(np.mean(lengths))


@checker
def check_random_survival(answer) -> None:
    """``answer``: the mean episode length, or a function that returns it."""
    answer = resolve(answer)
    expected = random_survival()
    if np.isclose(answer, expected, atol=5e-3):  # the notebook prints the mean with two decimals
        print(f"Correct: random torques keep the hopper up for {expected:.1f} steps on average.")
        return
    if np.isclose(answer, expected + 1) or np.isclose(answer, expected - 1):
        hint = ("you are one step off in every episode: count a step after each env.step, including the "
                "one that ends the episode, and start the count at 0")
    elif np.isclose(answer, expected * EPISODES):
        hint = f"that is the total over the {EPISODES} episodes: divide by their number for the mean"
    else:
        hint = ("check the seeding: episode i needs env.reset(seed=i) and its actions from "
                "np.random.default_rng(i), drawn uniformly in [-1, 1]; stop when terminated or truncated")
    raise AssertionError(f"not quite: your mean is {answer}; {hint}")
