"""Checker for the exercise of notebook 08: the per-env average of a column of the results store, the
number in the paper's Table 6 (ablation I) and Table 7 (ablation II).

The student writes ``env_average(folder, env, column)`` that reads the trial JSONs of a grid's results
folder and returns the average over ``env``'s datasets of the seed-mean score of ``column`` (``None`` while
a dataset of the env has no finished trial). The checker compares it, env by env, with
:func:`cgm_lite.experiments.results.env_averages` and names the likely mistakes: pooling every seed of the
env at once, averaging part of an env's levels, and taking the best point of the curve instead of the score.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from cgm_lite.data.regenerated import parse_name
from cgm_lite.experiments.grid import RESULTS_ROOT, GridSpec, Trial
from cgm_lite.experiments.results import env_averages, load_results
from cgm_lite.exercises.answers import call, checker


def _mistakes(spec: GridSpec, results_root, env: str, column: str) -> dict[str, float]:
    """What the usual wrong readings of the store give for ``env``: {mistake: value}."""
    per_ds: dict[str, list[dict]] = {}
    for r in load_results(spec, results_root).values():
        t = Trial(**r["trial"])
        if parse_name(t.dataset)[0] == env and t.column == column:
            per_ds.setdefault(t.dataset, []).append(r)
    if not per_ds:
        return {}
    pooled = [r["score"]["normalized_mean"] for rs in per_ds.values() for r in rs]
    best = [np.mean([max(p["normalized_mean"] for p in r["curve"]) for r in rs]) for rs in per_ds.values()]
    return {"pooled": float(np.mean(pooled)), "best": float(np.mean(best))}


@checker
def check_env_average(answer, spec: GridSpec, column: str, results_root: str | Path = RESULTS_ROOT,
                      also: tuple = ()) -> None:
    """``answer(folder, env, column)``: your per-env average (or None) for every env of ``spec``; then the
    same for each (spec, column) of ``also`` (one verdict for all: the first wrong answer is named)."""
    _check_env_average(answer, spec, column, results_root)
    for other, other_column in also:
        _check_env_average(answer, other, other_column, results_root)


def _check_env_average(answer, spec: GridSpec, column: str, results_root: str | Path) -> None:
    folder = Path(results_root) / spec.name
    expected = env_averages(spec, column, results_root)
    for env, e in expected.items():
        got = call(answer, folder, env, column, what="env_average", allow_none=True)
        want = e["mean"]
        if want is None:
            if got is None:
                continue
            raise AssertionError(
                f"{env}: {e['datasets']} of its {e['of']} datasets have a finished {column} trial, so the "
                f"paper's average over its levels does not exist yet: return None (you gave {got!r})")
        if got is None:
            raise AssertionError(f"{env}: every one of its {e['of']} datasets has a {column} result; you "
                                 "returned None")
        try:
            got = float(got)
        except (TypeError, ValueError):
            raise AssertionError(f"{env}: return a number (or None), got {type(got).__name__}") from None
        if abs(got - want) <= 1e-6 * max(1.0, abs(want)):
            continue
        wrong = _mistakes(spec, results_root, env, column)
        if "best" in wrong and abs(got - wrong["best"]) < 1e-6 and abs(wrong["best"] - want) > 1e-6:
            hint = "that is the best point of each curve; the score is the last point (`score.normalized_mean`)"
        elif "pooled" in wrong and abs(got - wrong["pooled"]) < 1e-6:
            hint = ("that pools every seed of the env at once; average each dataset over its seeds first, "
                    "then the datasets (a dataset with more seeds must not weigh more)")
        else:
            hint = ("the average over the env's datasets of each dataset's mean over seeds of "
                    "`score.normalized_mean` is what Table 6 / 7 report")
        raise AssertionError(f"{env} / {column}: you gave {got:.3f}, not the store's average: {hint}")
    done = [f"{env} {e['mean']:.1f}" for env, e in expected.items() if e["mean"] is not None]
    print(f"Correct for every env of {spec.name!r}" + (f": {', '.join(done)}" if done else
                                                        " (no env has all its datasets yet: None everywhere)"))
