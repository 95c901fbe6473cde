"""Checker for the exercise of notebook 00 (it recomputes the answer; nothing is hard-coded)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np


def random_survival(episodes: int = 20, env_id: str = "Hopper-v5") -> float:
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
    return float(np.mean(lengths))


def check_random_survival(answer: float) -> None:
    expected = random_survival()
    if not np.isclose(answer, expected):
        raise AssertionError(f"not quite: your mean is {answer}; check the seeding (reset(seed=i) and "
                             f"default_rng(i)) and that you count every step until terminated or truncated")
    print(f"Correct: random torques keep the hopper up for {expected:.1f} steps on average.")
