"""How far from the goal does V(s) learn with a sparse reward, and how many updates does it take?

    python scripts/value_reach.py [--dataset pointmaze-medium] [--steps 3000 10000 30000]
                                  [--gammas 0.99] [--sigmas 0.5] [--lams 0]
    python scripts/value_reach.py --gammas 0.99 0.995 0.999 --steps 10000 30000 \
        --out data/results/value_reach_gamma.json           # the discount's part
    python scripts/value_reach.py --gammas 0.99 0.999 --sigmas 0.7 0.9 --steps 30000 \
        --out data/results/value_reach_sigma.json           # the expectile's part
    python scripts/value_reach.py --sigmas 0.5 0.7 0.9 --lams 0 0.7 0.95 --steps 30000 \
        --out data/results/value_reach_lambda.json          # GAE's lambda (and the far cells' labels)
    python scripts/value_reach.py --sigmas 0.5 0.7 0.9 --gammas 0.999 --steps 30000 \
        --out data/results/value_reach_lambda.json          # added to it: the far cells at gamma 0.999

For each expectile, discount and length of the value stage (the lesson preset's V, Eq. 4-5, only
``sigma``, ``gamma`` and ``steps`` changed; the relabelling uses the value's gamma) and each GAE lambda of
the relabelling, on a maze dataset: V(s) averaged over the transitions in each cell by its BFS distance to
the test goal, and the mean advantage label (Eq. 6, ACT's normalisation) of moves towards the goal and away
from it, over the maze, in the test's start cell and in the far cells (the start's BFS distance and the 5
before it), and per BFS distance; a move is "towards" when the action (PointMaze) or the step's displacement (AntMaze) points
within ~45 degrees of the planner's next waypoint.
Writes ``--out`` (default data/results/value_reach.json) after every fit; rerunning a command resumes it
(settings already in ``--out`` are skipped), and more settings add to the file.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cgm_lite.advantage.gae import relabel  # noqa: E402
from cgm_lite.advantage.value import fit_value  # noqa: E402
from cgm_lite.config import preset  # noqa: E402
from cgm_lite.data import load_dataset, mazes  # noqa: E402
from cgm_lite.experiments.pipeline import dataset_arrays_hash  # noqa: E402
from cgm_lite.experiments.rollout import make_env  # noqa: E402
from cgm_lite.utils import Stopwatch, write_result  # noqa: E402


def move_kinds(ds, env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cos of each move with the direction to the planner's next waypoint, BFS distance of each
    position's cell to the goal, whether the position is in the start cell). A move is the action on
    PointMaze (a force on the point) and the step's displacement on AntMaze (its actions are joint
    torques, with no direction on the floor)."""
    maze = env.unwrapped.maze
    xy = ds.observations[:, :2]
    move = ds.actions if ds.actions.shape[1] == 2 else ds.next_observations[:, :2] - xy
    cos = mazes.waypoint_cosine(maze, xy, move, env.goal_cell, env.goal_xy)
    in_start = (mazes.cells_of(maze, xy) == env.start_cell).all(axis=1)
    return cos, mazes.distances_to_goal(maze, xy, env.goal_cell), in_start


def previous_runs(out: Path, dataset: str, fingerprint: str, arrays: str) -> list[dict]:
    """The runs an earlier call wrote to ``out`` for the same dataset (kept and skipped: the fits are
    deterministic for their settings and seed 0); refuses a file made from other data rather than mix: another
    dataset or recipe, or (where the file records them) other arrays of the recipe, as another kind of
    processor gives."""
    if not out.exists():
        return []
    old = json.loads(out.read_text())
    if (old.get("dataset"), old.get("dataset_fingerprint"), old.get("dataset_arrays", arrays)) != (
            dataset, fingerprint, arrays):
        raise SystemExit(f"{out} holds runs on {old.get('dataset')} ({old.get('dataset_fingerprint')}, arrays "
                         f"{old.get('dataset_arrays', 'not recorded')}), not on {dataset} ({fingerprint}, arrays "
                         f"{arrays}): pass another --out, or move that file away")
    return list(old["runs"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dataset", default="pointmaze-medium")
    ap.add_argument("--steps", type=int, nargs="+", default=[3000, 10000, 30000])
    ap.add_argument("--gammas", type=float, nargs="+", default=[0.99],
                    help="discounts of the value stage (and the relabelling), each in (0, 1]")
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.5],
                    help="expectiles sigma1 of the value loss (Eq. 4), each in (0, 1): 0.5 the mean, -> 1 the max")
    ap.add_argument("--lams", type=float, nargs="+", default=[0.0],
                    help="GAE lambdas of the relabelling (Eq. 6), each in [0, 1]; one value fit serves them all")
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "results" / "value_reach.json")
    args = ap.parse_args(argv)
    ds = load_dataset(args.dataset, progress=False)
    env = make_env(ds.env_id)
    cos, dist, in_start = move_kinds(ds, env)
    d_start = int(dist[in_start][0])
    regions = (("maze", np.ones(len(ds), bool)), ("start_cell", in_start),
               ("far", dist >= d_start - 5))  # far: the start's distance and the 5 cells before it
    runs = previous_runs(args.out, args.dataset, ds.meta["fingerprint"], dataset_arrays_hash(ds))
    base = preset("lesson", "cgm")  # what a run written before the sigma / gamma / lam keys used
    done = {(r.get("sigma", base.value.sigma), r.get("gamma", base.value.gamma), r["value_steps"],
             r.get("lam", base.gae.lam)) for r in runs}
    for sigma, gamma, steps in [(e, g, s) for e in args.sigmas for g in args.gammas for s in args.steps]:
        if all((sigma, gamma, steps, lam) in done for lam in args.lams):
            print(f"sigma {sigma}, gamma {gamma}, {steps} updates: already in {args.out}", flush=True)
            continue
        cfg = base.override({"value": {"steps": steps, "gamma": gamma, "sigma": sigma}})
        clock = Stopwatch()
        v = fit_value(ds, cfg.value, seed=0, progress=False)
        cpu = clock.cpu_seconds
        for lam in args.lams:  # one fit, relabelled with each lambda (Eq. 6)
            if (sigma, gamma, steps, lam) in done:
                continue
            ae = relabel(ds, v.model, cfg.override({"gae": {"lam": lam}}).gae)
            by_dist = {int(d): float(ae.values[dist == d].mean()) for d in np.unique(dist)}
            moves = {}
            for where, mask in regions:
                for kind, m in (("towards", cos > 0.7), ("away", cos < -0.7)):
                    sel = mask & m
                    moves[f"{where}_{kind}"] = {"mean_ae": float(ae.advantages[sel].mean()), "n": int(sel.sum())}
            by_cell = {}  # the same towards / away means in the cells at each BFS distance from the goal
            for d in np.unique(dist[np.isfinite(dist)]):
                at = dist == d
                kinds = {kind: at & m for kind, m in (("towards", cos > 0.7), ("away", cos < -0.7))}
                by_cell[int(d)] = {**{k: float(ae.advantages[m].mean()) if m.any() else None for k, m in kinds.items()},
                                   **{f"n_{k}": int(m.sum()) for k, m in kinds.items()}}
            runs.append({"sigma": sigma, "gamma": gamma, "lam": lam, "value_steps": steps,
                         "fit_cpu_seconds": round(cpu, 1), "mean_v_by_bfs_distance": by_dist, "moves": moves,
                         "moves_by_bfs_distance": by_cell,
                         "command": "python " + " ".join(sys.argv)})  # the file's "command" is the last call's
            print(sigma, gamma, lam, steps, moves, flush=True)
        # written after every fit: an interrupted run keeps what it finished, and the same command resumes
        write_result(args.out, {"what": "V(s) and advantage labels against the expectile, the discount, the "
                                        "length of the value stage and GAE's lambda on a sparse-reward maze "
                                        "(scripts/value_reach.py)",
                                "dataset": args.dataset, "dataset_fingerprint": ds.meta["fingerprint"],
                                "dataset_arrays": dataset_arrays_hash(ds),
                                "preset": "lesson", "seed": 0, "start_cell_bfs_distance": d_start, "runs": runs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
