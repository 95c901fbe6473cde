"""``python -m cgm_lite grid SPEC`` and ``python -m cgm_lite results SPEC`` (see cgm_lite/experiments/grid.py)."""
from __future__ import annotations

from pathlib import Path

from cgm_lite.experiments.grid import (CACHE_ROOT, PARKED_ROOT, RESULTS_ROOT, aggregate, load_spec, park,
                                      parse_only, run_grid, select)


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
        parser.add_argument("--parked", type=Path, default=PARKED_ROOT,
                            help="where cut-off trials are parked to move between machines (committed)")
        parser.add_argument("--park", action="store_true",
                            help="run nothing: copy the cut-off trials' checkpoints from the cache to "
                                 "<parked>/<spec name>/ (commit it; a grid on a fresh clone continues them)")
        parser.set_defaults(func=_grid)
    else:
        parser.set_defaults(func=_results)


def _grid(args) -> int:
    spec = load_spec(args.spec)
    if args.park:
        if args.only or args.address:
            raise SystemExit("--park copies every cut-off trial of the spec from this machine's cache: "
                             "it takes no --only or --address")
        out = park(spec, args.results, args.cache, args.parked)
        for tid, step in out["parked"].items():
            print(f"[grid] parked {tid} at step {step}")
        for tid in out["removed"]:
            print(f"[grid] removed the parked copy of {tid} (finished)")
        print(f"[grid] {len(out['parked'])} trial(s) parked in {Path(args.parked) / spec.name} "
              f"({out['bytes'] / 1e6:.1f} MB): commit that folder to continue them on another machine")
        return 0
    only = parse_only(args.only)
    select(spec, only)  # a bad --only is refused before Ray starts
    out = run_grid(spec, args.results, args.cache, address=args.address, max_concurrent=args.max_concurrent,
                   only=only, parked_root=args.parked)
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
