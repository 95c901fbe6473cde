"""The explorers' pure functions, and the widgets themselves driven without a browser."""
import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from cgm_lite.advantage.expectile import expectile  # noqa: E402
from cgm_lite.data.dataset import OfflineDataset  # noqa: E402
from cgm_lite.view import widgets as W  # noqa: E402


def noisy_chain(n_episodes=200, length=30, gamma=0.9, noise=1.0, seed=0):
    """Episodes walk a chain 0..length-1 (obs = position); reward 1 + noise; the exact V is known, so
    the TD errors are pure noise and the label's variance grows with lambda."""
    rng = np.random.default_rng(seed)
    pos = np.tile(np.arange(length), n_episodes)
    obs = pos[:, None].astype(np.float32)
    term = pos == length - 1
    ds = OfflineDataset(observations=obs, actions=np.zeros((len(pos), 1)),
                        rewards=1 + noise * rng.normal(size=len(pos)), next_observations=obs + 1,
                        terminals=term, timeouts=np.zeros(len(pos), bool))
    steps_left = lambda p: length - p  # noqa: E731
    v_exact = lambda o: (1 - gamma ** steps_left(o[:, 0])) / (1 - gamma)  # noqa: E731
    return ds, v_exact


def test_bias_variance_definitions():
    mc = np.array([1.0, -1.0, 3.0])
    out = W.bias_variance(mc, mc)
    assert out["bias"] == 0 and out["rmse"] == 0 and out["variance"] == pytest.approx(mc.var())
    out = W.bias_variance(mc + 0.5, mc)
    assert out["bias"] == pytest.approx(0.5) and out["rmse"] == pytest.approx(0.5)


def test_lambda_view_and_sweep_on_a_noisy_chain():
    ds, v = noisy_chain()
    inputs = W.AdvantageInputs(ds, v, gamma=0.9)
    view = W.lambda_view(inputs, 0.5, episode=3)
    assert view["trace"].shape == view["trace_td"].shape == view["trace_mc"].shape == (30,)
    np.testing.assert_allclose(view["trace_td"], inputs.advantages(0.0)[90:120])
    sweep = W.lambda_sweep(inputs, lams=[0.0, 0.5, 1.0])
    # V is exact: every label is unbiased for all lambdas, and noisier the further it looks ahead
    assert np.all(np.abs(sweep["bias"]) < 0.1)
    assert sweep["variance"][0] < sweep["variance"][1] < sweep["variance"][2]
    assert sweep["rmse"][-1] == 0.0
    with pytest.raises(ValueError, match="episode must be in 0..199"):
        W.lambda_view(inputs, 0.5, episode=200)
    with pytest.raises(ValueError, match="lam"):
        W.lambda_view(inputs, 1.5)


def test_lambda_bias_appears_when_v_is_wrong():
    ds, v = noisy_chain(noise=0.0)
    wrong = lambda o: v(o) + 2.0  # noqa: E731  (V too optimistic everywhere)
    sweep = W.lambda_sweep(W.AdvantageInputs(ds, wrong, gamma=0.9), lams=[0.0, 1.0])
    assert sweep["bias"][0] > 0.1 and sweep["bias"][1] == 0.0


def test_expectile_view():
    x = np.random.default_rng(0).exponential(size=1000)
    half = W.expectile_view(x, 0.5)
    assert half["expectile"] == pytest.approx(x.mean())
    high = W.expectile_view(x, 0.99)
    assert high["expectile"] == pytest.approx(expectile(x, 0.99))
    assert half["mean"] < high["expectile"] < high["max"] and high["above"] < half["above"]
    assert high["u"].shape == high["loss"].shape
    with pytest.raises(ValueError, match="sigma"):
        W.expectile_view(x, 1.0)


def test_sigma2_view_moves_from_mean_to_max():
    rng = np.random.default_rng(1)
    keys = rng.uniform(size=5000)
    adv = rng.normal(size=5000)
    lo, hi = W.sigma2_view(keys, adv, 0.5, 20), W.sigma2_view(keys, adv, 0.99, 20)
    np.testing.assert_allclose(lo["c"], lo["mean"], rtol=1e-9)
    assert np.all(hi["c"] > lo["c"]) and np.all(hi["c"] < hi["max"])
    assert hi["above"] < 0.2 < lo["above"]


def test_widgets_build_and_redraw_without_a_browser():
    ipywidgets = pytest.importorskip("ipywidgets")
    ds, v = noisy_chain(n_episodes=20)
    lam = W.lambda_explorer(ds, v, gamma=0.9)
    assert lam.draws == 0  # building an explorer draws nothing
    fig = lam.draw(**lam.values())
    assert len(fig.axes) == 2
    assert lam.draws == 0  # calling draw directly is not a redraw of the output area
    assert isinstance(lam.widget, ipywidgets.VBox) and lam.draws == 1  # displaying it draws once
    lam.sliders["lam"].value = 0.7  # what dragging the slider does
    assert lam.draws == 2
    lam.sliders["episode"].value = 3
    assert lam.draws == 3 and lam.values() == {"lam": 0.7, "episode": 3}
    ex = W.expectile_explorer(np.random.default_rng(0).normal(size=300))
    ex.widget
    assert ex.draws == 1
    ex.sliders["sigma"].value = 0.9
    assert ex.draws == 2
    s2 = W.sigma2_explorer(np.arange(600.0), np.random.default_rng(0).normal(size=600), n_bins=10,
                           fitted=np.zeros(600))
    assert len(s2.draw(0.9).axes) == 1
    s2.sliders["sigma2"].value = 0.6  # not displayed yet: nothing to redraw
    assert s2.draws == 0
    s2.widget
    s2.sliders["sigma2"].value = 0.7
    assert s2.draws == 2


def test_sigma2_view_bad_input():
    with pytest.raises(ValueError, match="equal length"):
        W.sigma2_view(np.zeros(5), np.zeros(4), 0.9)
    with pytest.raises(ValueError, match="sigma2"):
        W.sigma2_view(np.zeros(5), np.zeros(5), 0.3 - 0.4)


def test_a_slider_move_updates_the_live_figure_in_place():
    pytest.importorskip("ipywidgets")
    ds, v = noisy_chain(n_episodes=20)
    lam = W.lambda_explorer(ds, v, gamma=0.9)
    lam.widget
    fig, arts = lam._live
    before, n_axes = lam._image.value, len(fig.axes)
    lam.sliders["lam"].value = 0.5
    assert lam._image.value != before and lam._image.value[:8] == b"\x89PNG\r\n\x1a\n"
    assert lam._live[0] is fig and len(fig.axes) == n_axes  # the same figure, no new axes
    # the markers sit on the drawn curves: the sweep's point at λ = 0.5 (its 11th of 21)
    assert lam.sweep["lam"][10] == 0.5
    assert arts["dot_b"].get_ydata()[0] == pytest.approx(lam.sweep["bias"][10] ** 2)
    assert arts["dot_v"].get_ydata()[0] == pytest.approx(lam.sweep["variance"][10])
    assert arts["vline"].get_xdata()[0] == 0.5
    ep = lam.inputs.dataset.episode_slices()[lam.values()["episode"]]
    assert np.array_equal(arts["trace"].get_ydata(), lam.inputs.advantages(0.5)[ep])


def test_sigma2_explorer_draws_the_fitted_predictor_as_bin_means():
    keys = np.arange(100.0)
    s2 = W.sigma2_explorer(keys, np.zeros(100), n_bins=4, fitted=2 * keys)
    fig = s2.draw(0.9)
    fitted = next(ln for ln in fig.axes[0].lines if ln.get_label().startswith("fitted"))
    # 4 quantile bins of 0..99 hold 0-24, 25-49, 50-74, 75-99: bin means of 2 * key by hand
    assert fitted.get_ydata().tolist() == [24.0, 74.0, 124.0, 174.0]
    with pytest.raises(ValueError, match=r"fitted must have one value per key, got \(3,\) for \(100,\)"):
        W.sigma2_explorer(keys, np.zeros(100), fitted=np.zeros(3))
