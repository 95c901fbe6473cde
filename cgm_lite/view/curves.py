"""Learning curves over seeds, drawn the way the paper's Fig. 6 / 7 draw them: the mean and a band of one
standard deviation (from :func:`cgm_lite.experiments.results.curve_stats`)."""
from __future__ import annotations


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
