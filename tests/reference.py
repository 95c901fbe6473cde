"""Plain reference implementations that the fast paths of cgm_lite are checked against.

One step at a time, in the textbook form, with no numpy tricks and no import from cgm_lite, so that a
test compares two independent computations. The unit tests (tests/test_gae.py) and the benchmark
(benchmarks/bench_gae.py) both import this module; keep it a plain module (no pytest).
"""
from __future__ import annotations

import numpy as np


def reference_episode_ends(terminals, timeouts) -> np.ndarray:
    """True at a terminal, at a timeout and at the last transition of the array."""
    n = len(terminals)
    ends = np.zeros(n, dtype=bool)
    for t in range(n):
        ends[t] = bool(terminals[t]) or bool(timeouts[t]) or t == n - 1
    return ends


def reference_discounted_cumsum(x, discount: float, ends) -> np.ndarray:
    """y_t = x_t + discount * (1 - end_t) * y_{t+1}, one step at a time: the plain loop, for checking."""
    y = np.empty(len(x))
    acc = 0.0
    for t in range(len(x) - 1, -1, -1):
        acc = float(x[t]) + (0.0 if ends[t] else discount * acc)
        y[t] = acc
    return y


def reference_gae(rewards, values, next_values, terminals, timeouts, gamma: float, lam: float) -> np.ndarray:
    """GAE (paper Eq. 3) by the textbook backward loop: AE_t = delta_t + gamma lam (1 - end_t) AE_{t+1},
    delta_t = r_t + gamma (1 - terminal_t) V(s'_t) - V(s_t) (a timeout bootstraps, a terminal does not)."""
    n = len(rewards)
    ends = reference_episode_ends(terminals, timeouts)
    adv = np.empty(n)
    acc = 0.0
    for t in range(n - 1, -1, -1):
        if ends[t]:
            acc = 0.0
        boot = 0.0 if terminals[t] else gamma * float(next_values[t])
        acc = float(rewards[t]) + boot - float(values[t]) + gamma * lam * acc
        adv[t] = acc
    return adv
