"""What does a low score look like? How far a trained agent's body goes and how it is pitched, beside the data.

A normalised score of 2 can be a cheetah that stands still or one that tips over; the number alone does not
say which. This script replays a finished trial's evaluation episodes (reset seeds 100+, the grid's) and
summarises the MuJoCo root of the body in each (hopper, halfcheetah, walker2d: qpos[0] forward position,
qpos[1] the root's z, qpos[2] its pitch): the distance travelled, the mean pitch and root z after the first
``SETTLE`` steps, which episodes stood still or went on their back, and the opening lean (the pitch farthest
from level over the first ``OPENING`` states: Gymnasium's Hopper and Walker2d end an episode once it leaves
+-0.2 rad, resp. +-1 rad). The same numbers for the dataset's own episodes come from
its stored qpos (D4RL's ``infos/qpos``, the state before each step); a medium-expert dataset's are given
for its whole and for each of its two parts (the medium policy's episodes, then the expert's: their
openings differ). Results go to
:data:`cgm_lite.experiments.results.POSTURE_FILE` (data/results/rollout_posture.json), one entry per trial,
reset seed and episode count, each with its CPU, arrays, command and time; ``results.posture_markdown``
tabulates them.

    python scripts/rollout_posture.py RUN_DIR [RUN_DIR ...] [--episodes 10] [--eval-seed 100]
    python scripts/rollout_posture.py --recount     # "on its back" counted again in the store, no rollouts

RUN_DIR: a trial folder holding checkpoint.pt (e.g. cache/grid/table3/halfcheetah-medium-replay__bc__seed0).
Pitch: MuJoCo's rotation about the y axis, positive turning the front (+x) down; the joint has no limit, so
a body on its back reads about +-pi, and one that turned over and landed again about +-2 pi (upright: the
"on its back" count folds the angle). Root z: halfcheetah's is the change from its start height (0.7 m);
hopper's and walker2d's are the height itself (1.25 m at the start).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from cgm_lite.data import load_dataset
from cgm_lite.data.regenerated import expert_start, parse_name
from cgm_lite.experiments.pipeline import EVAL_SEED, dataset_arrays_hash, load_agent, made_on_other_data
from cgm_lite.experiments.results import POSTURE_FILE
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.utils import Stopwatch, atomic_write_json, cpu_description

SETTLE = 100  # steps left out of the mean root z and pitch (the start pose says nothing of the gait)
OPENING = 20  # states: the opening lean is the pitch farthest from level over an episode's first OPENING
STILL = 1.0  # metres: an episode whose body travels less than this stood still
ON_BACK = np.pi / 2  # rad: an episode whose mean pitch after SETTLE, folded into [-pi, pi), is beyond this
#                      (either way) went on its back; a full somersault (about 2 pi) folds to about level
BODIES = ("Hopper", "HalfCheetah", "Walker2d")


def on_back(pitch_means) -> int:
    """How many episodes went on their back: a mean pitch whose angle, folded into [-pi, pi), lies beyond
    +-ON_BACK. The pitch joint has no limit, so a body that turned over once and landed on its feet again
    reads about 2 pi: it is upright, not on its back."""
    folded = (np.asarray(pitch_means, dtype=float) + np.pi) % (2 * np.pi) - np.pi
    return int(np.sum(np.abs(folded) > ON_BACK))


def recount(store: dict) -> int:
    """Count "on_back" again with :func:`on_back` in every entry of a posture store (runs, datasets and their
    parts) from the per-episode mean pitches it keeps; returns how many counts changed. For a store written
    before the fold (when 2 pi counted as on its back)."""
    entries = store["runs"] + [e for d in store["data"].values() for e in [d, *d.get("parts", {}).values()]]
    changed = 0
    for e in entries:
        n = on_back(e["per_episode"]["pitch"])
        changed += n != e["on_back"]
        e["on_back"] = n
    return changed


def posture(qpos: list[np.ndarray]) -> dict:
    """From the qpos of each episode (steps x nq; x = qpos[:, 0], root z qpos[:, 1], pitch qpos[:, 2]): per
    episode the distance (last x - first x), and the mean root z and pitch over its steps after SETTLE (all
    of them in an episode that short), and the opening lean: the pitch of largest magnitude (sign kept) over
    its first OPENING states (for an agent's episode these include the state it ended in; a dataset's qpos
    are the states before each step); over episodes their means, the least and most, how many stood still
    (|distance| < STILL) and how many went on their back (:func:`on_back`)."""
    def after(x):
        return x[SETTLE:] if len(x) > SETTLE else x
    dist = np.array([q[-1, 0] - q[0, 0] for q in qpos])
    pitch = np.array([after(q[:, 2]).mean() for q in qpos])
    z = np.array([after(q[:, 1]).mean() for q in qpos])
    lean = np.array([q[:OPENING, 2][np.argmax(np.abs(q[:OPENING, 2]))] for q in qpos])
    return {"episodes": len(qpos), "distance_mean": round(float(dist.mean()), 3),
            "distance_min": round(float(dist.min()), 3), "distance_max": round(float(dist.max()), 3),
            "still": int(np.sum(np.abs(dist) < STILL)), "on_back": on_back(pitch),
            "pitch_mean": round(float(pitch.mean()), 4),
            "pitch_min": round(float(pitch.min()), 4), "pitch_max": round(float(pitch.max()), 4),
            "rootz_mean": round(float(z.mean()), 4),
            "opening_lean_mean": round(float(lean.mean()), 4),
            "opening_lean_min": round(float(lean.min()), 4), "opening_lean_max": round(float(lean.max()), 4),
            "per_episode": {"distance": [round(float(d), 2) for d in dist],
                            "pitch": [round(float(p), 3) for p in pitch],
                            "opening_lean": [round(float(x), 3) for x in lean],
                            "steps": [int(len(q)) for q in qpos]}}


def data_posture(ds) -> dict:
    """:func:`posture` of a dataset's own episodes (its stored qpos); for a medium-expert dataset also
    ``parts``: the same for the episodes of each of its segments (the recipe's medium policy, then its
    expert: each segment's episodes lie inside it, the collection ends them at its last transition)."""
    if ds.qpos is None:
        raise SystemExit(f"{ds.name} has no stored qpos: regenerate it (python -m cgm_lite datasets make {ds.name})")
    slices = ds.episode_slices()
    out = posture([ds.qpos[s] for s in slices])
    if parse_name(ds.name)[1] == "medium-expert":
        (medium, _), (expert, _) = ds.meta["segments"]
        n_medium = expert_start(ds)
        out["parts"] = {f"medium ({medium})": posture([ds.qpos[s] for s in slices if s.start < n_medium]),
                        f"expert ({expert})": posture([ds.qpos[s] for s in slices if s.start >= n_medium])}
    return out


def check_body(env_id: str) -> None:
    """A clear error for an env whose root is not (x, z, pitch)."""
    if not env_id.startswith(BODIES):
        raise SystemExit(f"{env_id}: the posture is read for {', '.join(BODIES)} only (their root is x, z, "
                         "pitch); a maze agent's path is drawn by notebook 09 instead")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="*", type=Path)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    ap.add_argument("--out", type=Path, default=POSTURE_FILE)
    ap.add_argument("--recount", action="store_true",
                    help="count 'on its back' again in the store with the current rule (no rollouts)")
    args = ap.parse_args(argv)
    if args.recount:
        if args.run_dirs:
            ap.error("--recount replays nothing: pass it without RUN_DIRs")
        if not args.out.exists():
            ap.error(f"--recount: no posture store at {args.out}")
        store = json.loads(args.out.read_text())
        changed = recount(store)
        if changed:
            atomic_write_json(args.out, store)
        print(f"{args.out}: {changed} 'on its back' count{'' if changed == 1 else 's'} changed", flush=True)
        return 0
    if not args.run_dirs:
        ap.error("pass at least one RUN_DIR (a trial folder holding checkpoint.pt), or --recount")
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1 (got {args.episodes})")
    missing = [str(d) for d in args.run_dirs if not (d / "checkpoint.pt").is_file()]
    if missing:
        ap.error(f"no checkpoint.pt in {', '.join(missing)}: pass trial folders (e.g. cache/grid/table3/...)")
    # One thread, as the grid's trials evaluate: on two, the sums run in another order and a walker's
    # episodes can part from the trial's (CQL's walker2d-medium replayed to 46.7, its trial's last point 46.4).
    torch.set_num_threads(1)
    store = json.loads(args.out.read_text()) if args.out.exists() else {"runs": [], "data": {}}
    recount(store)  # entries from before the fold are written back with today's rule beside the new ones
    for d in args.run_dirs:
        key = {"grid": d.resolve().parent.name, "run": d.name, "eval_seed": args.eval_seed, "episodes": args.episodes}
        if any({k: r.get(k) for k in key} == key for r in store["runs"]):
            print(f"{d} ({args.episodes} episodes from reset seed {args.eval_seed}): already in {args.out}", flush=True)
            continue
        clock = Stopwatch()
        agent = load_agent(d / "checkpoint.pt")
        check_body(agent.env_id)
        name = agent.info["dataset"]
        ds = load_dataset(name, progress=False)
        other = made_on_other_data(d, ds)
        if other:
            raise SystemExit(f"{d}: {other}")
        arrays = dataset_arrays_hash(ds)
        had = store["data"].get(name, {})
        if had.get("dataset_arrays") != arrays or "opening_lean_mean" not in had:  # new, other arrays, or older
            store["data"][name] = {"dataset_arrays": arrays, "cpu": cpu_description()} | data_posture(ds)
        res = evaluate(agent, episodes=args.episodes, seed=args.eval_seed, record_states=True)
        store["runs"].append(key | {"dataset": name, "dataset_arrays": arrays,
                                    "normalized_mean": round(float(res.normalized.mean()), 3)}
                             | posture(res.qpos)
                             | {"cpu": cpu_description(), "command": "python " + " ".join(sys.argv),
                                "times": clock.times()})
        atomic_write_json(args.out, {"what": "where trained agents' bodies go in their evaluation episodes "
                                             f"(distance, mean root z and pitch after {SETTLE} steps), and the "
                                             "datasets' own episodes", "runs": store["runs"], "data": store["data"]})
        print(f"{d}: {store['runs'][-1]['distance_mean']:.1f} m on average, {store['runs'][-1]['still']} of "
              f"{args.episodes} stood still; wrote {args.out}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
