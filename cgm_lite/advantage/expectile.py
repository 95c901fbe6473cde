"""Expectile regression: the loss of Eq. 4 and Eq. 7, exact expectiles, and the one fitting loop.

    L_sigma(u) = |sigma - 1(u < 0)| u^2

sigma = 0.5 is half the squared error (its minimiser is the mean); sigma -> 1 weighs positive residuals
ever more, and the minimiser moves to the maximum. The advantage module fits two scalar functions of the
state this way, with the same loop (:func:`fit_expectile`): V(s) (Eq. 4, with bootstrapped targets that
move, see :mod:`cgm_lite.advantage.value`) and c(s) (Eq. 7, with fixed targets, the AE labels).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.layers import mlp
from cgm_lite.utils import atomic_write_bytes, check_arg, progress_bar


def check_sigma(sigma, name: str = "sigma") -> float:
    """An expectile level must lie strictly between 0 and 1."""
    return float(check_arg(name, sigma, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                           what="0.5 = mean, -> 1 = maximum"))


def expectile_loss(u, sigma: float):
    """The expectile loss of Eq. 4 / Eq. 7, elementwise: L_sigma(u) = |sigma - 1(u < 0)| * u^2.

    ``u`` is a torch tensor or a numpy array (the result has the same type); sigma in (0, 1).
    Positive residuals (target above the prediction) weigh sigma, negative ones 1 - sigma.
    """
    sigma = check_sigma(sigma)
    if isinstance(u, torch.Tensor):
        weight = torch.where(u < 0, 1.0 - sigma, sigma)
        return weight * u.square()
    u = np.asarray(u, dtype=np.float64)
    return np.where(u < 0, 1.0 - sigma, sigma) * u ** 2


def grouped_expectile(groups, targets, sigma: float, max_iter: int = 200) -> np.ndarray:
    """The exact sigma-expectile of ``targets`` within each group: argmin_m sum L_sigma(x - m).

    ``groups`` holds integer group ids 0..G-1 (shape (N,)); the result has shape (G,) (NaN for an empty
    group). Solved by iteratively reweighted means: with weights w = sigma above m and 1 - sigma below,
    m = sum w x / sum w; the weights stop changing after finitely many steps, and then m is exact. This is
    Eq. 7 for a finite state space, where c(s) has this closed form.
    """
    sigma = check_sigma(sigma)
    g = np.asarray(groups, dtype=np.int64)
    x = np.asarray(targets, dtype=np.float64)
    if g.shape != x.shape or g.ndim != 1:
        raise ValueError(f"groups and targets must be 1-D of equal length, got {g.shape} and {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"targets holds a non-finite value at index {int(np.argmax(~np.isfinite(x)))}")
    if len(g) and g.min() < 0:
        raise ValueError("groups must be non-negative integers")
    n_groups = int(g.max()) + 1 if len(g) else 0
    count = np.bincount(g, minlength=n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.bincount(g, weights=x, minlength=n_groups) / count  # start at the mean
        above = None
        for _ in range(max_iter):
            new_above = x >= m[g]
            if above is not None and np.array_equal(new_above, above):
                break
            above = new_above
            w = np.where(above, sigma, 1.0 - sigma)
            m = np.bincount(g, weights=w * x, minlength=n_groups) / np.bincount(g, weights=w,
                                                                                  minlength=n_groups)
    return m


def expectile(samples, sigma: float) -> float:
    """The sigma-expectile of a sample (sigma = 0.5: the mean; sigma -> 1: the maximum)."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError("samples is empty")
    return float(grouped_expectile(np.zeros(len(x), dtype=np.int64), x, sigma)[0])


# ----------------------------------------------------------------------------- the network


class StateMLP(nn.Module):
    """A scalar function of the state: normaliser -> MLP -> (B,). Base of V(s) and of the predictor c(s).

    ``reward_scale`` and ``gamma`` record the reward units and discount it was fitted in (V: the TD
    target's; relabelling reads them so the labels use the same ones).
    """
    kind = "state_mlp"

    def __init__(self, normalizer: ObsNormalizer, hidden: int = 256, n_layers: int = 3,
                 reward_scale: float = 1.0, gamma: float = 1.0):
        super().__init__()
        self.normalizer = normalizer
        self.hidden, self.n_layers = hidden, n_layers
        self.net = mlp(normalizer.obs_dim, hidden, n_layers, 1)
        self.register_buffer("_reward_scale", torch.tensor(float(reward_scale), dtype=torch.float64))
        self.register_buffer("_gamma", torch.tensor(float(gamma), dtype=torch.float64))

    @property
    def reward_scale(self) -> float:
        """The factor the training rewards were multiplied by (relabelling uses the same)."""
        return float(self._reward_scale)

    @property
    def gamma(self) -> float:
        """The discount of the fit (relabelling uses the same)."""
        return float(self._gamma)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.normalizer(obs)).squeeze(-1)

    @torch.no_grad()
    def predict(self, obs, batch_size: int = 65536) -> np.ndarray:
        """Values for raw numpy observations (N, obs_dim) -> float64 (N,), in batches, no gradients."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim == 1:
            obs = obs[None]
        out = [self(torch.from_numpy(obs[i:i + batch_size])) for i in range(0, len(obs), batch_size)]
        return torch.cat(out).double().numpy() if out else np.zeros(0)

    def to_blob(self) -> dict:
        """Weights, normaliser, reward scale and shape as plain tensors / numbers (for torch.save)."""
        return {"kind": self.kind, "obs_dim": self.normalizer.obs_dim, "hidden": self.hidden,
                "n_layers": self.n_layers, "state_dict": self.state_dict()}

    @classmethod
    def from_blob(cls, blob: dict, what: str = "blob"):
        if blob.get("kind") != cls.kind:
            raise ValueError(f"{what} holds a {blob.get('kind')!r} model, not a {cls.kind!r}")
        model = cls(ObsNormalizer.identity(blob["obs_dim"]), blob["hidden"], blob["n_layers"])
        model.load_state_dict(blob["state_dict"])
        return model.eval()

    def save(self, path: str | Path) -> Path:
        """:meth:`to_blob` in one file, written atomically."""
        buf = io.BytesIO()
        torch.save(self.to_blob(), buf)
        atomic_write_bytes(path, buf.getvalue())
        return Path(path)

    @classmethod
    def load(cls, path: str | Path):
        return cls.from_blob(torch.load(path, weights_only=True), str(path))


# ----------------------------------------------------------------------------- the one fitting loop


def expectile_step(model: nn.Module, opt: torch.optim.Optimizer, inputs: torch.Tensor, targets: torch.Tensor,
                   sigma: float) -> torch.Tensor:
    """One gradient step of expectile regression: the batch mean of L_sigma(y - model(x)) (Eq. 4 / Eq. 7),
    backward, ``opt.step()``. ``targets`` y carry no gradient. Returns the loss (detached)."""
    loss = expectile_loss(targets - model(inputs), sigma).mean()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.detach()


def fit_expectile(model: nn.Module, inputs: torch.Tensor, targets: Callable[[torch.Tensor], torch.Tensor],
                  sigma: float, cfg, seed: int = 0, after_step: Callable[[], None] | None = None,
                  desc: str = "fit", progress: bool = True) -> np.ndarray:
    """Minimise E[L_sigma(y - model(x))] over rows drawn uniformly from ``inputs`` (N, ...), with Adam.

    ``targets(idx)`` gives the regression targets y of the rows ``idx`` (computed without gradients:
    fixed labels for c(s), bootstrapped TD targets for V); ``after_step`` runs after each update (V's
    Polyak target). ``cfg`` supplies steps, batch_size, lr and weight_decay (a ValueConfig or a
    PredictorConfig). Batches come from ``numpy.random.default_rng(seed)``, so a seed fixes the run.
    Returns the batch loss of every update, (steps,) float64.
    """
    rng = np.random.default_rng(seed)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    losses = np.empty(cfg.steps)
    bar = progress_bar(cfg.steps, 0, desc, disable=not progress)
    for step in range(cfg.steps):
        idx = torch.from_numpy(rng.integers(0, len(inputs), cfg.batch_size))
        with torch.no_grad():
            y = targets(idx)
        loss = expectile_step(model, opt, inputs[idx], y, sigma)
        if after_step is not None:
            after_step()
        losses[step] = loss.item()
        bar.update(1)
        if progress and step % 200 == 0:
            bar.set_postfix(loss=f"{losses[step]:.4g}")
    bar.close()
    return losses
