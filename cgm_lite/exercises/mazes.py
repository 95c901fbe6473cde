"""Checker for the exercise of notebook 09: how much of a maze cell's data an RTG label calls good.

The student writes ``rtg_share(dataset, maze, cell)``: the share of the transitions whose position lies in
``cell`` that have a positive return-to-go label (the undiscounted sum of the rewards still to come *in
their own episode*, what DT conditions on). In the test's start cell that share is small: few stored paths
from there go on to the goal, so RTG calls almost every move there worthless, good or bad. The checker
compares the answer with :func:`cgm_lite.advantage.gae.returns_to_go` and
:func:`cgm_lite.data.mazes.cells_of`, and names the usual mistakes: summing rewards past the end of the
episode, and counting the transitions that are rewarded themselves instead of those with reward to come.
"""
from __future__ import annotations

import numpy as np

from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.data.mazes import cells_of
from cgm_lite.exercises.answers import call, checker


def rtg_share_reference(dataset, maze, cell) -> float:
    """The answer: returns_to_go within episodes, positive, among the transitions in ``cell``."""
    rtg = returns_to_go(dataset.rewards, dataset.terminals, dataset.timeouts)
    inside = (cells_of(maze, dataset.observations[:, :2]) == np.asarray(cell)).all(axis=1)
    if not inside.any():
        raise ValueError(f"no transition of {dataset.name} lies in cell {tuple(cell)}")
    return float((rtg[inside] > 0).mean())


@checker
def check_rtg_share(answer, dataset, maze, cell) -> None:
    """``answer(dataset, maze, cell)``: your share for ``cell`` (a number in [0, 1])."""
    got = call(answer, dataset, maze, cell, what="rtg_share")
    try:
        got = float(got)
    except (TypeError, ValueError):
        raise AssertionError(f"rtg_share should return a number in [0, 1], got {type(got).__name__}") from None
    want = rtg_share_reference(dataset, maze, cell)
    if abs(got - want) <= 1e-9:
        print(f"Correct: {100 * want:.1f} % of the transitions in cell {tuple(cell)} have reward still to come "
              "in their own episode")
        return
    inside = (cells_of(maze, dataset.observations[:, :2]) == np.asarray(cell)).all(axis=1)
    across = np.cumsum(dataset.rewards[::-1])[::-1]  # a sum that runs on into the next episodes
    if abs(got - float((across[inside] > 0).mean())) <= 1e-9:
        hint = ("your sum runs past the end of each episode into the next ones; the label sums the rewards "
                "of the transition's own episode only (timeouts and terminals end it)")
    elif abs(got - float((dataset.rewards[inside] > 0).mean())) <= 1e-9:
        hint = "that counts transitions rewarded now; the RTG label is the sum of the rewards still to come"
    elif not 0.0 <= got <= 1.0:
        hint = "a share lies between 0 and 1"
    else:
        hint = "take RTG_t = r_t + r_{t+1} + ... to the end of the episode, then the share of RTG_t > 0 in the cell"
    raise AssertionError(f"cell {tuple(cell)}: you gave {got:.4f}, the data says {want:.4f}: {hint}")
