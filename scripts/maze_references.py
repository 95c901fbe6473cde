"""Reference returns of the PointMaze tests (normalised score: 0 = random actions, 100 = the data's planner
and controller without noise), measured here: writes data/mazes.json, read by cgm_lite.data.scores.

    python scripts/maze_references.py            # 10 episodes per maze and kind, reset seeds 0-9
"""
from __future__ import annotations

from pathlib import Path

from cgm_lite.data import mazes
from cgm_lite.utils import atomic_write_json

OUT = Path(__file__).resolve().parents[1] / "data" / "mazes.json"
EPISODES, SEED = 10, 0


def main():
    refs = {}
    for level, env_id in mazes.MAZE_ENVS.items():
        r = mazes.planner_returns(env_id, EPISODES, SEED)
        refs[env_id] = {"random": r["random"], "planner": r["planner"], "episodes": EPISODES, "seed": SEED,
                        "episode_steps": mazes.EPISODE_STEPS[level]}
        print(level, refs[env_id])
    atomic_write_json(OUT, {"what": "reference returns of the PointMaze tests (scripts/maze_references.py)",
                            "references": refs})


if __name__ == "__main__":
    main()
