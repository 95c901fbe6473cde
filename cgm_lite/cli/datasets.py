"""``python -m cgm_lite datasets list | info NAME | make NAME``."""
from __future__ import annotations

import json

from cgm_lite.data import regenerated as data


def add_arguments(command: str, p) -> None:
    dsub = p.add_subparsers(dest="action", metavar="ACTION")
    dsub.required = True
    dsub.add_parser("list", help="every dataset name, and whether it is cached").set_defaults(func=_list)
    for action, fn, text in (("info", _info, "summary of a dataset (generates it if needed)"),
                             ("make", _make, "generate a dataset into the cache")):
        q = dsub.add_parser(action, help=text)
        q.add_argument("name")
        q.add_argument("--size", type=int, default=None, help="transitions (default 200k, at most 1M)")
        q.add_argument("--seed", type=int, default=0)
        q.add_argument("--cache-dir", default=None)
        q.set_defaults(func=fn)


def _list(args) -> int:
    for name in data.NAMES:
        try:
            cached = data.cache_path(name).exists()
            state = "cached" if cached else "not generated yet"
        except FileNotFoundError:
            state = "no behaviour policies yet"
        print(f"{name:<28} {state}")
    return 0


def _info(args) -> int:
    ds = data.load_dataset(args.name, size=args.size, seed=args.seed, cache_dir=args.cache_dir)
    print(json.dumps(ds.summary() | {"recipe": ds.meta.get("segments")}, indent=2))
    return 0


def _make(args) -> int:
    ds = data.load_dataset(args.name, size=args.size, seed=args.seed, cache_dir=args.cache_dir)
    path = data.cache_path(args.name, args.size, args.seed, args.cache_dir)
    print(f"{args.name}: {len(ds)} transitions, {ds.summary()['episodes']} episodes -> {path}")
    return 0
