"""D4RL score normalisation: 100 * (R - R_random) / (R_expert - R_random).

The reference returns are D4RL's own (``d4rl/infos.py``), so our numbers sit on the scale of the
published tables. Note: the published tables were measured on D4RL's -v2 datasets with the -v2 envs;
our datasets are regenerated with the -v5 envs (see README), so comparisons are indicative.
"""
from __future__ import annotations

import difflib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

MAZES_JSON = Path(__file__).resolve().parents[2] / "data" / "mazes.json"

REF_RETURNS: dict[str, tuple[float, float]] = {
    # env family: (random return, expert return)
    "hopper": (-20.272305, 3234.3),
    "halfcheetah": (-280.178953, 12135.0),
    "walker2d": (1.629008, 4592.3),
    "ant": (-325.6, 3879.7),
    "antmaze": (0.0, 1.0),
    "maze2d-umaze": (23.85, 161.86),
    "maze2d-medium": (13.13, 277.39),
    "maze2d-large": (6.7, 273.99),
}

_GYM_IDS = {"Hopper": "hopper", "HalfCheetah": "halfcheetah", "Walker2d": "walker2d", "Ant": "ant"}


@lru_cache(maxsize=1)
def maze_references() -> dict[str, tuple[float, float]]:
    """(random, planner) returns of our PointMaze tests, measured by scripts/maze_references.py
    (data/mazes.json): D4RL's maze2d references do not fit them (other start and goal cells)."""
    if not MAZES_JSON.exists():
        return {}
    refs = json.loads(MAZES_JSON.read_text())["references"]
    return {env_id: (r["random"], r["planner"]) for env_id, r in refs.items()}


def env_family(name: str) -> str:
    """'Hopper-v5' -> 'hopper'; 'hopper-medium-replay' -> 'hopper'; 'antmaze-umaze-v2' -> 'antmaze'."""
    if name in maze_references():
        return name
    base = name.split("-")[0]
    if base.startswith("AntMaze_"):  # gymnasium-robotics' AntMaze_UMaze-v5, ...: D4RL's antmaze (success)
        return "antmaze"
    if base in _GYM_IDS:
        return _GYM_IDS[base]
    if base.lower() in REF_RETURNS:
        return base.lower()
    if name.startswith("maze2d-"):
        for key in REF_RETURNS:
            if name.startswith(key):
                return key
    raise ValueError(f"unknown environment {name!r}; known families: {sorted(REF_RETURNS)}")


def has_reference(env: str) -> bool:
    """Whether reference returns exist for ``env``: D4RL's, or ours for the PointMaze tests."""
    try:
        env_family(env)
        return True
    except ValueError:
        return False


def normalized_score(env: str, returns):
    """D4RL-normalised score of raw episode return(s): 0 = random policy, 100 = D4RL's expert.

    ``env`` is an env family ('hopper') or anything :func:`env_family` understands ('Hopper-v5',
    'hopper-medium'). Returns a float for a scalar and an array for an array.
    """
    if env not in REF_RETURNS:
        try:
            env = env_family(env)
        except ValueError:
            close = difflib.get_close_matches(env, list(REF_RETURNS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown env {env!r}{hint}; known: {sorted(REF_RETURNS)}") from None
    lo, hi = REF_RETURNS[env] if env in REF_RETURNS else maze_references()[env]
    r = np.asarray(returns, dtype=np.float64)
    if not np.all(np.isfinite(r)):
        raise ValueError("returns contain NaN or inf")
    s = 100.0 * (r - lo) / (hi - lo)
    return float(s) if s.ndim == 0 else s
