"""Reference returns of the PointMaze tests (normalised score: 0 = random actions, 100 = the data's planner
and controller without noise), measured here: writes data/mazes.json, read by cgm_lite.data.scores.
Also the AntMaze tests done by the data's own planner + goal-reaching ant (its success rate: the card of
the ant in the mazes; AntMaze scores need no reference, they are 100 x the success).

    python scripts/maze_references.py            # 10 episodes per PointMaze and kind, 20 per AntMaze
"""
from __future__ import annotations

from pathlib import Path

from cgm_lite.data import antmaze, mazes
from cgm_lite.utils import atomic_write_json

OUT = Path(__file__).resolve().parents[1] / "data" / "mazes.json"
EPISODES, SEED = 10, 0
ANT_EPISODES = 20


def main():
    refs = {}
    for level, env_id in mazes.MAZE_ENVS.items():
        r = mazes.planner_returns(env_id, EPISODES, SEED)
        refs[env_id] = {"random": r["random"], "planner": r["planner"], "episodes": EPISODES, "seed": SEED,
                        "episode_steps": mazes.EPISODE_STEPS[level]}
        print(level, refs[env_id])
    ant = {}
    for level, env_id in antmaze.MAZE_ENVS.items():
        ant[env_id] = antmaze.planner_success(env_id, ANT_EPISODES, SEED) | {
            "policy": antmaze.POLICY.name, "test_steps": antmaze.TEST_STEPS[level]}
        print(level, ant[env_id])
    atomic_write_json(OUT, {"what": "reference returns of the PointMaze tests and the AntMaze tests done by the "
                                    "data's planner + ant (scripts/maze_references.py)",
                            "references": refs, "antmaze_planner": ant})


if __name__ == "__main__":
    main()
