"""Learning curves over seeds, drawn the way the paper's Fig. 6 / 7 draw them: the mean and a band of one
standard deviation (from :func:`cgm_lite.experiments.results.curve_stats`)."""
from __future__ import annotations

import matplotlib.pyplot as plt

from cgm_lite.utils import check_arg


def plot_curves(ax, curves: dict[str, dict | None], title: str = "", ylabel: str = "normalised score",
                styles: dict[str, dict] | None = None) -> None:
    """One line per label with its band; a label whose curve is ``None`` (no finished seed) is skipped.
    ``styles``: matplotlib line settings per label (e.g. {"dt": {"color": "C1", "ls": "--"}}), so that a
    label keeps its look across panels and lines lying on each other stay apart."""
    for label, c in curves.items():
        if c is None:
            continue
        style = {"marker": "o", "ms": 3} | (styles or {}).get(label, {})
        line, = ax.plot(c["steps"], c["mean"], label=f"{label} ({c['n']} seed{'s' * (c['n'] > 1)})", **style)
        ax.fill_between(c["steps"], c["mean"] - c["std"], c["mean"] + c["std"], color=line.get_color(), alpha=0.2)
    ax.set(xlabel="updates", ylabel=ylabel, title=title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def panel_axes(n: int, cols: int = 3, size: tuple[float, float] = (4.2, 3.4)):
    """A figure of ``n`` panels, ``cols`` a row at most (fewer when ``n`` is smaller), each ``size`` inches:
    (fig, the ``n`` axes in reading order); the grid's unused axes are switched off. ``n`` 0 gives one empty
    panel, switched off, so that a notebook with nothing to draw yet still runs."""
    check_arg("n", n, integer=True, lo=0, what="how many panels")
    cols = min(cols, max(n, 1))
    rows = (n + cols - 1) // cols or 1
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), squeeze=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return fig, list(axes.flat)[:n]
