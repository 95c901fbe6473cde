"""Ship the final checkpoint of a finished grid trial, so that notebooks can run it on a fresh machine:

    python scripts/ship_checkpoint.py experiments/mazes.toml pointmaze-umaze__cgm__seed0

copies ``cache/grid/<spec>/<trial>/checkpoint.pt`` to ``data/checkpoints/<dataset>/<algo>/`` with a card
(``card.json``: the trial's learning curve, its last evaluation, training CPU time, where it came from) in
the format of the other shipped checkpoints. The trial must be finished (its result JSON in the store) and
the checkpoint must be the one of that result (same step); an existing shipped checkpoint is kept unless
``--force``.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cgm_lite.experiments.grid import CACHE_ROOT, RESULTS_ROOT, load_spec, read_result  # noqa: E402
from cgm_lite.experiments.train import load_checkpoint  # noqa: E402
from cgm_lite.utils import atomic_write_json  # noqa: E402


def ship(spec_path: Path, trial_id: str, cache_root: Path = CACHE_ROOT, results_root: Path = RESULTS_ROOT,
         out_root: Path = ROOT / "data" / "checkpoints", force: bool = False) -> Path:
    spec = load_spec(spec_path)
    result = read_result(Path(results_root) / spec.name / f"{trial_id}.json")
    if result is None:
        raise SystemExit(f"{trial_id} has no finished result in {results_root}/{spec.name}/: run the grid first")
    src = Path(cache_root) / spec.name / trial_id / "checkpoint.pt"
    state = load_checkpoint(src)
    if state["step"] != result["updates"]:
        raise SystemExit(f"{src} is at step {state['step']}, the result at {result['updates']}: not the same run")
    t = result["trial"]
    dest = Path(out_root) / t["dataset"] / t["algo"]
    if (dest / "checkpoint.pt").exists() and not force:
        raise SystemExit(f"{dest}/checkpoint.pt exists; pass --force to replace it")
    dest.mkdir(parents=True, exist_ok=True)
    tmp = dest / "checkpoint.pt.tmp"
    shutil.copyfile(src, tmp)
    tmp.replace(dest / "checkpoint.pt")
    last = result["curve"][-1]
    card = {"algo": t["algo"], "dataset": t["dataset"], "dataset_fingerprint": result["dataset_fingerprint"],
            "dataset_arrays": result.get("dataset_arrays"),
            "preset": result["spec"]["preset"], "updates": result["updates"], "seed": t["seed"],
            "source": f"grid trial {spec.name}/{trial_id} ({spec_path.name})",
            "evaluation": {"episodes": result["spec"]["eval_episodes"], "seed": result["eval_seed"]} | {
                k: last[k] for k in ("normalized_mean", "normalized_std", "return_mean", "length_mean",
                                     "success_rate") if k in last},
            "learning_curve": result["curve"], "training_cpu_seconds": result["times"]["train_cpu_seconds"],
            "machine": result["machine"], "cpu": result.get("cpu"), "versions": result["versions"]}
    atomic_write_json(dest / "card.json", card)
    print(f"shipped {trial_id} -> {dest}/checkpoint.pt")
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", type=Path)
    ap.add_argument("trial", help="a trial id, e.g. pointmaze-umaze__cgm__seed0")
    ap.add_argument("--force", action="store_true", help="replace an existing shipped checkpoint")
    args = ap.parse_args(argv)
    ship(args.spec, args.trial, force=args.force)
    return 0


if __name__ == "__main__":
    sys.exit(main())
