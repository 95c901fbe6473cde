"""What one recipe gives on this kind of processor: each dataset's episodes, return and array hash.

    python scripts/dataset_arrays.py [NAME ...]     (default: the nine datasets of experiments/table3.toml)

A regenerated dataset is a recipe (behaviour-policy snapshots, seed, size: its fingerprint), and the same
recipe gives the same arrays on the same kind of machine. On another kind of processor the arrays can
differ: the behaviour policy's float32 matmuls and tanh take other SIMD code paths there, and the MuJoCo
rollouts turn last-bit differences into other episodes. This script records, under this machine's CPU
(``cgm_lite.utils.machine_kind``: the model and the SIMD flags that pick the numeric code paths), each
dataset's summary and ``dataset_arrays_hash`` in
``data/results/dataset_arrays.json`` (other CPUs' entries are kept), and prints them beside the committed
cards of ``data/datasets.json`` (made in the project's first sessions, on CPUs with AMX units).
Takes each dataset from the cache (generating it on first use, ~45 s per 200k transitions); ``--fresh``
generates every one anew in a temporary folder, so that no cache copied from another machine is recorded.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from anywhere: the repository's cgm_lite
from cgm_lite.data.regenerated import load_dataset  # noqa: E402
from cgm_lite.experiments.grid import load_spec  # noqa: E402
from cgm_lite.experiments.pipeline import dataset_arrays_hash  # noqa: E402
from cgm_lite.utils import atomic_write_json, machine_kind  # noqa: E402

OUT = ROOT / "data" / "results" / "dataset_arrays.json"
CARDS = ROOT / "data" / "datasets.json"
KEYS = ("transitions", "episodes", "terminals", "return_mean", "normalized_mean")


def record(name: str, cache_dir=None) -> dict:
    """The summary of ``name`` (default size, seed 0) as this machine loads it from ``cache_dir`` (default: the
    cache) or generates it, and its array hash."""
    t = time.time()
    ds = load_dataset(name, cache_dir=cache_dir, progress=False)
    s = ds.summary()
    return {k: s[k] for k in KEYS} | {"fingerprint": ds.meta["fingerprint"], "arrays": dataset_arrays_hash(ds),
                                      "fresh": cache_dir is not None,
                                      "seconds_to_load_or_generate": round(time.time() - t, 1)}


def comparison_markdown(store: dict, cards: dict) -> str:
    """One row per dataset and CPU: episodes and normalised return of the data, beside the card's."""
    lines = ["| dataset | CPU | episodes | falls (terminals) | normalised return of its episodes | arrays |",
             "|---|---|---|---|---|---|"]
    names = sorted({n for recs in store.values() for n in recs})
    for n in names:
        c = cards.get(n)
        if c is not None:
            lines.append(f"| {n} | the card (`data/datasets.json`) | {c['episodes']} | {c['terminals']} | "
                         f"{c['normalized_mean']:.1f} | not recorded |")
        for cpu, recs in sorted(store.items()):
            if n in recs:
                r = recs[n]
                same = "" if c is None or c["fingerprint"] == r["fingerprint"] else " (another recipe than the card)"
                lines.append(f"| {n} | {cpu}{same} | {r['episodes']} | {r['terminals']} | "
                             f"{r['normalized_mean']:.1f} | `{r['arrays']}` |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="dataset names (default: the datasets of experiments/table3.toml)")
    ap.add_argument("--fresh", action="store_true", help="generate each dataset anew (not from the cache)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    names = args.names or list(load_spec(ROOT / "experiments" / "table3.toml").datasets)
    store = json.loads(args.out.read_text()) if args.out.exists() else {}
    cpu = machine_kind()
    for name in names:  # a bad name is refused by load_dataset with the list of known ones
        with tempfile.TemporaryDirectory(prefix="dataset-arrays-") as tmp:
            store.setdefault(cpu, {})[name] = record(name, tmp if args.fresh else None)
        atomic_write_json(args.out, store)
        print(f"{name}: {store[cpu][name]}", flush=True)
    print(comparison_markdown(store, json.loads(CARDS.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
