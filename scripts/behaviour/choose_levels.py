"""Choose the snapshot of each dataset level from the cards and write data/policies/<env>/levels.json.

    python scripts/behaviour/choose_levels.py hopper [--max-step N]

medium: the snapshot whose evaluated mean return is inside D4RL's medium band, closest to its centre
        (if none is inside yet: the best one below the band, flagged "in_band": false);
expert: the best evaluated snapshot (flagged against the expert aim);
random: the step-0 (untrained) actor; history: every snapshot up to medium (for medium-replay).
Re-running after more training changes the recipes, so every dataset is regenerated: re-execute the
notebooks afterwards (make notebooks).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from cgm_lite.utils import atomic_write_json  # noqa: E402

MEDIUM_BAND = {"hopper": (1300, 1800), "halfcheetah": (4000, 5500), "walker2d": (2500, 3500)}
EXPERT_AIM = {"hopper": 3000, "halfcheetah": 9000, "walker2d": 4000}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("env", choices=sorted(MEDIUM_BAND))
    ap.add_argument("--max-step", type=int, default=None, help="ignore snapshots after this env step")
    ap.add_argument("--rechoose-medium", action="store_true",
                    help="choose medium again even if levels.json already has one inside the band (the "
                         "default keeps it, so medium and medium-replay stay fixed while expert improves)")
    args = ap.parse_args(argv)
    folder = ROOT / "data" / "policies" / args.env
    cards = []
    for p in sorted(folder.glob("step_*.json")):
        c = json.loads(p.read_text())
        if "evaluation" in c and (args.max_step is None or c["env_steps"] <= args.max_step):
            cards.append((p.with_suffix(".npz").name, c))
    if not cards:
        print(f"no evaluated snapshots in {folder}", file=sys.stderr)
        return 1
    ret = lambda c: c["evaluation"]["return_mean"]  # noqa: E731
    lo, hi = MEDIUM_BAND[args.env]
    inside = [fc for fc in cards if lo <= ret(fc[1]) <= hi]
    old = json.loads((folder / "levels.json").read_text()) if (folder / "levels.json").exists() else {}
    kept = [fc for fc in inside if fc[0] == old.get("medium")]
    if kept and not args.rechoose_medium:
        medium = kept[0]
    elif inside:
        medium = min(inside, key=lambda fc: abs(ret(fc[1]) - (lo + hi) / 2))
    else:
        below = [fc for fc in cards if ret(fc[1]) < lo] or cards
        medium = max(below, key=lambda fc: ret(fc[1]))
    expert = max(cards, key=lambda fc: ret(fc[1]))
    random = min(cards, key=lambda fc: fc[1]["env_steps"])
    history = [[f, c["env_steps"]] for f, c in cards if c["env_steps"] <= medium[1]["env_steps"]]
    summary = lambda fc: {"file": fc[0], "env_steps": fc[1]["env_steps"], **fc[1]["evaluation"]}  # noqa: E731
    out = {
        "env": args.env, "random": random[0], "medium": medium[0], "expert": expert[0],
        "history": history, "learning_starts": medium[1]["hyperparameters"]["learning_starts"],
        "medium_band": [lo, hi], "expert_aim": EXPERT_AIM[args.env],
        "cards": {"random": summary(random), "medium": summary(medium), "expert": summary(expert)},
        "medium_in_band": bool(lo <= ret(medium[1]) <= hi),
        "expert_reaches_aim": bool(ret(expert[1]) >= EXPERT_AIM[args.env]),
        "trained_env_steps": max(c["env_steps"] for _, c in cards),
    }
    atomic_write_json(folder / "levels.json", out)
    print(json.dumps({k: out[k] for k in ("random", "medium", "expert", "medium_in_band",
                                          "expert_reaches_aim", "trained_env_steps")}))
    print({k: (v["env_steps"], v["return_mean"]) for k, v in out["cards"].items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
