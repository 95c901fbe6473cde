"""``python -m cgm_lite train | evaluate | pipeline`` (see README for examples).

Every setting of a run is a flag built from :mod:`cgm_lite.config` (``--train.steps``, ``--value.sigma``,
``--gae.lam`` ...; ``train --help`` lists them with their meaning); ``--preset`` picks the starting
values and the flags a user gives change them. ``--steps``, ``--lam`` and ``--bf16`` are short names
for ``--train.steps``, ``--gae.lam`` and ``--train.bf16``.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import torch

from cgm_lite.agents.registry import ALGOS, build_model, probe_batch
from cgm_lite.cli.flags import add_config_flags, config_changes
from cgm_lite.config import DEFAULT_PRESET, PRESETS, QUICK_STEPS, preset
from cgm_lite.data import load_dataset
from cgm_lite.data.regenerated import cache_path, recipe
from cgm_lite.experiments.pipeline import EVAL_EPISODES, EVAL_SEED, load_agent, train_agent
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.experiments.train import peek_precision, seconds_per_update
from cgm_lite.utils import StagedProgress, atomic_write_bytes, atomic_write_json, check_writable

ALIASES = {"--steps": "train.steps", "--lam": "gae.lam", "--bf16": "train.bf16"}
PIPELINE_EVAL_EVERY = 2500  # the pipeline's learning curve: an evaluation every 2,500 updates

# What the pipeline's time-left display expects a stage to cost before it starts, in seconds per unit, on
# a 2-core machine with one thread. Only stages not yet started use them, scaled by how fast this machine ran
# the finished ones; a running stage is timed by its own rate. The training stage is not taken from here:
# a few of its updates are timed on this machine, in the run's precision, before the plan is made
# (training_seconds_per_update); SECONDS_PER_UPDATE stands in only where that timing cannot be made.
SECONDS_PER = {"transition generated": 1 / 6500, "V update": 1 / 410, "c(s) update": 1 / 460,
               "transition relabelled": 1e-5, "episode step": 2e-4}
SECONDS_PER_UPDATE = {"windows": 0.05, "bc": 0.0022, "rvs": 0.0022, "iql": 0.0086, "cql": 0.1}
PROBE_UPDATES = 8  # updates timed for the training stage's estimate


def add_run_args(p, algo_default: str | None = None, eval_every: int = 0) -> None:
    """The arguments of a training run (``train`` and ``pipeline``), every setting of the config included."""
    p.add_argument("--dataset", required=True, help="e.g. hopper-medium-replay (see `datasets list`)")
    p.add_argument("--algo", default=algo_default, required=algo_default is None, choices=list(ALGOS),
                   help="; ".join(f"{k}: {v.description}" for k, v in ALGOS.items()))
    p.add_argument("--size", type=int, default=None, help="dataset transitions (default: the level's)")
    p.add_argument("--preset", default=DEFAULT_PRESET, choices=sorted(PRESETS),
                   help="lesson (minutes) or paper (days here): the starting values of every setting")
    p.add_argument("--seed", type=int, default=0, help="seeds the fits, the model and the batches")
    p.add_argument("--out", type=Path, default=None,
                   help="run folder (default runs/<dataset>[-<size>]-<algo>-<preset>-seed<seed>)")
    p.add_argument("--eval-every", type=int, default=eval_every,
                   help=f"evaluate every N updates for a learning curve in the checkpoint (0: none; default "
                        f"{eval_every})")
    p.add_argument("--episodes", type=int, default=EVAL_EPISODES, help="episodes of each evaluation")
    add_config_flags(p, ALIASES)
    p.add_argument("--quick", action="store_true",
                   help=f"a demo of a few minutes: {QUICK_STEPS} updates unless --steps says otherwise (the "
                        "agent is not trained to convergence)")
    p.add_argument("--fp32", dest="train.bf16", action="store_false", default=argparse.SUPPRESS,
                   help="train in fp32 (= --no-bf16; the sequence models' default, auto, takes bf16 autocast "
                        "only on a CPU with bf16 units, see `doctor`)")


def add_arguments(command: str, parser) -> None:
    """The arguments of ``train``, ``evaluate`` or ``pipeline`` on their subparser."""
    if command == "train":
        add_run_args(parser)
        parser.set_defaults(func=_train_command)
    elif command == "evaluate":
        parser.add_argument("--checkpoint", type=Path, required=True)
        parser.add_argument("--episodes", type=int, default=EVAL_EPISODES)
        parser.add_argument("--seed", type=int, default=EVAL_SEED, help="reset seed of the first episode")
        parser.add_argument("--sequential", action="store_true", help="one episode at a time (slower)")
        parser.add_argument("--json", type=Path, default=None, help="also write the result here")
        parser.set_defaults(func=_evaluate)
    else:
        add_run_args(parser, algo_default="cgm", eval_every=PIPELINE_EVAL_EVERY)
        parser.set_defaults(func=_pipeline)


def _train_command(args) -> int:
    _train(args)
    return 0


def run_config(args):
    """The run's config: the preset and recipe of ``--algo``, the flags on top, ``--quick``'s length.
    Every setting is checked here, before any work."""
    if args.eval_every < 0:
        raise ValueError(f"--eval-every must be >= 0 (0: no learning curve), got {args.eval_every}")
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1 (evaluation episodes), got {args.episodes}")
    changes = config_changes(args)
    if args.quick and "steps" not in changes.get("train", {}):
        changes.setdefault("train", {})["steps"] = QUICK_STEPS
    return preset(args.preset, args.algo).override(changes)


def run_folder(args) -> Path:
    """The run folder: ``--out``, or runs/<dataset>[-<size>]-<algo>-<preset>-seed<seed>."""
    size = f"-{args.size}" if args.size else ""
    return args.out or Path("runs") / f"{args.dataset}{size}-{args.algo}-{args.preset}-seed{args.seed}"


def precision_line(args, cfg) -> str:
    """What the run trains in and why (its first line): the CPU's choice for "auto", what a flag forced, or
    what the checkpoint it resumes started with."""
    if ALGOS[args.algo].batches != "windows":
        return "precision: fp32 (the MLP agents train in fp32 in every recipe)"
    return f"precision: {peek_precision(cfg.train, run_folder(args))['why']}"


def _train(args, ds=None, announce: bool = True):
    cfg = run_config(args)
    out = check_writable(run_folder(args), "--out", folder=True)  # before the V and c(s) fits, not after
    if announce:
        print(f"[train] {args.algo} on {args.dataset}; {precision_line(args, cfg)}", flush=True)
    if args.quick:
        print(f"--quick: {cfg.train.steps} updates, a demo: the agent is NOT trained to convergence (the "
              f"{args.preset} preset trains {preset(args.preset, args.algo).train.steps}; see README)")
    ds = load_dataset(args.dataset, size=args.size, seed=0) if ds is None else ds
    res = train_agent(ds, args.algo, cfg, seed=args.seed, out_dir=out, eval_every=args.eval_every,
                      eval_episodes=args.episodes)
    for p in res.curve:
        print(f"  update {p['step']:>7d}: normalised {p['normalized_mean']:6.1f} +- {p['normalized_std']:5.1f}"
              f"  ({p['cpu_seconds'] / 60:.1f} CPU-min)")
    print(f"trained {args.algo} for {res.steps} updates; checkpoint {res.checkpoint}")
    return res.checkpoint


def _evaluate(args, quiet: bool = False):
    if args.json:
        check_writable(args.json, "--json", folder=False)  # before the episodes, not after
    agent = load_agent(args.checkpoint)
    res = evaluate(agent, episodes=args.episodes, seed=args.seed, batched=not args.sequential)
    out = res.summary() | {"checkpoint": str(args.checkpoint), "seed": args.seed, "algo": agent.algo,
                           "env_id": agent.env_id} | agent.info
    if not quiet:
        print(json.dumps(out, indent=2))
    if args.json:
        atomic_write_json(args.json, out)
    return 0


def training_seconds_per_update(args, cfg) -> float | None:
    """Seconds one training update of ``args.algo`` takes on this machine, in the precision the run will
    train in (:func:`cgm_lite.experiments.train.peek_precision`): :data:`PROBE_UPDATES` updates timed on a
    batch of the data's shapes (about a second). None where the env's observation is not a flat vector
    (the mazes), whose sizes are known only once the data is loaded."""
    import gymnasium as gym
    env = gym.make(recipe(args.dataset, args.size, 0)["env_id"])
    space_o, space_a = env.observation_space, env.action_space
    env.close()
    if not isinstance(space_o, gym.spaces.Box) or len(space_o.shape) != 1:
        return None
    obs_dim, act_dim = int(space_o.shape[0]), int(space_a.shape[0])
    spec = ALGOS[args.algo]
    train_cfg = replace(cfg.train, bf16=peek_precision(cfg.train, run_folder(args))["bf16"])
    context = cfg.model.context if spec.batches == "windows" else 1
    batch = probe_batch(spec.batches, train_cfg.batch_size, context, obs_dim, act_dim)
    rng = torch.get_rng_state()
    model = build_model(args.algo, cfg, obs_dim, act_dim)
    torch.set_rng_state(rng)  # the run's own model is built from its seed later
    return seconds_per_update(model, batch, train_cfg, updates=PROBE_UPDATES)


def pipeline_stages(args, cfg, per_update: float | None = None) -> list[tuple[str, str | None, float]]:
    """The pipeline's stages for :class:`cgm_lite.utils.StagedProgress`: (name, the progress bar that does
    the work, estimated seconds). The training stage costs ``per_update`` seconds an update (timed here by
    :func:`training_seconds_per_update`; :data:`SECONDS_PER_UPDATE` where None), the others
    :data:`SECONDS_PER`. CGM and ACT have the advantage stage."""
    n = sum(k for _, k in recipe(args.dataset, args.size, 0)["segments"])  # transitions
    cached = cache_path(args.dataset, args.size, 0).exists()
    updates = cfg.train.steps
    if per_update is None:  # an algo without a cost here is estimated like the dearest until its rate shows
        per_update = SECONDS_PER_UPDATE.get("windows" if ALGOS[args.algo].batches == "windows" else args.algo,
                                            max(SECONDS_PER_UPDATE.values()))
    evals = updates // args.eval_every if args.eval_every else 0
    episode = args.episodes * 1000 * SECONDS_PER["episode step"]  # at most 1000 steps an episode
    stages = [("dataset", "generating", 0.0 if cached else n * SECONDS_PER["transition generated"])]
    if ALGOS[args.algo].conditioning == "advantage":
        stages += [("V", "fit V", cfg.value.steps * SECONDS_PER["V update"]),
                   ("relabel", None, n * SECONDS_PER["transition relabelled"]),
                   ("c(s)", "fit c(s)", cfg.predictor.steps * SECONDS_PER["c(s) update"])]
    return stages + [("training", "training", updates * per_update + evals * episode),
                     ("evaluation", None, episode), ("report", None, 1.0)]


def _pipeline(args):
    """dataset -> (V, relabel, c(s)) -> training -> evaluation -> summary.json, report.md, curve.png.

    One progress display over the stages with the time left over all of them (a redrawn line on a
    terminal, a line every 5% in a log). A rerun in the same folder resumes: finished stages are not redone
    (the dataset is cached, the advantage stage is kept in the run folder, training continues its
    checkpoint)."""
    t0 = time.time()
    cfg = run_config(args)  # a bad setting fails before any work
    check_writable(run_folder(args), "--out", folder=True)
    print(f"[pipeline] {args.algo} on {args.dataset}; {precision_line(args, cfg)}", flush=True)
    per_update = training_seconds_per_update(args, cfg)
    plan = pipeline_stages(args, cfg, per_update)
    timed = f" ({per_update * 1000:.0f} ms an update, timed here)" if per_update is not None else ""
    print(f"[pipeline] stages: " + " -> ".join(s[0] for s in plan) + timed, flush=True)
    with StagedProgress(plan, measured=("training",) if per_update is not None else ()) as display:
        display.start("dataset")
        ds = load_dataset(args.dataset, size=args.size, seed=0)
        ckpt = _train(args, ds, announce=False)
        display.start("evaluation")
        out = Path(ckpt).parent
        _evaluate(argparse.Namespace(checkpoint=ckpt, episodes=args.episodes, seed=EVAL_SEED, sequential=False,
                                     json=out / "evaluation.json"), quiet=True)
        display.start("report")
        stages = [{"stage": name, "seconds": round(display.actual[name], 1)} for name in display.names[:-1]]
        summary = write_report(out, args, stages, time.time() - t0)
    sc = summary["score"]
    print(f"[pipeline] {args.algo} on {args.dataset}: normalised {sc['normalized_mean']:.1f} +- "
          f"{sc['normalized_std']:.1f} over {sc['episodes']} episodes after {summary['updates']} updates, "
          f"{(time.time() - t0) / 60:.1f} min; report {out / 'report.md'}", flush=True)
    return 0


def write_report(out: Path, args, stages: list, seconds: float) -> dict:
    """summary.json, report.md and curve.png of a pipeline run folder."""
    import torch
    ev = json.loads((out / "evaluation.json").read_text())
    state = torch.load(out / "checkpoint.pt", map_location="cpu", weights_only=True)
    curve = state["curve"]
    ckpt = out / "checkpoint.pt"
    commands = {"evaluate": f"python -m cgm_lite evaluate --checkpoint {ckpt} --episodes 10",
                "resume or train longer": f"python -m cgm_lite pipeline --dataset {args.dataset} --algo {args.algo} "
                                          f"--out {out} --steps N",
                "video / 3-D view": "notebook 07 (load_agent, render.render_states, meshcat_view.export_html) "
                                    f"with load_agent('{ckpt}')"}
    summary = {"dataset": args.dataset, "algo": args.algo, "preset": args.preset, "seed": args.seed,
               "updates": state["step"], "score": {k: ev[k] for k in ("normalized_mean", "normalized_std",
                                                                     "return_mean", "length_mean", "episodes")},
               "score_rule": "the final agent (last iteration), 10 episodes from reset seed 100",
               "curve": curve, "training_seconds": round(state["clock"]["seconds"], 1),
               "training_cpu_seconds": round(state["clock"]["cpu_seconds"], 1),
               "pipeline_seconds_this_call": round(seconds, 1), "stages": stages,
               "quick": bool(getattr(args, "quick", False)), "commands": commands}
    atomic_write_json(out / "summary.json", summary)
    if curve:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.errorbar([p["step"] for p in curve], [p["normalized_mean"] for p in curve],
                    yerr=[p["normalized_std"] for p in curve], marker="o", capsize=3)
        ax.set(xlabel="updates", ylabel="normalised score", title=f"{args.algo} on {args.dataset}")
        fig.tight_layout()
        fig.savefig(out / "curve.png", dpi=100)
        plt.close(fig)
    s = summary["score"]
    lines = [f"# {args.algo} on {args.dataset} ({args.preset} preset, seed {args.seed})", "",
             f"- normalised score: **{s['normalized_mean']:.1f} +- {s['normalized_std']:.1f}** over {s['episodes']} "
             f"episodes (episode length {s['length_mean']:.0f}), after {state['step']} updates",
             f"- training: {summary['training_seconds'] / 60:.1f} min ({summary['training_cpu_seconds'] / 60:.1f} "
             f"CPU-min, evaluations excluded); this call of the pipeline: {seconds / 60:.1f} min",
             "- stages of this call: " + ", ".join(f"{st['stage']} {st['seconds']:.0f} s" for st in stages)]
    if summary["quick"]:
        lines.append("- **--quick**: a demo length; the agent is not trained to convergence")
    if curve:
        lines += ["", "Learning curve (`curve.png`):", "", "| updates | normalised |", "|---|---|"]
        lines += [f"| {p['step']} | {p['normalized_mean']:.1f} +- {p['normalized_std']:.1f} |" for p in curve]
    lines += ["", "Next:", ""] + [f"- {k}: `{v}`" for k, v in commands.items()]
    atomic_write_bytes(out / "report.md", ("\n".join(lines) + "\n").encode())
    print(f"summary: {out / 'summary.json'}; report: {out / 'report.md'}"
          + (f"; curve: {out / 'curve.png'}" if curve else ""))
    return summary
