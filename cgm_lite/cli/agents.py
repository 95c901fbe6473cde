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
from cgm_lite.config import PRESETS, preset
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import load_agent, train_agent
from cgm_lite.experiments.rollout import evaluate
from cgm_lite.utils import atomic_write_json

ALIASES = {"--steps": "train.steps", "--lam": "gae.lam", "--bf16": "train.bf16"}


def register(sub) -> None:
    def add_run_args(p, algo_default=None):
        p.add_argument("--dataset", required=True, help="e.g. hopper-medium-replay (see `datasets list`)")
        p.add_argument("--algo", default=algo_default, required=algo_default is None, choices=list(ALGOS),
                       help="; ".join(f"{k}: {v.description}" for k, v in ALGOS.items()))
        p.add_argument("--size", type=int, default=None, help="dataset transitions (default: the level's)")
        p.add_argument("--preset", default="lesson", choices=sorted(PRESETS),
                       help="lesson (minutes) or paper (days here): the starting values of every setting")
        p.add_argument("--seed", type=int, default=0, help="seeds the fits, the model and the batches")
        p.add_argument("--out", type=Path, default=None,
                       help="run folder (default runs/<dataset>-<algo>-<preset>-seed<seed>)")
        add_config_flags(p, ALIASES)

    t = sub.add_parser("train", help="train one agent; re-run the same command to resume")
    add_run_args(t)
    t.set_defaults(func=lambda a: _train(a) and 0)

    e = sub.add_parser("evaluate", help="run a checkpoint in MuJoCo: raw and D4RL-normalised returns")
    e.add_argument("--checkpoint", type=Path, required=True)
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--seed", type=int, default=100)
    e.add_argument("--sequential", action="store_true", help="one episode at a time (slower)")
    e.add_argument("--json", type=Path, default=None, help="also write the result here")
    e.set_defaults(func=_evaluate)

    p = sub.add_parser("pipeline", help="value fit -> relabel -> predictor -> train CGM -> evaluate")
    add_run_args(p, algo_default="cgm")
    p.add_argument("--episodes", type=int, default=10)
    p.set_defaults(func=_pipeline)


def _train(args):
    cfg = preset(args.preset).override(config_changes(args))
    ds = load_dataset(args.dataset, size=args.size, seed=0)
    out = args.out or Path("runs") / f"{args.dataset}-{args.algo}-{args.preset}-seed{args.seed}"
    res = train_agent(ds, args.algo, cfg, seed=args.seed, out_dir=out)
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
    return _evaluate(argparse.Namespace(checkpoint=ckpt, episodes=args.episodes, seed=100, sequential=False,
                                        json=Path(ckpt).parent / "evaluation.json"))
