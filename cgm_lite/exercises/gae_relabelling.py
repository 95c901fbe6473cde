"""Notebook 03 (GAE relabelling): the checkers of GAE over a dataset (Eq. 6) and of the predictor's loss
(Eq. 7), the crossing-trajectories toy dataset, and the checker of its exercise.

The toy is a deterministic graph whose values can be computed exactly (``tabular_expectile_values``),
so a student sees at a glance what return-to-go and advantage labels do at a crossing:

    Y1 - Y2 - Y3                 trajectory 1:  S -> X -> PIT          (short way in, bad ending)
    |           \\                 trajectory 2:  S -> Y1 -> Y2 -> Y3 -> X -> GOAL   (detour, good ending)
    S ---------- X ---- GOAL
                 |               every step costs -1; GOAL pays +10, PIT -10; both are terminal.
                PIT

The best behaviour, S -> X -> GOAL, is in neither trajectory: it stitches the first step of trajectory 1
to the end of trajectory 2. Return-to-go labels that first step with trajectory 1's bad ending.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import torch

from cgm_lite.advantage.expectile import expectile_loss
from cgm_lite.advantage.gae import gae
from cgm_lite.advantage.predictor import predictor_loss
from cgm_lite.advantage.value import tabular_expectile_values
from cgm_lite.data.dataset import OfflineDataset, episode_ends
from cgm_lite.exercises.answers import call, checker, compare, resolve

# ----------------------------------------------------------------------------- GAE over a dataset (Eq. 6)


def _scan(delta, factor, ends):
    """AE_t = delta_t + factor * AE_{t+1}, restarted after each True in ``ends`` (a plain loop)."""
    out, run = np.zeros(len(delta)), 0.0
    for t in range(len(delta) - 1, -1, -1):
        run = delta[t] + (0.0 if ends[t] else factor * run)
        out[t] = run
    return out


def gae_mistakes(r, v, nv, term, tout, gamma, lam) -> list:
    """(output, hint) of the likely wrong versions of GAE on these arrays."""
    ends = episode_ends(term, tout)
    delta = r + gamma * (~term) * nv - v
    return [(_scan(r + gamma * nv - v, gamma * lam, ends),
             "after a terminal there is no V(s'): delta_t = r_t + gamma * (1 - terminal_t) * V(s'_t) - V(s_t)"),
            (_scan(r + gamma * ~(term | tout) * nv - v, gamma * lam, ends),
             "a timeout is not a fall: the episode was cut, so V(s') still counts there (only terminals drop it)"),
            (_scan(delta, gamma * lam, np.zeros(len(r), bool)),
             "restart the sum at every episode end (terminal, timeout, or the dataset's last transition): "
             "an advantage must not add the next episode's TD errors"),
            (_scan(delta, lam, ends), "the recursion factor is gamma * lam, not lam alone"),
            (_scan(delta, gamma, ends), "the recursion factor is gamma * lam, not gamma alone"),
            (_scan(delta, gamma * lam, ends) + v, "GAE is an advantage: subtract V(s_t) (it is in delta_t)")]


def _gae_cases():
    """(description, rewards, values, next_values, terminals, timeouts): the edge cases GAE must get right."""
    rng = np.random.default_rng(3)
    cases = []
    for name, ends in [("one episode that ends by a fall (terminal)", {5: "t"}),
                       ("one episode cut by a timeout", {5: "o"}),
                       ("four episodes: a fall, a timeout, a fall, and one cut by the dataset's end",
                        {3: "t", 8: "o", 11: "t"})]:
        n = max(ends) + 1 if name.startswith("one") else 16
        term = np.array([ends.get(i) == "t" for i in range(n)])
        tout = np.array([ends.get(i) == "o" for i in range(n)])
        v, nv = rng.normal(size=n), rng.normal(size=n)
        inside = ~episode_ends(term, tout)
        nv[inside] = v[1:][inside[:-1]]  # within an episode s'_t is s_{t+1}: V(s'_t) = V(s_{t+1})
        cases.append((name, rng.normal(size=n), v, nv, term, tout))
    return cases


@checker
def check_gae(fn) -> None:
    """Exercise 03.1: ``fn(rewards, values, next_values, terminals, timeouts, gamma, lam)`` -> AE_t for every
    transition of a dataset of several episodes (Eq. 6, with the recursion of Eq. 3)."""
    for name, r, v, nv, term, tout in _gae_cases():
        for lam in (0.0, 0.7, 1.0):
            got = call(fn, r.copy(), v.copy(), nv.copy(), term.copy(), tout.copy(), 0.9, lam, what="my_gae")
            compare(got, gae(r, v, nv, term, tout, 0.9, lam), f"{name}, gamma 0.9, lambda {lam}",
                    gae_mistakes(r, v, nv, term, tout, 0.9, lam))
    print("Correct: AE_t = delta_t + gamma * lam * AE_{t+1}, restarted at every episode end, with V(s') "
          "after a timeout and none after a fall.")


# ----------------------------------------------------------------------------- the predictor's loss (Eq. 7)


@checker
def check_predictor_loss(fn) -> None:
    """Exercise 03.2: ``fn(predictions, labels, sigma2)`` -> the batch mean of L_sigma2(AE - c(s)) (Eq. 7)."""
    g = torch.Generator().manual_seed(0)
    for n, sigma2 in [(64, 0.98), (7, 0.5), (16, 0.7)]:
        c = torch.randn(n, generator=g, requires_grad=True)
        labels = torch.randn(n, generator=g) * 2
        got = call(fn, c, labels, sigma2, what="predictor_loss")
        if not isinstance(got, torch.Tensor) or not got.requires_grad:
            raise AssertionError("return a torch tensor that carries the gradient to the predictions (it is "
                                 "what fit_predictor differentiates)")
        cd = c.detach()
        compare(got, predictor_loss(cd, labels, sigma2), f"{n} predictions, sigma2 {sigma2}",
                [(expectile_loss(cd - labels, sigma2).mean(),
                  "the residual is label minus prediction, AE_t - c(s_t): reversed, sigma2 weighs the wrong side "
                  "and c is pushed down instead of up"),
                 (expectile_loss(labels - cd, sigma2).sum(), "Eq. 7 is an expectation: the batch mean, not the sum"),
                 (((labels - cd) ** 2).mean(), "that is the mean squared error (sigma2 = 0.5, times 2): weigh the "
                                               "two sides with |sigma2 - 1(u < 0)|")])
    print("Correct: c(s) minimises the mean of L_sigma2(AE - c(s)); with sigma2 = 0.98 it asks for nearly the "
          "best advantage the data shows at s.")

# ----------------------------------------------------------------------------- the toy

STATES = {"S": (0.0, 0.0), "Y1": (0.0, 1.0), "Y2": (1.0, 1.5), "Y3": (2.0, 1.0), "X": (2.0, 0.0),
          "GOAL": (3.0, 0.0), "PIT": (2.0, -1.0)}
TRAJECTORIES = (
    [("S", "X", -1.0), ("X", "PIT", -10.0)],
    [("S", "Y1", -1.0), ("Y1", "Y2", -1.0), ("Y2", "Y3", -1.0), ("Y3", "X", -1.0), ("X", "GOAL", 10.0)],
)


@dataclass
class CrossingToy:
    dataset: OfflineDataset
    names: list[str]  # state name of each state id
    coords: np.ndarray  # (n_states, 2): the observation of each state
    state: np.ndarray  # (N,) state id of s_t
    next_state: np.ndarray  # (N,) state id of s'_t
    trajectory: np.ndarray  # (N,) which trajectory (0 or 1) each transition belongs to

    def values(self, sigma: float, gamma: float = 0.99) -> np.ndarray:
        """Exact V per state id: the fixed point of Eq. 4 on this graph."""
        d = self.dataset
        return tabular_expectile_values(self.state, self.next_state, d.rewards, d.terminals,
                                        len(self.names), sigma, gamma)

    def value_fn(self, sigma: float, gamma: float = 0.99):
        """A value function on raw observations (the state's coordinates), for ``relabel``."""
        v = self.values(sigma, gamma)

        def fn(obs):
            obs = np.asarray(obs, np.float64)
            dist = ((obs[:, None, :] - self.coords[None]) ** 2).sum(-1)
            return v[np.argmin(dist, axis=1)]
        return fn

    def label(self, t: int) -> str:
        """'S -> X' for transition t."""
        return f"{self.names[self.state[t]]} -> {self.names[self.next_state[t]]}"


def crossing_toy() -> CrossingToy:
    """The two crossing trajectories above as an OfflineDataset (observations = 2-D positions)."""
    names = list(STATES)
    coords = np.array([STATES[k] for k in names], dtype=np.float64)
    rows = [(names.index(a), names.index(b), r, k) for k, traj in enumerate(TRAJECTORIES) for a, b, r in traj]
    s, s2, r, traj = (np.array(c) for c in zip(*rows))
    obs, nxt = coords[s].astype(np.float32), coords[s2].astype(np.float32)
    ends = np.r_[traj[1:] != traj[:-1], True]
    ds = OfflineDataset(observations=obs, actions=nxt - obs, rewards=r, next_observations=nxt,
                        terminals=ends, timeouts=np.zeros(len(r), bool), name="crossing-toy")
    return CrossingToy(ds, names, coords, s.astype(np.int64), s2.astype(np.int64), traj.astype(np.int64))


def toy_advantages(toy: CrossingToy, lam: float, sigma: float = 0.99, gamma: float = 0.99) -> np.ndarray:
    v = toy.values(sigma, gamma)
    d = toy.dataset
    return gae(d.rewards, v[toy.state], v[toy.next_state], d.terminals, d.timeouts, gamma, lam)


# ----------------------------------------------------------------------------- the exercise


def stitching_lambda(toy: CrossingToy | None = None, sigma: float = 0.99, gamma: float = 0.99) -> float:
    """The largest lambda at which the AE label still prefers S -> X (the short way) over S -> Y1 (the
    detour) at S: above it the label looks far enough into trajectory 1's own bad ending to lose the
    stitch. Found by bisection to 1e-9."""
    toy = toy or crossing_toy()
    right = next(t for t in range(len(toy.state)) if toy.label(t) == "S -> X")
    up = next(t for t in range(len(toy.state)) if toy.label(t) == "S -> Y1")
    gap = lambda lam: (lambda a: a[right] - a[up])(toy_advantages(toy, lam, sigma, gamma))  # noqa: E731
    lo, hi = 0.0, 1.0
    if gap(lo) <= 0 or gap(hi) > 0:
        raise ValueError("the labels do not cross between lambda = 0 and lambda = 1 for these settings")
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
    return lo


def _crosses(sigma: float, gamma: float) -> bool:
    """Whether the two labels cross between lambda = 0 and 1 for these settings (stitching_lambda exists)."""
    try:
        stitching_lambda(sigma=sigma, gamma=gamma)
        return True
    except ValueError:
        return False


@checker
def check_stitching_lambda(answer: float, sigma: float = 0.99, gamma: float = 0.99) -> None:
    """Accepts lambda* to the 3 decimals the notebook rounds to; names the likely mistakes: a bisection
    that never moved (an end of [0, 1]), values of sigma = 0.5 (the behaviour's value) instead of 0.99,
    and gamma = 1."""
    answer = resolve(answer)
    expected = stitching_lambda(sigma=sigma, gamma=gamma)
    if not abs(answer - expected) <= 1e-3:
        near = lambda x: abs(answer - x) <= 1e-3  # noqa: E731
        if near(0.0) or near(1.0):
            hint = ("you returned an end of [0, 1]: move lo up while 'S -> X' still has the larger label, "
                    "hi down otherwise, until hi - lo is small")
        elif sigma != 0.5 and _crosses(0.5, gamma) and near(stitching_lambda(sigma=0.5, gamma=gamma)):
            hint = f"that is the crossing for V with sigma = 0.5 (the behaviour's value); use sigma = {sigma}"
        elif gamma != 1.0 and _crosses(sigma, 1.0) and near(stitching_lambda(sigma=sigma, gamma=1.0)):
            hint = f"that is the crossing without discount (gamma = 1); use gamma = {gamma}"
        else:
            hint = ("compute the AE labels of 'S -> X' and 'S -> Y1' for a lambda, and bisect on lambda for "
                    "the point where they are equal")
        raise AssertionError(f"not quite: you found {answer:.4f}; {hint}")
    print(f"Correct: lambda* = {expected:.4f}. Below it the advantage label stitches S -> X to the good "
          "ending of the other trajectory; above it the label leans on its own trajectory's future, "
          "like return-to-go. ACT uses lambda = 0 on MuJoCo.")
