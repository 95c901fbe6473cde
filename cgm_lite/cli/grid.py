"""``python -m cgm_lite grid SPEC`` and ``python -m cgm_lite results SPEC`` (see cgm_lite/experiments/grid.py)."""
from __future__ import annotations

from pathlib import Path

from cgm_lite.experiments.grid import CACHE_ROOT, RESULTS_ROOT, aggregate, load_spec, parse_only, run_grid, select


def add_arguments(command: str, parser) -> None:
    parser.add_argument("spec", type=Path, help="a grid spec (TOML), e.g. experiments/tiny.toml")
    parser.add_argument("--results", type=Path, default=RESULTS_ROOT,
                        help="results root; the grid's folder is <results>/<spec name>/")
    if command == "grid":
        parser.add_argument("--address", default=None,
                            help="HOST:PORT of a running Ray cluster (default: a local one on 127.0.0.1)")
        parser.add_argument("--max-concurrent", type=int, default=None,
                            help="trials at once on the local Ray (default: one per core)")
        parser.add_argument("--cache", type=Path, default=CACHE_ROOT, help="where the trials' checkpoints go")
        parser.add_argument("--only", action="append", metavar="KEY=V1,V2",
                            help="run only part of the grid, e.g. --only dataset=walker2d-medium-replay "
                                 "--only algo=cgm,dt (keys: dataset, algo, variant, seed); repeatable")
        parser.set_defaults(func=_grid)
    else:
        parser.set_defaults(func=_results)


def _grid(args) -> int:
    spec = load_spec(args.spec)
    only = parse_only(args.only)
    select(spec, only)  # a bad --only is refused before Ray starts
    out = run_grid(spec, args.results, args.cache, address=args.address, max_concurrent=args.max_concurrent,
                   only=only)
    print(aggregate(spec, args.results)[0])
    if out["failed"]:
        print(f"[grid] {len(out['failed'])} trial(s) failed: {', '.join(out['failed'])}")
        return 1
    return 0


def _results(args) -> int:
    spec = load_spec(args.spec)
    text, rows = aggregate(spec, args.results)
    print(text)
    folder = Path(args.results) / spec.name
    if not any(r["n"] for r in rows):
        print(f"no results yet in {folder} (run: python -m cgm_lite grid {args.spec})")
    else:
        print(f"written: {folder / 'table.md'}, {folder / 'table.csv'}")
    return 0
