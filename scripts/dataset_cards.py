"""Summarise every dataset whose behaviour policies exist (default sizes) into data/datasets.json,
and print the README tables.   python scripts/dataset_cards.py [--envs hopper walker2d halfcheetah pointmaze antmaze]

The maze datasets' cards say how often an episode of the data gets to the test goal (none has to: the
point of stitching) and what the data's controller did (goals reached; the ant's falls).

Generates (and caches) each dataset on first use: ~45 s per 200k transitions on this machine.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
from cgm_lite.data import regenerated as data  # noqa: E402
from cgm_lite.experiments.pipeline import dataset_arrays_hash  # noqa: E402
from cgm_lite.utils import atomic_write_json, machine_kind  # noqa: E402
from readme_tables import dataset_table, maze_dataset_table  # noqa: E402

MAZES = ("pointmaze", "antmaze")


def maze_card(name: str) -> dict:
    t = time.time()
    ds = data.load_dataset(name, progress=False)
    s, rets = ds.summary(), ds.episode_returns()
    keep = ("controller_goals_reached", "goals_reached", "flips", "goals", "test_start_cell", "test_goal_cell")
    return {k: s[k] for k in ("transitions", "episodes", "return_mean", "return_std")} | {
        "episodes_with_reward": int((rets > 0).sum()), "share_with_reward": float((rets > 0).mean()),
        "fingerprint": ds.meta["fingerprint"], "arrays": dataset_arrays_hash(ds), "cpu": machine_kind(),
        "recipe": ds.meta["segments"]} | {
        k: ds.meta[k] for k in keep if k in ds.meta} | {"seconds_to_load_or_generate": round(time.time() - t, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--envs", nargs="+", default=list(data.ENVS) + list(MAZES),
                    choices=list(data.ENVS) + list(MAZES))
    args = ap.parse_args(argv)
    out_path = ROOT / "data" / "datasets.json"
    cards = json.loads(out_path.read_text()) if out_path.exists() else {}
    for env in args.envs:
        if env in MAZES:
            for name in (data.MAZE_NAMES if env == "pointmaze" else data.ANTMAZE_NAMES):
                if not name.endswith("-dense"):  # the dense variants are the same streams
                    cards[name] = maze_card(name)
                    print(name, cards[name]["share_with_reward"], flush=True)
            continue
        try:
            table = data.levels(env)
        except FileNotFoundError as e:
            print(f"skip {env}: {e}")
            continue
        for level in data.LEVELS:
            name = f"{env}-{level}"
            t = time.time()
            ds = data.load_dataset(name, progress=False)
            s = ds.summary()
            cards[name] = {k: s[k] for k in ("transitions", "episodes", "terminals", "timeouts", "return_mean",
                                             "return_std", "normalized_mean", "normalized_std")} | {
                "fingerprint": ds.meta["fingerprint"], "arrays": dataset_arrays_hash(ds), "cpu": machine_kind(),
                "recipe": ds.meta["segments"],
                "medium_in_band": table["medium_in_band"], "expert_reaches_aim": table["expert_reaches_aim"],
                "seconds_to_load_or_generate": round(time.time() - t, 1)}
            print(name, cards[name]["normalized_mean"], flush=True)
    # Re-read just before writing so that a run for other envs that finished meanwhile is not overwritten.
    latest = json.loads(out_path.read_text()) if out_path.exists() else {}
    cards = latest | {k: v for k, v in cards.items() if k.split("-", 1)[0] in args.envs or k not in latest}
    atomic_write_json(out_path, cards)
    print("\n" + dataset_table() + "\n\n" + maze_dataset_table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
