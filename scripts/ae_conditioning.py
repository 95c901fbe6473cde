"""Does a trained CGM listen to its advantage token? Evaluate finished CGM runs with the advantage asked at
test time replaced: c(s) itself (Eq. 7, the run's own evaluation), constants at quantiles of the AE labels
the network was trained on (Eq. 6), and c(s) refitted with other expectiles sigma2 (Eq. 7; the runs use
ACT's 0.98, near the labels' in-sample maximum at each state). If the score rises with the asked advantage,
the network uses the conditioning the way the paper means it; if it stays flat, the AE tokens carry little
it can act on.

    python scripts/ae_conditioning.py RUN_DIR [RUN_DIR ...] [--episodes 10] [--eval-seed 100]
                                      [--sigma2 0.5 0.7 0.9]

RUN_DIR: a CGM trial folder holding checkpoint.pt and advantage_stage.pt (a grid trial's cache folder,
e.g. cache/grid/table3/hopper-medium__cgm__seed0). By default episodes use the grid's reset seeds (100, 101,
...), so the c(s) row repeats the trial's last evaluation (checked: `same_as_trial`); `--eval-seed 200`
plays fresh ones. The asked advantages are in the labels' own units (ACT's normalisation: nonzero
advantages divided by their std, times 2); each row also gives its median ask over the data's states as a
quantile of the labels, and the success rate on a maze. A refit repeats the run's advantage stage with the
library (fit_value, relabel, fit_predictor; same settings and seed: `labels_reproduced` checks it gives the
stored labels) and changes only sigma2. Results are added to data/results/ae_conditioning.json per run and
seed set (one already there is skipped), with the sigma2 named in advance for the fair comparison
(NAMED_IN_ADVANCE below), and drawn in its .png; `cgm_lite.experiments.results.probe_markdown` tabulates them.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from cgm_lite.advantage.gae import relabel
from cgm_lite.advantage.predictor import fit_predictor
from cgm_lite.advantage.value import fit_value
from cgm_lite.config import RunConfig
from cgm_lite.data import load_dataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.experiments import grid, results
from cgm_lite.experiments.pipeline import ADVANTAGE_FILE, EVAL_SEED, dataset_arrays_hash, load_agent, made_on_other_data
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.experiments.train import load_checkpoint
from cgm_lite.utils import Stopwatch, cpu_description, write_result

ROOT = Path(__file__).resolve().parents[1]
QUANTILES = (0.02, 0.25, 0.5, 0.75, 0.98, 1.0)
# The lower sigma2 named in advance (after the first four probes: the best refit on hopper-medium-replay and
# pointmaze-medium) as the one to compare with the trial's own c(s) on every trial probed later; only those
# count in the comparison (cgm_lite.experiments.results.probe_markdown). It is a record of a choice made
# before the later probes ran: the store refuses a different one (main), so it cannot be changed after the fact.
NAMED_IN_ADVANCE = {"sigma2": 0.7, "when": "issue #13, closing note of session 12, 2026-12-15", "named_after": [
    "table3/hopper-medium__cgm__seed0", "table3/hopper-medium-replay__cgm__seed0",
    "mazes/pointmaze-medium__cgm__seed0", "mazes/pointmaze-umaze__cgm__seed0"]}


class ConstantAdvantage:
    """A stand-in for c(s): the same advantage asked at every state."""

    def __init__(self, value: float):
        self.value = float(value)

    def predict(self, observations) -> np.ndarray:
        return np.full(len(observations), self.value, np.float32)


def trained_config(run_dir: Path) -> RunConfig:
    """The settings the trial was trained with, as its checkpoint records them."""
    return RunConfig.from_dict(load_checkpoint(run_dir / "checkpoint.pt")["extra"]["run_config"])


def refitted_predictors(run_dir: Path, ds, labels: np.ndarray, sigma2s) -> tuple[dict, bool]:
    """c(s) refitted with each sigma2 on the run's own advantage stage; and whether that stage, recomputed,
    gave the stored labels again."""
    cfg = trained_config(run_dir)
    seed = torch.load(run_dir / ADVANTAGE_FILE, map_location="cpu", weights_only=True)["key"]["seed"]
    normalizer = ObsNormalizer.from_dataset(ds)  # what train_agent gives V, c(s) and the policy
    ae = relabel(ds, fit_value(ds, cfg.value, seed, normalizer, progress=False).model, cfg.gae)
    same = bool(np.allclose(ae.advantages, labels, atol=1e-5))
    return {s2: fit_predictor(ae, cfg.override({"predictor": {"sigma2": s2}}).predictor, seed, normalizer,
                              progress=False).model for s2 in sigma2s}, same


def probe(run_dir: Path, episodes: int, sigma2s, dataset=None, eval_seed: int = EVAL_SEED) -> dict:
    """One run: its labels' quantiles, c(s) on the data's states, and the score per asked advantage.
    ``dataset``: the run's training data (default: loaded by the name its checkpoint records); refused when
    the checkpoint records other arrays (made on another kind of processor, see ``dataset_arrays_hash``)."""
    clock = Stopwatch()
    agent = load_agent(run_dir / "checkpoint.pt")
    if agent.conditioning != "advantage":
        raise SystemExit(f"{run_dir} holds a {agent.algo} run; this probe needs an advantage-conditioned one (cgm)")
    stage = torch.load(run_dir / ADVANTAGE_FILE, map_location="cpu", weights_only=True)
    labels = stage["advantages"].numpy()
    ds = load_dataset(agent.info["dataset"], progress=False) if dataset is None else dataset
    if len(ds) != len(labels):
        raise SystemExit(f"{run_dir}: {len(labels)} labels but {agent.info['dataset']} has {len(ds)} transitions")
    if why := made_on_other_data(run_dir, ds):
        raise SystemExit(f"{run_dir} was trained on other data than {agent.info['dataset']} gives here ({why}): the "
                         "recipe is the same, the processor kind is not; probe it on a machine of the kind that "
                         "trained it")
    here = dataset_arrays_hash(ds)
    c_of_s = agent.predictor
    refits, reproduced = refitted_predictors(run_dir, ds, labels, sigma2s) if sigma2s else ({}, None)
    asks = [("c(s)", c_of_s)] + [(f"label q{q:g}", ConstantAdvantage(np.quantile(labels, q))) for q in QUANTILES]
    asks += [(f"c(s) sigma2={s2:g}", p) for s2, p in refits.items()]
    rows = []
    for name, pred in asks:
        median_ask = float(np.median(pred.predict(ds.observations)))  # over the data's states
        agent.predictor = pred
        s = evaluate(agent, episodes=episodes, seed=eval_seed).summary()
        rows.append({"asked": name, "constant": isinstance(pred, ConstantAdvantage),
                     "median_ask": round(median_ask, 3), "ask_label_quantile": round(float((labels <= median_ask).mean()), 3),
                     "normalized_mean": round(s["normalized_mean"], 2), "normalized_std": round(s["normalized_std"], 2),
                     "length_mean": s["length_mean"]} | ({"success_rate": s["success_rate"]} if "success_rate" in s else {}))
        print(f"{run_dir.name}: ask {name:15s} (median {median_ask:7.3f}, label quantile {rows[-1]['ask_label_quantile']:.2f}) "
              f"-> normalised {s['normalized_mean']:6.1f} +- {s['normalized_std']:5.1f}, length {s['length_mean']:.0f}",
              flush=True)
    trial = grid.read_result(grid.RESULTS_ROOT / run_dir.parent.name / f"{run_dir.name}.json")
    same = None
    if trial is not None and eval_seed == EVAL_SEED:  # the grid's own last point: same checkpoint and reset seeds
        last = trial["score"]
        same = bool(last["step"] == agent.info["steps"] and abs(last["normalized_mean"] - rows[0]["normalized_mean"]) < 0.01)
    trained = trained_config(run_dir).predictor.sigma2
    return {"run": run_dir.name, "grid": run_dir.parent.name, "dataset": agent.info["dataset"],
            "updates": agent.info["steps"], "sigma2_as_trained": trained, "episodes": episodes, "eval_seed": eval_seed, "same_as_trial": same,
            "labels_reproduced": reproduced, "command": "python scripts/ae_conditioning.py "
            f"{run_dir.relative_to(ROOT) if run_dir.is_relative_to(ROOT) else run_dir} --episodes {episodes} "
            f"--eval-seed {eval_seed} --sigma2 {' '.join(f'{x:g}' for x in sigma2s)}",
            "labels": {f"q{q:g}": round(float(np.quantile(labels, q)), 3) for q in QUANTILES},
            "dataset_arrays": here, "cpu": cpu_description(),
            "times": clock.times(),
            "results": rows}


def plot(runs: list[dict], path: Path) -> None:
    """One panel per run: the score against what was asked (as a quantile of the training labels)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(dict.fromkeys((r["grid"], r["run"]) for r in runs))
    cols = min(4, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    for ax in axes.flat[len(names):]:
        ax.axis("off")
    for ax, key in zip(axes.flat, names):
        for r in [r for r in runs if (r["grid"], r["run"]) == key]:
            const = [x for x in r["results"] if x["constant"]]
            line, = ax.plot([x["ask_label_quantile"] for x in const], [x["normalized_mean"] for x in const], "-o",
                            label=f"constant asks (reset seeds {r['eval_seed']}+)")
            for x in r["results"]:
                if not x["constant"]:  # c(s) and its refits, at the median of what they ask on the data
                    ax.plot([x["ask_label_quantile"]], [x["normalized_mean"]], "*" if x["asked"] == "c(s)" else "s",
                            color=line.get_color(), mfc="none", ms=9)
                    own = f"c(s), {r['sigma2_as_trained']:g}" if "sigma2_as_trained" in r else "c(s) as trained"
                    ax.annotate(x["asked"].replace("c(s) ", "") if x["asked"] != "c(s)" else own,
                                (x["ask_label_quantile"], x["normalized_mean"]), fontsize=6)
        ax.set_title(f"{key[0]}/{key[1]}", fontsize=8)
        ax.set(xlabel="median ask, as a quantile of the training labels",
               ylabel="normalised score", xlim=(0, 1.02))
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--eval-seed", type=int, default=EVAL_SEED,
                    help=f"reset seed of the first episode (default {EVAL_SEED}, the grid's; another: fresh episodes)")
    ap.add_argument("--sigma2", type=float, nargs="*", default=[0.5, 0.7, 0.9],
                    help="expectiles of the refitted c(s), each in (0, 1) (none: skip the refits)")
    ap.add_argument("--out", type=Path, default=results.PROBE_FILE)
    args = ap.parse_args(argv)
    bad = [s2 for s2 in args.sigma2 if not 0 < s2 < 1]
    if bad or args.episodes < 1:
        ap.error(f"--sigma2 must lie in (0, 1) (got {bad}) and --episodes be >= 1 (got {args.episodes})")
    for d in args.run_dirs:
        missing = [f for f in ("checkpoint.pt", ADVANTAGE_FILE) if not (d / f).exists()]
        if missing:
            raise SystemExit(f"{d} has no {' or '.join(missing)}: pass a CGM trial folder (e.g. cache/grid/table3/...)")
    stored = json.loads(args.out.read_text()) if args.out.exists() else {}
    if stored.get("named_in_advance", NAMED_IN_ADVANCE) != NAMED_IN_ADVANCE:
        raise SystemExit(f"{args.out} records another sigma2 named in advance ({stored['named_in_advance']}) than "
                         f"this script ({NAMED_IN_ADVANCE}): a choice made in advance is not changed after the "
                         "probes it is tested on; write a new store with --out")
    runs = stored.get("runs", [])
    for d in args.run_dirs:
        key = (d.resolve().parent.name, d.name, args.eval_seed)
        if any((r["grid"], r["run"], r["eval_seed"]) == key for r in runs):
            print(f"{d} (reset seeds from {args.eval_seed}): already in {args.out}", flush=True)
            continue
        runs.append(probe(d.resolve(), args.episodes, args.sigma2, eval_seed=args.eval_seed))
        write_result(args.out, {"what": "CGM runs evaluated with the asked advantage replaced by constants "
                                        "and by c(s) refitted with other expectiles",
                                "named_in_advance": NAMED_IN_ADVANCE, "runs": runs})
    plot(runs, args.out.with_suffix(".png"))
    print("wrote", args.out.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
