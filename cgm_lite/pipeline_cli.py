"""``python -m cgm_lite train | evaluate | pipeline`` (see README for examples)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub) -> None:
    from cgm_lite.rollout import ALGOS
    from cgm_lite.train import TRAIN_PRESETS
    common = dict(choices=sorted(TRAIN_PRESETS))

    def add_train_args(p, algo_default=None):
        p.add_argument("--dataset", required=True, help="e.g. hopper-medium-replay (see `datasets list`)")
        p.add_argument("--size", type=int, default=None, help="dataset transitions (default: the level's)")
        p.add_argument("--preset", default="lesson", **common, help="lesson (minutes) or paper (days here)")
        p.add_argument("--steps", type=int, default=None, help="training updates (default: the preset's)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--lam", type=float, default=0.0, help="GAE lambda (CGM only; ACT's MuJoCo value 0)")
        p.add_argument("--bf16", action="store_true", help="bf16 autocast (faster on this CPU)")
        p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<dataset>-<algo>)")

    t = sub.add_parser("train", help="train one agent; re-run the same command to resume")
    add_train_args(t)
    t.add_argument("--algo", required=True, choices=ALGOS)
    t.set_defaults(func=lambda a: _train(a) and 0)

    e = sub.add_parser("evaluate", help="run a checkpoint in MuJoCo: raw and D4RL-normalised returns")
    e.add_argument("--checkpoint", type=Path, required=True)
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--seed", type=int, default=100)
    e.add_argument("--sequential", action="store_true", help="one episode at a time (slower)")
    e.add_argument("--json", type=Path, default=None, help="also write the result here")
    e.set_defaults(func=_evaluate)

    p = sub.add_parser("pipeline", help="value fit -> relabel -> predictor -> train CGM -> evaluate")
    add_train_args(p)
    p.add_argument("--algo", default="cgm", choices=ALGOS)
    p.add_argument("--episodes", type=int, default=10)
    p.set_defaults(func=_pipeline)


def _train(args):
    from cgm_lite.data import load_dataset
    from cgm_lite.pipeline import AdvantageSettings, train_agent
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be a positive integer, got {args.steps}")
    if not 0.0 <= args.lam <= 1.0:
        raise ValueError(f"--lam must be in [0, 1], got {args.lam}")
    ds = load_dataset(args.dataset, size=args.size, seed=0)
    out = args.out or Path("runs") / f"{args.dataset}-{args.algo}-{args.preset}-seed{args.seed}"
    res = train_agent(ds, args.algo, args.preset, steps=args.steps, seed=args.seed, out_dir=out,
                      settings=AdvantageSettings(lam=args.lam), bf16=args.bf16)
    print(f"trained {args.algo} for {res.steps} updates; checkpoint {res.checkpoint}")
    return res.checkpoint


def _evaluate(args):
    from cgm_lite.pipeline import load_agent
    from cgm_lite.rollout import evaluate
    from cgm_lite.utils import atomic_write_json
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
