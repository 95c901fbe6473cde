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
from cgm_lite.advantage.gae import gae, predict_values, relabel, returns_to_go
from cgm_lite.advantage.predictor import binned_expectile, fit_predictor, quantile_bins
from cgm_lite.advantage.value import fit_value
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


def lambda_view(inputs: AdvantageInputs, lam: float, episode: int = 0, td: np.ndarray | None = None) -> dict:
    """AE_lam on the whole dataset (its bias / variance against the Monte-Carlo label) and along one
    episode (with the TD label, lam = 0, and the Monte-Carlo label, lam = 1, for comparison; ``td``: the
    lam = 0 labels if already computed)."""
    adv = inputs.advantages(lam)
    slices = inputs.dataset.episode_slices()
    if not 0 <= episode < len(slices):
        raise ValueError(f"episode must be in 0..{len(slices) - 1}, got {episode}")
    ep = slices[episode]
    td = inputs.advantages(0.0) if td is None else td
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


def binned_mean(bins: np.ndarray, values, n: int) -> np.ndarray:
    """The mean of ``values`` in each of the ``n`` bins (``bins``: the bin index of each value); NaN for
    an empty bin."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.bincount(bins, weights=np.asarray(values, np.float64), minlength=n) / np.bincount(bins, minlength=n)


def sigma2_view(keys, advantages, sigma2: float, n_bins: int = 40) -> dict:
    """Eq. 7 solved exactly on ``n_bins`` bins of a state feature ``keys`` (see
    :func:`cgm_lite.advantage.predictor.binned_expectile`): c(bin) for sigma2, beside the mean (sigma2 = 0.5) and
    the in-bin maximum; ``above`` = share of labels above their bin's c."""
    centres, c, c_at = binned_expectile(keys, advantages, sigma2, n_bins)
    adv = np.asarray(advantages, np.float64)
    bins = quantile_bins(np.asarray(keys, np.float64), n_bins)
    mean = binned_mean(bins, adv, len(c))
    top = np.full(len(c), -np.inf)
    np.maximum.at(top, bins, adv)
    return {"sigma2": float(sigma2), "centres": centres, "c": c, "mean": mean, "max": top,
            "above": float(np.mean(adv > c_at))}


# ----------------------------------------------------------------------------- the widgets


class _Explorer:
    """Sliders wired to one figure that is built once and updated in place.

    Each explorer has ``_build(fig) -> artists`` (a dict of the axes, lines and texts of its figure;
    ``artists["moving"]`` lists those that change with the sliders) and ``_update(artists, **values)``
    (new data on those artists; it returns True when the rest of the figure changed too, e.g. new axis
    limits). ``draw(**values)`` makes a fresh pyplot figure (a still for the notebook or a test).

    The live view keeps one figure outside pyplot. A slider move updates the moving artists and redraws
    only them over a saved picture of the rest (blitting: ticks and labels, most of a draw's cost, are not
    redrawn), then sends the PNG to an ``ipywidgets.Image``; ``benchmarks/bench_widgets.py`` measures it.
    ``draws`` counts the live redraws (the tests read it); the live figure is made when the explorer is
    first displayed (``widget``), so building one draws nothing. The Image's PNG is kept in the notebook's
    saved widget state, so a committed notebook shows the default view without a kernel."""

    figsize = (11, 3.4)
    dpi = 80

    def __init__(self, sliders: dict):
        self.sliders = sliders
        self.draws = 0
        self._widget = self._live = self._image = self._background = None

    def draw(self, *args, **values):
        """A new pyplot figure of the explorer at ``values`` (positional in the sliders' order; the
        sliders' values for those not given)."""
        values = self.values() | dict(zip(self.sliders, args)) | values
        fig = plt.figure(figsize=self.figsize)
        arts = self._build(fig)
        self._update(arts, **values)
        fig.tight_layout()
        return fig

    @property
    def widget(self) -> w.VBox:
        """The sliders above the live figure; the first access draws it once."""
        if self._widget is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
            fig = Figure(figsize=self.figsize, dpi=self.dpi)
            FigureCanvasAgg(fig)  # its own canvas, outside pyplot: nothing is shown twice, nothing leaks
            arts = self._build(fig)
            for a in arts["moving"]:
                a.set_animated(True)  # left out of the full draw, drawn over the saved background
            self._live = (fig, arts)
            self._update(arts, **self.values())
            fig.tight_layout()  # once: the axes keep their place while the sliders move ...
            fig.set_layout_engine("none")  # ... (tight_layout would otherwise lay out every redraw again)
            self._image = w.Image(format="png", layout=w.Layout(width=f"{self.figsize[0] * self.dpi}px"))
            for slider in self.sliders.values():
                slider.observe(lambda change: self.redraw(), names="value")
            self._render(full=True)
            self._widget = w.VBox([w.HBox(list(self.sliders.values())), self._image])
        return self._widget

    def redraw(self) -> None:
        """Update the live figure to the sliders' values and render it (what a slider move does)."""
        if self._live is None:
            return
        full = self._update(self._live[1], **self.values())
        self._render(full=bool(full))

    def _render(self, full: bool) -> None:
        """Draw the live figure (all of it, or only its moving artists over the saved background) and
        send it as PNG (fast compression: it goes to the browser, not to disk) to the Image widget."""
        import io

        from PIL import Image
        fig, arts = self._live
        canvas = fig.canvas
        if full or self._background is None:
            canvas.draw()  # everything but the moving artists
            self._background = canvas.copy_from_bbox(fig.bbox)
        else:
            canvas.restore_region(self._background)
        for a in arts["moving"]:
            fig.draw_artist(a)
        buf = io.BytesIO()
        Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1).save(
            buf, format="png", compress_level=1)
        self._image.value = buf.getvalue()
        self.draws += 1

    def values(self) -> dict:
        return {k: s.value for k, s in self.sliders.items()}

    def _ipython_display_(self):
        display(self.widget)


class LambdaExplorer(_Explorer):
    """lambda slider (and an episode slider): the AE trace along an episode, and bias² / variance
    against the Monte-Carlo label over the whole dataset, with the current lambda marked."""

    def __init__(self, inputs: AdvantageInputs, lam: float = 0.0, episode: int | None = None):
        self.inputs = inputs
        self.sweep = lambda_sweep(inputs)
        self._td = inputs.advantages(0.0)
        n_ep = len(inputs.dataset.episode_slices())
        if episode is None:  # the longest episode shows the most
            episode = int(np.argmax(inputs.dataset.episode_lengths()))
        super().__init__({"lam": w.FloatSlider(value=lam, min=0, max=1, step=0.05, description="λ (Eq. 6)",
                                               continuous_update=True),
                          "episode": w.IntSlider(value=episode, min=0, max=n_ep - 1, description="episode")})

    def _build(self, fig):
        ax = fig.subplots(1, 2)
        a = {"ax": ax, "episode": None}
        a["mc"], = ax[0].plot([], [], color="0.75", lw=1, label="λ = 1 (Monte Carlo)")
        a["td"], = ax[0].plot([], [], color="tab:orange", lw=1, alpha=0.7, label="λ = 0 (TD error)")
        a["trace"], = ax[0].plot([], [], color="tab:blue", lw=1.5, label="GAE(λ), the slider's λ")
        ax[0].set(xlabel="t", ylabel="AE_t")
        ax[0].legend(fontsize=8, loc="upper right")
        s = self.sweep
        # bias² is 0 at λ = 1 (the label is the reference): a symmetric-log axis keeps that end on the plot
        floor = max(float(np.min(s["variance"])), 1e-12) * 1e-2
        ax[1].plot(s["lam"], s["bias"] ** 2, color="tab:red", label="bias² vs Monte Carlo")
        ax[1].plot(s["lam"], s["variance"], color="tab:purple", label="variance of the label")
        ax[1].set_yscale("symlog", linthresh=floor)
        ax[1].set(xlabel="λ")
        ax[1].legend(fontsize=8, loc="center right")
        a["vline"] = ax[1].axvline(0, color="k", lw=1, ls="--")
        a["dot_b"], = ax[1].plot([], [], "o", color="tab:red")
        a["dot_v"], = ax[1].plot([], [], "o", color="tab:purple")
        a["moving"] = [a["trace"], a["vline"], a["dot_b"], a["dot_v"], ax[1].title]
        return a

    def _update(self, a, lam: float, episode: int) -> bool:
        v = lambda_view(self.inputs, lam, episode, td=self._td)
        a["trace"].set_data(np.arange(len(v["trace"])), v["trace"])
        a["vline"].set_xdata([lam, lam])
        a["dot_b"].set_data([lam], [v["bias"] ** 2])
        a["dot_v"].set_data([lam], [v["variance"]])
        ax = a["ax"]
        ax[1].set_title(f"λ = {lam:.2f}: bias² {v['bias'] ** 2:.3g}, variance {v['variance']:.3g} (whole dataset)")
        if a["episode"] == episode:
            return False
        # a new episode: new static traces and limits that hold the GAE(λ) trace for every λ
        t = np.arange(len(v["trace"]))
        a["mc"].set_data(t, v["trace_mc"])
        a["td"].set_data(t, v["trace_td"])
        ep = self.inputs.dataset.episode_slices()[episode]
        every = np.concatenate([self.inputs.advantages(x)[ep] for x in np.linspace(0, 1, 6)])
        pad = 0.05 * (every.max() - every.min() + 1e-9)
        ax[0].set(xlim=(0, max(len(t) - 1, 1)), ylim=(every.min() - pad, every.max() + pad),
                  title=f"advantage along episode {episode}")
        a["episode"] = episode
        return True


class ExpectileExplorer(_Explorer):
    """sigma slider: the loss shape, and the expectile of a sample moving from its mean to its max."""

    def __init__(self, samples, sigma: float = 0.5):
        self.samples = np.asarray(samples, dtype=np.float64).reshape(-1)
        super().__init__({"sigma": w.FloatSlider(value=sigma, min=0.01, max=0.99, step=0.01,
                                                 description="σ (Eq. 4)")})

    def _build(self, fig):
        ax = fig.subplots(1, 2)
        a = {"ax": ax}
        u = expectile_view(self.samples, 0.5)["u"]  # the view's grid of u
        a["loss"], = ax[0].plot(u, expectile_loss(u, 0.5), label="L_σ, the slider's σ")
        ax[0].plot(u, expectile_loss(u, 0.5), color="0.7", ls="--", label="σ = 0.5 (½ u²)")
        ax[0].set(xlabel="u = target − prediction", ylim=(0, 4.2))
        ax[0].legend(fontsize=8, loc="upper center")
        ax[1].hist(self.samples, bins=50, color="0.8")
        mean, top = float(self.samples.mean()), float(self.samples.max())
        ax[1].axvline(mean, color="tab:green", lw=1, label=f"mean {mean:.2f}")
        ax[1].axvline(top, color="tab:red", lw=1, label=f"max {top:.2f}")
        a["expectile"] = ax[1].axvline(mean, color="tab:blue", lw=2, label="σ-expectile")
        ax[1].legend(fontsize=8, loc="upper left")
        a["moving"] = [a["loss"], a["expectile"], ax[0].title, ax[1].title]
        return a

    def _update(self, a, sigma: float) -> bool:
        v = expectile_view(self.samples, sigma)
        a["loss"].set_ydata(v["loss"])
        a["expectile"].set_xdata([v["expectile"], v["expectile"]])
        a["ax"][0].set_title(f"L_σ(u) = |σ − 1(u<0)| u², σ = {sigma:.2f}")
        a["ax"][1].set_title(f"σ-expectile {v['expectile']:.2f}: {100 * v['above']:.0f}% of the samples above it")
        return False


class Sigma2Explorer(_Explorer):
    """sigma2 slider: the exact binned c(s) of Eq. 7 over the AE labels, from the mean to the max, and
    (optionally) a fitted predictor's c(s) averaged over the same bins, for comparison."""

    figsize = (8, 3.6)

    def __init__(self, keys, advantages, sigma2: float = 0.98, n_bins: int = 40, fitted=None,
                 key_label: str = "V(s)", n_points: int = 4000, seed: int = 0):
        self.keys, self.adv = np.asarray(keys, np.float64), np.asarray(advantages, np.float64)
        self.n_bins, self.key_label = n_bins, key_label
        self.fitted = None if fitted is None else np.asarray(fitted, np.float64)
        if self.fitted is not None and self.fitted.shape != self.keys.shape:
            raise ValueError(f"fitted must have one value per key, got {self.fitted.shape} for {self.keys.shape}")
        rng = np.random.default_rng(seed)
        self.shown = rng.choice(len(self.keys), min(n_points, len(self.keys)), replace=False)
        super().__init__({"sigma2": w.FloatSlider(value=sigma2, min=0.5, max=0.995, step=0.005,
                                                  description="σ2 (Eq. 7)", readout_format=".3f")})

    def _build(self, fig):
        ax = fig.subplots()
        v = sigma2_view(self.keys, self.adv, 0.5, self.n_bins)
        a = {"ax": ax}
        ax.scatter(self.keys[self.shown], self.adv[self.shown], s=2, color="0.75", label="AE labels")
        ax.plot(v["centres"], v["max"], color="tab:red", lw=1, label="max in bin")
        ax.plot(v["centres"], v["mean"], color="tab:green", lw=1, label="mean (σ2 = 0.5)")
        a["c"], = ax.plot(v["centres"], v["c"], color="tab:blue", lw=2, label="c, the slider's σ2")
        if self.fitted is not None:  # the fitted c(s), averaged per bin: a curve, not 4000 points
            per_bin = binned_mean(quantile_bins(self.keys, self.n_bins), self.fitted, len(v["centres"]))
            ax.plot(v["centres"], per_bin, color="k", lw=1.5, ls=":", label="fitted predictor (bin mean)")
        ax.set(xlabel=self.key_label, ylabel="advantage")
        ax.legend(fontsize=8, loc="lower right")
        a["moving"] = [a["c"], ax.title]
        return a

    def _update(self, a, sigma2: float) -> bool:
        v = sigma2_view(self.keys, self.adv, sigma2, self.n_bins)
        a["c"].set_ydata(v["c"])
        a["ax"].set_title(f"Eq. 7 per bin, σ2 = {sigma2:.3f}: {100 * v['above']:.1f}% of the labels lie above c")
        return False


def explorer_data(dataset: OfflineDataset, cfg, step=None) -> dict:
    """What the three explorers show for ``dataset`` with the config ``cfg`` (a RunConfig): V fitted
    (Eq. 4-5), the GAE labels (Eq. 6), c(s) fitted (Eq. 7), the first-state returns of the episodes.
    ``step(i, n, text)``, if given, is told each stage as it starts (the dashboard's progress)."""
    say = step or (lambda i, n, text: None)
    say(1, 5, f"fitting V (Eq. 4-5, {cfg.value.steps:,} updates)")
    V = fit_value(dataset, cfg.value, progress=False).model
    say(2, 5, "relabelling with GAE (Eq. 6)")
    d_ae = relabel(dataset, V, cfg.gae)
    say(3, 5, f"fitting c(s) (Eq. 7, {cfg.predictor.steps:,} updates)")
    c = fit_predictor(d_ae, cfg.predictor, progress=False).model.predict(dataset.observations)
    say(4, 5, "drawing")
    returns = returns_to_go(dataset.rewards * V.reward_scale, dataset.terminals, dataset.timeouts,
                            gamma=cfg.value.gamma)
    first = [sl.start for sl in dataset.episode_slices()]
    return {"inputs": AdvantageInputs(dataset, V, cfg.value.gamma), "first_returns": returns[first],
            "values": d_ae.values, "advantages": d_ae.advantages, "fitted": c}


def explorers(data: dict, cfg) -> tuple[LambdaExplorer, ExpectileExplorer, Sigma2Explorer]:
    """The λ, σ and σ2 explorers of :func:`explorer_data`'s ``data``, at ``cfg``'s values (new ones each
    call)."""
    return (LambdaExplorer(data["inputs"], lam=cfg.gae.lam),
            ExpectileExplorer(data["first_returns"], sigma=cfg.value.sigma),
            Sigma2Explorer(data["values"], data["advantages"], sigma2=cfg.predictor.sigma2, fitted=data["fitted"]))


def lambda_explorer(dataset: OfflineDataset, value_fn, gamma: float = 0.99, lam: float = 0.0,
                    episode: int | None = None) -> LambdaExplorer:
    """The lambda explorer for ``dataset`` with values from ``value_fn`` (display it in a notebook)."""
    return LambdaExplorer(AdvantageInputs(dataset, value_fn, gamma), lam, episode)


def expectile_explorer(samples, sigma: float = 0.5) -> ExpectileExplorer:
    return ExpectileExplorer(samples, sigma)


def sigma2_explorer(keys, advantages, sigma2: float = 0.98, **kw) -> Sigma2Explorer:
    return Sigma2Explorer(keys, advantages, sigma2, **kw)
