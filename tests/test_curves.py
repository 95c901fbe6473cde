import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from cgm_lite.view.curves import panel_axes, plot_curves  # noqa: E402


def test_plot_curves_draws_mean_and_band_and_skips_missing():
    fig, ax = plt.subplots()
    c = {"steps": np.array([10, 20]), "mean": np.array([1.0, 3.0]), "std": np.array([0.5, 1.0]), "n": 2}
    plot_curves(ax, {"cgm": c, "dt": None}, title="t")
    assert len(ax.lines) == 1 and ax.lines[0].get_ydata().tolist() == [1.0, 3.0]
    band = ax.collections[0].get_paths()[0].vertices  # the polygon of mean -+ std
    assert band[:, 1].min() == 0.5 and band[:, 1].max() == 4.0
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["cgm (2 seeds)"]
    assert ax.get_ylabel() == "normalised score"
    plt.close(fig)
    fig, ax = plt.subplots()
    plot_curves(ax, {"cgm": dict(c, n=1)}, ylabel="success rate (%)", styles={"cgm": {"color": "red", "ls": "--"}})
    assert ax.get_ylabel() == "success rate (%)"
    assert ax.lines[0].get_color() == "red" and ax.lines[0].get_linestyle() == "--"
    assert ax.lines[0].get_marker() == "o"  # the default marker stays unless a style replaces it
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["cgm (1 seed)"]
    plt.close(fig)


def test_panel_axes_lays_out_n_panels_and_switches_the_rest_off():
    fig, axes = panel_axes(4)                        # 3 a row: 2 rows, 2 of 6 axes unused
    assert len(axes) == 4 and len(fig.axes) == 6
    assert [a.axison for a in fig.axes] == [True] * 4 + [False] * 2
    assert tuple(fig.get_size_inches()) == (3 * 4.2, 2 * 3.4)
    fig, axes = panel_axes(2)                        # fewer than a row: 2 columns
    assert len(axes) == 2 and tuple(fig.get_size_inches()) == (2 * 4.2, 3.4)
    fig, axes = panel_axes(0)                        # nothing yet: one empty panel, off
    assert axes == [] and [a.axison for a in fig.axes] == [False]
    with pytest.raises(ValueError, match="n must be"):
        panel_axes(-1)
    plt.close("all")
