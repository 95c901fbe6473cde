"""Issue #17: training updates per CPU-second of the sequence models, the path before the change
("old") beside today's ("new"), in one run, with the achieved GFLOP/s against a measured matmul peak.

    old  fp32, ``nn.functional.dropout`` (one random draw per element), AdamW's per-tensor loop:
         the training path of commit fa42dd0
    new  what ``train`` does now: the sequence models' recipe (bf16 autocast where ``TrainConfig.bf16``),
         :class:`cgm_lite.layers.Dropout` with cheap masks, fused AdamW

Both run the loop's own ``update_step`` on the same synthetic Hopper-sized windows as
benchmarks/bench_updates.py, taking turns every round (rotating order) so background load hits them
alike. The FLOPs of one update (forward + backward, counted by ``torch.utils.flop_counter``) over the
median time give GFLOP/s; the peak is the best of a few 1024^3 fp32 and bf16 matrix products on one
thread. Writes benchmarks/results/throughput.json.

    .venv/bin/python benchmarks/bench_throughput.py            # one thread, lesson and paper sizes
    .venv/bin/python benchmarks/bench_throughput.py --trials   # + trials/hour on 2 cores (both idle!)
    .venv/bin/python benchmarks/bench_throughput.py --floor    # how far the lesson update can go, see floor()
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from cgm_lite.agents.registry import build_model, probe_batch
from cgm_lite.config import preset
from cgm_lite.experiments.train import make_optimizer, update_step
from cgm_lite.layers import use_fast_dropout
from cgm_lite.utils import cpu_description, has_bf16_units, set_seed, write_result

sys.path.insert(0, str(Path(__file__).parent))
from bench_updates import ACT, OBS, time_round_robin  # noqa: E402

OUT = Path(__file__).parent / "results" / "throughput.json"
FLOOR_OUT = Path(__file__).parent / "results" / "throughput_floor.json"
MATMUL_OPS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm", "aten::mkldnn_convolution",
              "aten::convolution_backward", "aten::_scaled_dot_product_flash_attention_for_cpu",
              "aten::_scaled_dot_product_flash_attention_for_cpu_backward")
ALGOS = ("cgm", "cgm-noae", "dt", "act")


def make(algo: str, size: str, path: str, train: dict | None = None):
    """(model, update closure, cfg) of ``algo`` at ``size`` on the ``old`` or the ``new`` path;
    ``train``: overrides of the training config (e.g. {"batch_size": 2})."""
    cfg = preset(size, algo).override({"train": train or {}})
    if path == "old":
        cfg = cfg.override({"train": {"bf16": False}})
    set_seed(0)
    model = build_model(algo, cfg, OBS, ACT).train()
    opt, sched = make_optimizer(model, cfg.train)
    if path == "old":
        use_fast_dropout(model, False)
        opt = torch.optim.AdamW(model.parameters(), lr=cfg.train.lr, betas=cfg.train.betas,
                                weight_decay=cfg.train.weight_decay)  # the per-tensor loop (fused=False)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    batch = probe_batch("windows", cfg.train.batch_size, cfg.model.context, OBS, ACT)
    return model, (lambda: update_step(model, batch, opt, sched, cfg.train)), cfg


def update_flops(algo: str, size: str) -> int:
    """Floating-point operations of one forward + backward (matrix products and attention)."""
    model, _, cfg = make(algo, size, "old")
    batch = probe_batch("windows", cfg.train.batch_size, cfg.model.context, OBS, ACT)
    with FlopCounterMode(display=False) as counter:
        model.loss(batch).backward()
    return counter.get_total_flops()


def matmul_peak(dtype: torch.dtype, n: int = 1024, reps: int = 5) -> float:
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2 * n ** 3 / best / 1e9


def trials_per_hour(algo: str, updates: int) -> dict:
    """Updates per wall-second of (a) one process with 2 threads, (b) two 1-thread processes at once."""
    code = (f"import sys, time, torch; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import bench_throughput as b; torch.set_num_threads(int(sys.argv[1])); "
            f"_, up, _ = b.make({algo!r}, 'lesson', 'new'); [up() for _ in range(5)]; t = time.perf_counter(); "
            f"[up() for _ in range({updates})]; print(time.perf_counter() - t)")

    def run(threads: int, procs: int) -> float:
        ps = [subprocess.Popen([sys.executable, "-c", code, str(threads)], stdout=subprocess.PIPE, text=True,
                               env={"OMP_NUM_THREADS": str(threads), "PATH": ""}) for _ in range(procs)]
        secs = [float(p.communicate()[0].split()[-1]) for p in ps]
        return procs * updates / max(secs)

    one_two_threads, two_one_thread = run(2, 1), run(1, 2)
    return {"algo": algo, "updates_per_s_1proc_2threads": round(one_two_threads, 2),
            "updates_per_s_2procs_1thread": round(two_one_thread, 2),
            "trials_per_hour_20k_updates": {"1 trial x 2 threads": round(one_two_threads * 3600 / 20000, 2),
                                            "2 trials x 1 thread": round(two_one_thread * 3600 / 20000, 2)}}


def floor(algo: str, warmup: int, updates: int, profiled: int = 5) -> dict:
    """How much of one lesson update is left if all element-wise work cost nothing.

    On the fastest path for this CPU (today's, with bf16 only where the CPU has bf16 units) it measures,
    taking turns with the old path: the update at the recipe's batch, and the same update at batch 2,
    whose time is the part that does not grow with the batch (one Python and dispatcher call per op, the
    optimiser over the same parameters). A profile of ``profiled`` updates at the recipe's batch gives the
    share of the matrix products (the ops of ``MATMUL_OPS``, self time). ``bound_speedup`` = today's time
    / (batch-2 time + matrix products' time): the speed-up an implementation with the same ops and
    infinitely fast element-wise kernels would reach (``bound_speedup_vs_old``: over the old path, which
    the issue's 2x counts from); more needs fewer ops (fused kernels), not faster ones."""
    from torch.profiler import profile
    bf16 = has_bf16_units(cpu_description())
    batch = preset("lesson", algo).train.batch_size
    old = make(algo, "lesson", "old")[1]
    full = make(algo, "lesson", "new", {"bf16": bf16})[1]
    tiny = make(algo, "lesson", "new", {"bf16": bf16, "batch_size": 2})[1]
    times = time_round_robin({"old": old, "full": full, "tiny": tiny}, warmup, updates)
    with profile() as prof:
        for _ in range(profiled):
            full()
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    matmul = sum(e.self_cpu_time_total for e in events if e.key in MATMUL_OPS)
    ms = {k: statistics.median(v) for k, v in times.items()}
    ms_matmul = ms["full"] * matmul / total
    return {"algo": algo, "bf16": bf16, "batch_size": batch, "ms_update_old": round(ms["old"], 2),
            "ms_update": round(ms["full"], 2), "ms_update_batch2": round(ms["tiny"], 2),
            "matmul_share": round(matmul / total, 3), "ms_matmul": round(ms_matmul, 2),
            "bound_speedup": round(ms["full"] / (ms["tiny"] + ms_matmul), 3),
            "bound_speedup_vs_old": round(ms["old"] / (ms["tiny"] + ms_matmul), 3)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--updates", type=int, default=40)
    ap.add_argument("--algos", nargs="*", default=list(ALGOS))
    ap.add_argument("--sizes", nargs="*", default=["lesson", "paper"])
    ap.add_argument("--trials", action="store_true", help="also measure trials/hour on 2 cores")
    ap.add_argument("--floor", action="store_true", help="only the lesson floor (floor()), to --out "
                    "(default benchmarks/results/throughput_floor.json)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.floor:
        rows = []
        for algo in args.algos:
            rows.append(floor(algo, args.warmup, args.updates))
            print(rows[-1], flush=True)
        write_result(args.out or FLOOR_OUT, {
            "what": "one lesson update on this CPU's fastest path: its time, the time at batch 2 (the part "
                    "that does not grow with the batch), the matrix products' share (profiler, self time), "
                    "and bound_speedup = time / (batch-2 time + matrix products); _vs_old: the old path's time over the same",
            "threads": args.threads, "warmup": args.warmup, "updates": args.updates, "results": rows})
        return
    peak = {"fp32": round(matmul_peak(torch.float32), 1), "bf16": round(matmul_peak(torch.bfloat16), 1)}
    print(f"matmul peak, {args.threads} thread(s): fp32 {peak['fp32']} GFLOP/s, bf16 {peak['bf16']} GFLOP/s")
    rows = []
    for size in args.sizes:
        made = {(a, p): make(a, size, p) for a in args.algos for p in ("old", "new")}
        times = time_round_robin({k: m[1] for k, m in made.items()}, args.warmup, args.updates)
        for algo in args.algos:
            flops = update_flops(algo, size)
            ms = {p: statistics.median(times[(algo, p)]) for p in ("old", "new")}
            row = {"algo": algo, "size": size, "new_bf16": made[(algo, "new")][2].train.bf16,
                   "ms_old": round(ms["old"], 2), "ms_new": round(ms["new"], 2),
                   "speedup": round(ms["old"] / ms["new"], 3), "gflop_per_update": round(flops / 1e9, 3),
                   "gflops_old": round(flops / ms["old"] / 1e6, 1), "gflops_new": round(flops / ms["new"] / 1e6, 1)}
            rows.append(row)
            print(f"{size:6s} {algo:9s} old {row['ms_old']:7.2f} ms  new {row['ms_new']:7.2f} ms  "
                  f"x{row['speedup']:.2f}   {row['gflop_per_update']:.2f} GFLOP/update: "
                  f"{row['gflops_old']:.0f} -> {row['gflops_new']:.0f} GFLOP/s", flush=True)
    trials = [trials_per_hour(a, 100) for a in ("cgm",)] if args.trials else []
    for t in trials:
        print("trials/hour on 2 cores:", t)
    write_result(args.out or OUT, {
        "what": "ms per training update, the path before issue #17 (old) and today's (new), one process",
        "old": "fp32, torch dropout (bernoulli per element), AdamW per-tensor loop",
        "new": "the recipe's dtype (bf16 autocast for the sequence models), cheap dropout masks, fused AdamW",
        "threads": args.threads, "warmup": args.warmup, "updates": args.updates, "matmul_peak_gflops": peak,
        "results": rows, "trials": trials})


if __name__ == "__main__":
    main()
