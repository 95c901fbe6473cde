"""``python -m cgm_lite train | evaluate | pipeline`` (see README for examples).

Every setting of a run is a flag built from :mod:`cgm_lite.config` (``--train.steps``, ``--value.sigma``,
``--gae.lam`` ...; ``train --help`` lists them with their meaning); ``--preset`` picks the starting
values and the flags a user gives change them. ``--steps``, ``--lam`` and ``--bf16`` are short names
for ``--train.steps``, ``--gae.lam`` and ``--train.bf16``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from cgm_lite.agents.registry import ALGOS
from cgm_lite.cli.flags import add_config_flags, config_changes
from cgm_lite.config import DEFAULT_PRESET, PRESETS, QUICK_STEPS, preset
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import EVAL_EPISODES, EVAL_SEED, load_agent, train_agent
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.utils import atomic_write_json

ALIASES = {"--steps": "train.steps", "--lam": "gae.lam", "--bf16": "train.bf16"}


def add_run_args(p, algo_default: str | None = None) -> None:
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
    p.add_argument("--eval-every", type=int, default=0,
                   help="evaluate every N updates for a learning curve in the checkpoint (0: none)")
    p.add_argument("--episodes", type=int, default=EVAL_EPISODES, help="episodes of each evaluation")
    add_config_flags(p, ALIASES)
    p.add_argument("--quick", action="store_true",
                   help=f"a demo of a few minutes: {QUICK_STEPS} updates unless --steps says otherwise (the "
                        "agent is not trained to convergence)")
    p.add_argument("--fp32", dest="train.bf16", action="store_false", default=argparse.SUPPRESS,
                   help="train in fp32 (the sequence models default to bf16 autocast); = --no-bf16")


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
        add_run_args(parser, algo_default="cgm")
        parser.set_defaults(func=_pipeline)


def _train_command(args) -> int:
    _train(args)
    return 0


def _train(args):
    changes = config_changes(args)
    if args.quick and "steps" not in changes.get("train", {}):
        changes.setdefault("train", {})["steps"] = QUICK_STEPS
    cfg = preset(args.preset, args.algo).override(changes)
    if args.quick:
        print(f"--quick: {cfg.train.steps} updates, a demo: the agent is NOT trained to convergence (the "
              f"{args.preset} preset trains {preset(args.preset, args.algo).train.steps}; see README)")
    if args.eval_every < 0:
        raise ValueError(f"--eval-every must be >= 0 (0: no learning curve), got {args.eval_every}")
    ds = load_dataset(args.dataset, size=args.size, seed=0)
    size = f"-{args.size}" if args.size else ""
    out = args.out or Path("runs") / f"{args.dataset}{size}-{args.algo}-{args.preset}-seed{args.seed}"
    res = train_agent(ds, args.algo, cfg, seed=args.seed, out_dir=out, eval_every=args.eval_every,
                      eval_episodes=args.episodes)
    for p in res.curve:
        print(f"  update {p['step']:>7d}: normalised {p['normalized_mean']:6.1f} +- {p['normalized_std']:5.1f}"
              f"  ({p['cpu_seconds'] / 60:.1f} CPU-min)")
    print(f"trained {args.algo} for {res.steps} updates; checkpoint {res.checkpoint}")
    return res.checkpoint


def _evaluate(args):
    agent = load_agent(args.checkpoint)
    res = evaluate(agent, episodes=args.episodes, seed=args.seed, batched=not args.sequential)
    out = res.summary() | {"checkpoint": str(args.checkpoint), "seed": args.seed, "algo": agent.algo,
                           "env_id": agent.env_id} | agent.info
    print(json.dumps(out, indent=2))
    if args.json:
        atomic_write_json(args.json, out)
    return 0


def _pipeline(args):
    ckpt = _train(args)
    return _evaluate(argparse.Namespace(checkpoint=ckpt, episodes=args.episodes, seed=EVAL_SEED, sequential=False,
                                        json=Path(ckpt).parent / "evaluation.json"))
