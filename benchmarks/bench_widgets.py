"""Time a slider move of each explorer (lambda, sigma, sigma2) on the data of notebooks 02-03.

What a move costs in the kernel: the explorer recomputes its view (GAE over the dataset, the expectile,
Eq. 7 per bin), updates the artists of its one figure and renders it to the PNG of the Image widget
(``cgm_lite.view.widgets._Explorer.redraw``). The "before" column is the plain path: a new
matplotlib figure per move (``draw``: subplots, plot, tight_layout) rendered to PNG, as
``interactive_output`` displayed it. The browser's own work (showing a ~60 KB PNG) is not in either.
Target: <= 150 ms median per move. Writes benchmarks/results/widgets.json.

    .venv/bin/python benchmarks/bench_widgets.py [--moves 20]
"""
from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from cgm_lite.config import preset  # noqa: E402
from cgm_lite.data import load_dataset  # noqa: E402
from cgm_lite.utils import write_result  # noqa: E402
from cgm_lite.view import widgets  # noqa: E402

OUT = Path(__file__).parent / "results" / "widgets.json"


def time_moves(explorer, slider: str, values, old: bool) -> list[float]:
    """ms per move: set the slider (the live redraw), or draw a new figure and render it (before)."""
    times = []
    for x in values:
        t0 = time.perf_counter()
        if old:
            fig = explorer.draw(**{slider: x})
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=explorer.dpi)
            plt.close(fig)
        else:
            explorer.sliders[slider].value = x
        times.append(1e3 * (time.perf_counter() - t0))
    return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=20)
    ap.add_argument("--size", type=int, default=30_000, help="transitions (notebooks 02-03 use 30,000)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    ds = load_dataset("hopper-medium-replay", size=args.size, progress=False)
    cfg = preset("lesson")
    data = widgets.explorer_data(ds, cfg)
    moves = {"lam": np.linspace(0.05, 1, args.moves), "sigma": np.linspace(0.1, 0.95, args.moves),
             "sigma2": np.linspace(0.5, 0.99, args.moves)}
    cases = {name: (lambda i=i: widgets.explorers(data, cfg)[i], slider, moves[slider])
             for i, (name, slider) in enumerate((("lambda", "lam"), ("sigma", "sigma"), ("sigma2", "sigma2")))}
    rows = []
    for name, (make, slider, values) in cases.items():
        ex = make()
        ex.widget  # the live figure, drawn once
        new = time_moves(ex, slider, values, old=False)
        old = time_moves(make(), slider, values, old=True)
        rows.append({"explorer": name, "slider": slider, "moves": len(values),
                     "median_ms": round(statistics.median(new), 1), "max_ms": round(max(new), 1),
                     "before_median_ms": round(statistics.median(old), 1),
                     "png_kb": round(len(ex._image.value) / 1024, 1)})
        print(f"{name:7s} move: {rows[-1]['median_ms']:6.1f} ms median (max {rows[-1]['max_ms']:.1f}); "
              f"a new figure per move: {rows[-1]['before_median_ms']:.1f} ms", flush=True)
    write_result(args.out, {"what": "ms per slider move in the kernel (recompute + in-place update + PNG render)",
                            "dataset": f"hopper-medium-replay, {len(ds)} transitions", "target_ms": 150,
                            "results": rows})


if __name__ == "__main__":
    main()
