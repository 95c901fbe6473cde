"""Sliders for instructors: lambda (GAE), sigma (expectile) and sigma2 (predictor), live in a notebook.

Each explorer is a thin layer over a pure function that returns numbers (``lambda_view``,
``expectile_view``, ``sigma2_view``; the tests call them without a browser) and a ``draw`` method that
turns them into one matplotlib figure. Moving a slider recomputes on the whole dataset: the vectorised
GAE takes milliseconds on a million transitions and the binned expectile a few more, so redraws keep up.
"""
from __future__ import annotations

import ipywidgets as w
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from cgm_lite.advantage.expectile import check_sigma, expectile, expectile_loss
from cgm_lite.advantage.gae import gae, predict_values
from cgm_lite.advantage.predictor import binned_expectile, quantile_bins
from cgm_lite.data.dataset import OfflineDataset

# ----------------------------------------------------------------------------- lambda


class AdvantageInputs:
    """What GAE needs from a dataset, computed once: scaled rewards, V(s), V(s'), the episode flags."""

    def __init__(self, dataset: OfflineDataset, value_fn, gamma: float = 0.99, reward_scale=None):
        if reward_scale is None:
            reward_scale = float(getattr(value_fn, "reward_scale", 1.0))
        self.dataset, self.gamma = dataset, float(gamma)
        self.rewards = dataset.rewards.astype(np.float64) * reward_scale
        self.values = predict_values(value_fn, dataset.observations)
        self.next_values = predict_values(value_fn, dataset.next_observations)
        self.terminals, self.timeouts = dataset.terminals, dataset.timeouts
        self.mc = self.advantages(1.0)  # the Monte-Carlo reference: discounted return - V(s)

    def advantages(self, lam: float) -> np.ndarray:
        return gae(self.rewards, self.values, self.next_values, self.terminals, self.timeouts,
                   self.gamma, lam)


def bias_variance(adv: np.ndarray, mc: np.ndarray) -> dict:
    """How a GAE(lam) label relates to the Monte-Carlo label (lam = 1) on the same transitions.

    bias: mean(AE_lam - AE_MC). AE_MC is an unbiased (noisy) estimate of Q(s, a) - V(s), so this is
    the systematic error that trusting V for the future (lam < 1) puts into the average label.
    variance: Var(AE_lam), the spread of the labels, mostly noise of the sampled futures; it grows with
    lam. rmse: sqrt(mean((AE_lam - AE_MC)^2)), the distance from the Monte-Carlo label.
    """
    d = adv - mc
    return {"bias": float(d.mean()), "variance": float(adv.var()), "rmse": float(np.sqrt(np.mean(d ** 2)))}


def lambda_view(inputs: AdvantageInputs, lam: float, episode: int = 0) -> dict:
    """AE_lam on the whole dataset (its bias / variance against the Monte-Carlo label) and along one
    episode (with the TD label, lam = 0, and the Monte-Carlo label, lam = 1, for comparison)."""
    adv = inputs.advantages(lam)
    slices = inputs.dataset.episode_slices()
    if not 0 <= episode < len(slices):
        raise ValueError(f"episode must be in 0..{len(slices) - 1}, got {episode}")
    ep = slices[episode]
    td = inputs.advantages(0.0)
    return {"lam": float(lam), **bias_variance(adv, inputs.mc), "trace": adv[ep], "trace_td": td[ep],
            "trace_mc": inputs.mc[ep], "episode": episode}


def lambda_sweep(inputs: AdvantageInputs, lams=np.linspace(0, 1, 21)) -> dict:
    """bias, variance and rmse of AE_lam for each lam of a grid (arrays of len(lams))."""
    rows = [bias_variance(inputs.advantages(float(lam)), inputs.mc) for lam in lams]
    return {"lam": np.asarray(lams, float), **{k: np.array([r[k] for r in rows]) for k in rows[0]}}


# ----------------------------------------------------------------------------- sigma


def expectile_view(samples, sigma: float, u_max: float = 2.0) -> dict:
    """The loss L_sigma(u) on a grid of u, and the sigma-expectile of ``samples`` beside their mean and
    maximum (sigma = 0.5 gives the mean, sigma -> 1 the maximum)."""
    sigma = check_sigma(sigma)
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    u = np.linspace(-u_max, u_max, 201)
    e = expectile(x, sigma)
    return {"sigma": sigma, "u": u, "loss": expectile_loss(u, sigma), "expectile": e,
            "mean": float(x.mean()), "max": float(x.max()), "above": float(np.mean(x > e))}


# ----------------------------------------------------------------------------- sigma2


def sigma2_view(keys, advantages, sigma2: float, n_bins: int = 40) -> dict:
    """Eq. 7 solved exactly on ``n_bins`` bins of a state feature ``keys`` (see
    :func:`cgm_lite.advantage.predictor.binned_expectile`): c(bin) for sigma2, beside the mean (sigma2 = 0.5) and
    the in-bin maximum; ``above`` = share of labels above their bin's c."""
    centres, c, c_at = binned_expectile(keys, advantages, sigma2, n_bins)
    adv = np.asarray(advantages, np.float64)
    bins = quantile_bins(np.asarray(keys, np.float64), n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(bins, weights=adv, minlength=len(c)) / np.bincount(bins, minlength=len(c))
    top = np.full(len(c), -np.inf)
    np.maximum.at(top, bins, adv)
    return {"sigma2": float(sigma2), "centres": centres, "c": c, "mean": mean, "max": top,
            "above": float(np.mean(adv > c_at))}


# ----------------------------------------------------------------------------- the widgets


class _Explorer:
    """Sliders wired to ``draw(**values)`` by ``ipywidgets.interactive_output``: every slider move redraws
    the figure into the output area (``draws`` counts the redraws, which the tests read). The output area
    is made when the explorer is first displayed (``widget``), so building one draws nothing."""

    def __init__(self, sliders: dict):
        self.sliders = sliders
        self.draws = 0
        self._widget = None

    @property
    def widget(self) -> w.VBox:
        """The sliders above the output area; the first access draws the figure once."""
        if self._widget is None:
            self._widget = w.VBox([w.HBox(list(self.sliders.values())),
                                   w.interactive_output(self._show, self.sliders)])
        return self._widget

    def values(self) -> dict:
        return {k: s.value for k, s in self.sliders.items()}

    def _show(self, **values):
        fig = self.draw(**values)
        self.draws += 1
        display(fig)
        plt.close(fig)

    def _ipython_display_(self):
        display(self.widget)


class LambdaExplorer(_Explorer):
    """lambda slider (and an episode slider): the AE trace along an episode, and bias / variance
    against the Monte-Carlo label over the whole dataset, with the current lambda marked."""

    def __init__(self, inputs: AdvantageInputs, lam: float = 0.0, episode: int | None = None):
        self.inputs = inputs
        self.sweep = lambda_sweep(inputs)
        n_ep = len(inputs.dataset.episode_slices())
        if episode is None:  # the longest episode shows the most
            episode = int(np.argmax(inputs.dataset.episode_lengths()))
        super().__init__({"lam": w.FloatSlider(value=lam, min=0, max=1, step=0.05, description="λ",
                                               continuous_update=True),
                          "episode": w.IntSlider(value=episode, min=0, max=n_ep - 1, description="episode")})

    def draw(self, lam: float, episode: int):
        v = lambda_view(self.inputs, lam, episode)
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
        ax[0].plot(v["trace_mc"], color="0.75", lw=1, label="λ = 1 (Monte Carlo)")
        ax[0].plot(v["trace_td"], color="tab:orange", lw=1, alpha=0.7, label="λ = 0 (TD error)")
        ax[0].plot(v["trace"], color="tab:blue", lw=1.5, label=f"λ = {lam:.2f}")
        ax[0].set(title=f"advantage along episode {episode}", xlabel="t", ylabel="AE_t")
        ax[0].legend(fontsize=8)
        s = self.sweep
        ax[1].plot(s["lam"], s["bias"] ** 2, label="bias² vs Monte Carlo")
        ax[1].plot(s["lam"], s["variance"], label="variance of the label")
        ax[1].axvline(lam, color="k", lw=1, ls="--")
        ax[1].set(title=f"bias {v['bias']:+.3f}, variance {v['variance']:.3f} (whole dataset)", xlabel="λ",
                  yscale="log")
        ax[1].legend(fontsize=8)
        fig.tight_layout()
        return fig


class ExpectileExplorer(_Explorer):
    """sigma slider: the loss shape, and the expectile of a sample moving from its mean to its max."""

    def __init__(self, samples, sigma: float = 0.5):
        self.samples = np.asarray(samples, dtype=np.float64).reshape(-1)
        super().__init__({"sigma": w.FloatSlider(value=sigma, min=0.01, max=0.99, step=0.01,
                                                 description="σ")})

    def draw(self, sigma: float):
        v = expectile_view(self.samples, sigma)
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.4))
        ax[0].plot(v["u"], v["loss"], label=f"σ = {sigma:.2f}")
        ax[0].plot(v["u"], expectile_loss(v["u"], 0.5), color="0.7", ls="--", label="σ = 0.5 (½ u²)")
        ax[0].set(title="L_σ(u) = |σ − 1(u<0)| u²", xlabel="u = target − prediction")
        ax[0].legend(fontsize=8)
        ax[1].hist(self.samples, bins=50, color="0.8")
        for key, color in (("mean", "tab:green"), ("max", "tab:red"), ("expectile", "tab:blue")):
            ax[1].axvline(v[key], color=color, lw=2 if key == "expectile" else 1, label=f"{key} {v[key]:.2f}")
        ax[1].set(title=f"σ-expectile: {100 * v['above']:.0f}% of the samples above it")
        ax[1].legend(fontsize=8)
        fig.tight_layout()
        return fig


class Sigma2Explorer(_Explorer):
    """sigma2 slider: the exact binned c(s) of Eq. 7 over the AE labels, from the mean to the max, and
    (optionally) a fitted predictor's c(s) for comparison."""

    def __init__(self, keys, advantages, sigma2: float = 0.98, n_bins: int = 40, fitted=None,
                 key_label: str = "V(s)", n_points: int = 4000, seed: int = 0):
        self.keys, self.adv = np.asarray(keys, np.float64), np.asarray(advantages, np.float64)
        self.n_bins, self.fitted, self.key_label = n_bins, fitted, key_label
        rng = np.random.default_rng(seed)
        self.shown = rng.choice(len(self.keys), min(n_points, len(self.keys)), replace=False)
        super().__init__({"sigma2": w.FloatSlider(value=sigma2, min=0.5, max=0.995, step=0.005,
                                                  description="σ2", readout_format=".3f")})

    def draw(self, sigma2: float):
        v = sigma2_view(self.keys, self.adv, sigma2, self.n_bins)
        fig, ax = plt.subplots(figsize=(8, 3.6))
        ax.scatter(self.keys[self.shown], self.adv[self.shown], s=2, color="0.75", label="AE labels")
        ax.plot(v["centres"], v["max"], color="tab:red", lw=1, label="max in bin")
        ax.plot(v["centres"], v["mean"], color="tab:green", lw=1, label="mean (σ2 = 0.5)")
        ax.plot(v["centres"], v["c"], color="tab:blue", lw=2, label=f"c, σ2 = {sigma2:.3f}")
        if self.fitted is not None:
            order = np.argsort(self.keys[self.shown])
            ax.plot(self.keys[self.shown][order], np.asarray(self.fitted)[self.shown][order], color="k",
                    lw=1, ls=":", label="fitted predictor")
        ax.set(xlabel=self.key_label, ylabel="advantage",
               title=f"Eq. 7 per bin: {100 * v['above']:.1f}% of the labels lie above c")
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        return fig


def lambda_explorer(dataset: OfflineDataset, value_fn, gamma: float = 0.99, lam: float = 0.0,
                    episode: int | None = None) -> LambdaExplorer:
    """The lambda explorer for ``dataset`` with values from ``value_fn`` (display it in a notebook)."""
    return LambdaExplorer(AdvantageInputs(dataset, value_fn, gamma), lam, episode)


def expectile_explorer(samples, sigma: float = 0.5) -> ExpectileExplorer:
    return ExpectileExplorer(samples, sigma)


def sigma2_explorer(keys, advantages, sigma2: float = 0.98, **kw) -> Sigma2Explorer:
    return Sigma2Explorer(keys, advantages, sigma2, **kw)
