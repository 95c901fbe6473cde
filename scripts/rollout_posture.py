"""What does a low score look like? How far a trained agent's body goes, how high and how tilted, beside the data.

A normalised score of 2 can be a cheetah that stands still or one that tilts and shuffles; the number alone
does not say which. This script replays a finished trial's evaluation episodes (reset seeds 100+, the
grid's) and summarises the MuJoCo root of the body in each: the distance it travelled, its mean height and
pitch after the first ``SETTLE`` steps, and how many episodes stood still. The same numbers are computed
for the dataset's own episodes, from their observations (Gymnasium's hopper, halfcheetah and walker2d
observe qpos[1:] then qvel: height, pitch, ..., and the forward velocity at index nq - 1, whose sum times
the env's dt is the distance). Results go to data/results/rollout_posture.json, one entry per trial and
reset seed.

    python scripts/rollout_posture.py RUN_DIR [RUN_DIR ...] [--episodes 10] [--eval-seed 100]

RUN_DIR: a trial folder holding checkpoint.pt (e.g. cache/grid/table3/halfcheetah-medium-replay__bc__seed0).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import EVAL_SEED, load_agent, made_on_other_data
from cgm_lite.experiments.rollout import evaluate, make_env
from cgm_lite.utils import write_result

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "data" / "results" / "rollout_posture.json"
SETTLE = 100  # steps left out of the mean height and pitch (the start pose says nothing of the gait)
STILL = 1.0  # metres: an episode whose body travels less than this stood still
BODIES = ("Hopper", "HalfCheetah", "Walker2d")


def summarise(distance: np.ndarray, height: list[np.ndarray], pitch: list[np.ndarray], lengths) -> dict:
    """Means over episodes: distance; height and pitch averaged over each episode's steps after SETTLE
    (all steps of an episode shorter than that); and how many episodes travelled less than STILL metres."""
    def after(x):
        return x[SETTLE:] if len(x) > SETTLE else x
    return {"episodes": len(distance), "distance_mean": round(float(np.mean(distance)), 3),
            "distance_min": round(float(np.min(distance)), 3), "distance_max": round(float(np.max(distance)), 3),
            "height_mean": round(float(np.mean([after(h).mean() for h in height])), 4),
            "pitch_mean": round(float(np.mean([after(p).mean() for p in pitch])), 4),
            "still": int(np.sum(np.abs(distance) < STILL)), "length_mean": round(float(np.mean(lengths)), 1)}


def rollout_posture(qpos: list[np.ndarray]) -> dict:
    """From the recorded qpos of each episode (steps x nq): x = qpos[:, 0], height qpos[:, 1], pitch
    qpos[:, 2]. Distance = last x - first x."""
    return summarise(np.array([q[-1, 0] - q[0, 0] for q in qpos]), [q[:, 1] for q in qpos],
                     [q[:, 2] for q in qpos], [len(q) - 1 for q in qpos])


def data_posture(observations: np.ndarray, slices: list[slice], nq: int, dt: float) -> dict:
    """The same numbers from observations qpos[1:] + qvel: height obs[:, 0], pitch obs[:, 1], and distance
    the sum of the forward velocity obs[:, nq - 1] times dt over the episode."""
    eps = [observations[s] for s in slices]
    return summarise(np.array([o[:, nq - 1].sum() * dt for o in eps]), [o[:, 0] for o in eps],
                     [o[:, 1] for o in eps], [len(o) for o in eps])


def body_of(env_id: str) -> tuple[int, float]:
    """nq and dt of a hopper, halfcheetah or walker2d env; a clear error for any other."""
    if not env_id.startswith(BODIES):
        raise SystemExit(f"{env_id}: the posture is read for {', '.join(BODIES)} only (their root is x, height, "
                         "pitch); a maze agent's path is drawn by notebook 09 instead")
    env = make_env(env_id)
    try:
        return int(env.unwrapped.model.nq), float(env.unwrapped.dt)
    finally:
        env.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1 (got {args.episodes})")
    missing = [str(d) for d in args.run_dirs if not (d / "checkpoint.pt").is_file()]
    if missing:
        ap.error(f"no checkpoint.pt in {', '.join(missing)}: pass trial folders (e.g. cache/grid/table3/...)")
    store = json.loads(args.out.read_text()) if args.out.exists() else {"runs": [], "data": {}}
    for d in args.run_dirs:
        key = {"grid": d.resolve().parent.name, "run": d.name, "eval_seed": args.eval_seed}
        if any({k: r[k] for k in key} == key for r in store["runs"]):
            print(f"{d} (reset seeds from {args.eval_seed}): already in {args.out}", flush=True)
            continue
        agent = load_agent(d / "checkpoint.pt")
        nq, dt = body_of(agent.env_id)
        name = agent.info["dataset"]
        ds = load_dataset(name, progress=False)
        other = made_on_other_data(d, ds)
        if other:
            raise SystemExit(f"{d}: {other}")
        if name not in store["data"]:
            store["data"][name] = data_posture(ds.observations, ds.episode_slices(), nq, dt)
        res = evaluate(agent, episodes=args.episodes, seed=args.eval_seed, record_states=True)
        store["runs"].append(key | {"dataset": name, "normalized_mean": round(float(res.normalized.mean()), 2)}
                             | rollout_posture(res.qpos))
        write_result(args.out, {"what": "where trained agents' bodies go in their evaluation episodes (distance, "
                                        f"mean height and pitch after {SETTLE} steps), and the datasets' own",
                                "runs": store["runs"], "data": store["data"]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
