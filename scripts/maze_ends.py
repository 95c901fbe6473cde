"""How far along the maze do the agents of finished maze trials get? Success says only whether the goal was
reached; this says where the others stopped.

    python scripts/maze_ends.py [--spec experiments/mazes.toml] [--datasets antmaze-umaze-diverse ...]
                                [--out data/results/maze_ends.json]

For every finished trial of the spec (on the chosen datasets) whose final checkpoint is in the grid's cache
(``cache/grid/<spec>/<trial>/checkpoint.pt``, at the step of its result): the grid's last evaluation again
(its episodes, reset seeds and batch: the ant is chaotic, and a batch of another size rounds the matrix
products otherwise and walks other paths), and for each episode the BFS distance (cells,
``mazes.distances_to_goal``) to the goal of the cell where it ended and of the closest cell it reached.
``same_as_grid`` says whether the successes add up to the result's last point. Writes ``--out`` after every
trial; rerunning resumes (a trial already there for the same result, its last point, is skipped).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cgm_lite.data import mazes  # noqa: E402
from cgm_lite.experiments.grid import CACHE_ROOT, RESULTS_ROOT, load_spec, read_result, trials  # noqa: E402
from cgm_lite.experiments.pipeline import load_agent  # noqa: E402
from cgm_lite.experiments.rollout import evaluate, make_env  # noqa: E402
from cgm_lite.utils import Stopwatch, write_result  # noqa: E402


def ends(agent, episodes: int, seed: int) -> dict:
    """Success, the BFS distance of the cell where each test episode ended and of the closest one it reached
    (None: over a wall, which the ant's torso can lean across)."""
    env = make_env(agent.env_id)
    maze = env.unwrapped.maze
    res = evaluate(agent, episodes=episodes, seed=seed, record_states=True)
    d = [mazes.distances_to_goal(maze, q[:, :2], env.goal_cell) for q in res.qpos]
    cells = lambda xs: [float(x) if np.isfinite(x) else None for x in xs]  # noqa: E731 (JSON has no inf)
    start = mazes.bfs_distances(maze.maze_map, tuple(env.goal_cell))[tuple(env.start_cell)]
    return {"start_distance": int(start), "success": [bool(s) for s in res.success],
            "end_distance": cells(x[-1] for x in d), "closest_distance": cells(x.min() for x in d),
            "steps": [len(q) - 1 for q in res.qpos]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", type=Path, default=ROOT / "experiments" / "mazes.toml")
    ap.add_argument("--datasets", nargs="+", default=None, help="only these datasets of the spec (default: all)")
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "results" / "maze_ends.json")
    ap.add_argument("--cache", type=Path, default=CACHE_ROOT)
    ap.add_argument("--results", type=Path, default=RESULTS_ROOT)
    args = ap.parse_args(argv)
    spec = load_spec(args.spec)
    unknown = sorted(set(args.datasets or []) - set(spec.datasets))
    if unknown:
        raise SystemExit(f"--datasets {', '.join(unknown)}: not in {args.spec.name} (it has {', '.join(spec.datasets)})")
    old = json.loads(args.out.read_text()) if args.out.exists() else {}
    if old and old.get("spec") != spec.name:
        raise SystemExit(f"{args.out} holds trials of {old.get('spec')}, not of {spec.name}: pass another --out")
    runs = dict(old.get("trials", {}))
    for t in trials(spec):
        if args.datasets and t.dataset not in args.datasets:
            continue
        result = read_result(args.results / spec.name / f"{t.id}.json")
        ck = args.cache / spec.name / t.id / "checkpoint.pt"
        if result is None or not ck.exists():
            continue  # not finished, or trained on another machine: nothing to run
        if runs.get(t.id, {}).get("result_last_point") == result["curve"][-1]:
            continue  # done for this very result (a trial run again has other times: a new entry)
        clock = Stopwatch()
        agent = load_agent(ck)
        if agent.info["steps"] != result["updates"]:
            print(f"{t.id}: the cached checkpoint is not the one of its result, skipped", flush=True)
            continue
        run = ends(agent, spec.eval_episodes, result["eval_seed"])
        runs[t.id] = run | {"same_as_grid": bool(np.isclose(np.mean(run["success"]), result["curve"][-1]["success_rate"])),
                            "result_last_point": result["curve"][-1], "cpu_seconds": clock.cpu_seconds}
        write_result(args.out, {"what": "where the test episodes of finished maze trials ended: BFS distance (cells) "
                                        "to the goal of the last and of the closest cell reached "
                                        "(scripts/maze_ends.py)",
                                "spec": spec.name, "trials": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
