"""fp32 against bf16 autocast on this machine: the time of one lesson-size training update of each sequence
model (CGM, CGM No-AE, DT, ACT-style), the bf16 / fp32 ratio, and the precision the "auto" rule
(``cgm_lite.utils.choose_bf16``) picks here. On a CPU with bf16 units the ratio is below 1 and "auto" takes
bf16; on one without, bf16 is emulated, the ratio is several times 1, and "auto" takes fp32.

Updates are the training loop's ``update_step`` on a synthetic batch of Hopper's sizes (as
bench_updates.py); the two precisions take turns every round, in rotating order, so background load hits
them alike. Writes benchmarks/results/precision.json (the machine, with its bf16 units, is recorded in it).

    .venv/bin/python benchmarks/bench_precision.py          # one thread, ~2 minutes without bf16 units
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_updates import make_update, time_round_robin  # noqa: E402

from cgm_lite.utils import choose_bf16, cpu_description, write_result  # noqa: E402

OUT = Path(__file__).parent / "results" / "precision.json"
SEQUENCE_MODELS = ("cgm", "cgm-noae", "dt", "act")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--updates", type=int, default=30)
    ap.add_argument("--algos", nargs="*", default=list(SEQUENCE_MODELS), choices=SEQUENCE_MODELS)
    ap.add_argument("--size", default="lesson", choices=("lesson", "paper"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cpu = cpu_description()
    auto_bf16, why = choose_bf16("auto", cpu)
    rows = []
    for algo in args.algos:
        made = {name: make_update(algo, args.size, name == "bf16")[2] for name in ("fp32", "bf16")}
        times = time_round_robin(made, args.warmup, args.updates)
        ms = {name: statistics.median(t) for name, t in times.items()}
        row = {"algo": algo, "size": args.size, "ms_fp32": round(ms["fp32"], 2), "ms_bf16": round(ms["bf16"], 2),
               "bf16_over_fp32": round(ms["bf16"] / ms["fp32"], 2)}
        rows.append(row)
        print(f"{algo:9s} fp32 {row['ms_fp32']:7.1f} ms  bf16 {row['ms_bf16']:7.1f} ms  bf16/fp32 "
              f"{row['bf16_over_fp32']:.2f}", flush=True)
    ratio = statistics.median(r["bf16_over_fp32"] for r in rows)
    faster = "bf16" if ratio < 1 else "fp32"
    print(f"auto picks {'bf16' if auto_bf16 else 'fp32'} here ({why}); the faster one measured: {faster}")
    write_result(args.out, {
        "what": "ms per training update (median) of the sequence models in fp32 and under bf16 autocast, "
                "and the ratio bf16 / fp32",
        "method": "update_step with the recipe's settings on a synthetic Hopper-sized batch; the two precisions "
                  "take turns every round, in rotating order",
        "warmup": args.warmup, "updates": args.updates, "cpu": cpu, "results": rows,
        "bf16_over_fp32_median": round(ratio, 2), "faster_here": faster,
        "auto_picks": "bf16" if auto_bf16 else "fp32", "auto_why": why,
        "auto_is_the_faster": (faster == "bf16") == auto_bf16})


if __name__ == "__main__":
    main()
