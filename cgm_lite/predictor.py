"""The advantage predictor c(s) (paper Eq. 7): what advantage to ask the policy for at test time.

    L = E_{(AE_t, s_t) ~ D^AE} [ L_sigma2(AE_t - c(s_t)) ]

c sees the state only. With sigma2 = 0.5 it would learn the mean advantage at s (about zero: nothing to
gain by asking for it); with sigma2 -> 1 (ACT's 0.98) it learns the largest advantage the data shows at
states like s, i.e. "act like the best action seen here". :func:`binned_expectile` is the same Eq. 7
solved exactly on a discretised state space, which the sigma2 explorer uses to redraw instantly.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
import torch

from cgm_lite.gae import AEDataset
from cgm_lite.value import ObsNormalizer, StateMLP, check_sigma, expectile_loss, grouped_expectile


class Predictor(StateMLP):
    """c(s) of Eq. 7: a 3-layer MLP on z-scored observations (the same statistics as V and the policy)."""
    kind = "predictor"


@dataclass(frozen=True)
class PredictorConfig:
    """Settings of :func:`fit_predictor` (its keyword arguments)."""
    sigma2: float = 0.98
    steps: int = 2000
    batch_size: int = 256
    lr: float = 3e-4
    weight_decay: float = 5e-4
    hidden: int = 256
    n_layers: int = 3
    seed: int = 0


LESSON = PredictorConfig(steps=2000, batch_size=256, lr=1e-3, hidden=128)  # ~5-10 s on one core
PAPER = PredictorConfig(steps=500_000, batch_size=512)  # ACT: MLP 3 x 256, Adam 3e-4, wd 5e-4, batch 512


class PredictorFit(NamedTuple):
    model: Predictor
    losses: np.ndarray  # (steps,) float64


def fit_predictor(dataset_ae: AEDataset, sigma2: float = 0.98, steps: int = 2000, batch_size: int = 256,
                  seed: int = 0, lr: float = 3e-4, weight_decay: float = 5e-4, hidden: int = 256,
                  n_layers: int = 3, normalizer: ObsNormalizer | None = None,
                  progress: bool = True) -> PredictorFit:
    """Fit c(s) to the AE labels by expectile regression with sigma2 (Eq. 7), Adam with weight decay.

    ``normalizer`` defaults to the statistics of ``dataset_ae``'s observations (what V used, and what
    the policy must use). ``fit_predictor(d_ae, **asdict(PAPER))`` gives ACT's settings.
    """
    if not isinstance(dataset_ae, AEDataset):
        raise ValueError(f"dataset_ae must be an AEDataset (from cgm_lite.gae.relabel), got "
                         f"{type(dataset_ae).__name__}")
    sigma2 = check_sigma(sigma2, "sigma2")
    for name, v in (("steps", steps), ("batch_size", batch_size), ("hidden", hidden), ("n_layers", n_layers)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    from tqdm.auto import tqdm

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    if normalizer is None:
        normalizer = ObsNormalizer.from_dataset(dataset_ae.dataset)
    model = Predictor(normalizer, hidden, n_layers)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    obs = torch.from_numpy(dataset_ae.observations)
    labels = torch.from_numpy(np.asarray(dataset_ae.advantages, dtype=np.float32))
    losses = np.empty(steps)
    bar = tqdm(range(steps), desc=f"fit c(s) (sigma2={sigma2})", disable=not progress, mininterval=0.5)
    for step in bar:
        idx = torch.from_numpy(rng.integers(0, len(obs), batch_size))
        loss = expectile_loss(labels[idx] - model(obs[idx]), sigma2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses[step] = loss.item()
        if progress and step % 200 == 0:
            bar.set_postfix(loss=f"{losses[step]:.4g}")
    return PredictorFit(model.eval(), losses)


def quantile_bins(keys, n_bins: int) -> np.ndarray:
    """Bin index 0..n_bins-1 of each key, with (about) equally many keys per bin."""
    keys = np.asarray(keys, dtype=np.float64)
    if n_bins < 1 or int(n_bins) != n_bins:
        raise ValueError(f"n_bins must be a positive integer, got {n_bins!r}")
    edges = np.quantile(keys, np.linspace(0, 1, n_bins + 1)[1:-1])
    return np.searchsorted(edges, keys, side="right")


def binned_expectile(keys, advantages, sigma2: float, n_bins: int = 40):
    """Eq. 7 solved exactly on a discretised state space: states are grouped into ``n_bins`` quantile
    bins of a scalar feature ``keys`` (e.g. V(s)), and c(bin) is the sigma2-expectile of the AE labels
    in it. Returns (bin centres (n_bins,), c per bin (n_bins,), c at every transition (N,))."""
    keys = np.asarray(keys, dtype=np.float64)
    adv = np.asarray(advantages, dtype=np.float64)
    if keys.shape != adv.shape or keys.ndim != 1:
        raise ValueError(f"keys and advantages must be 1-D of equal length, got {keys.shape}, {adv.shape}")
    bins = quantile_bins(keys, n_bins)
    c = grouped_expectile(bins, adv, check_sigma(sigma2, "sigma2"))
    counts = np.bincount(bins, minlength=len(c))
    with np.errstate(invalid="ignore", divide="ignore"):
        centres = np.bincount(bins, weights=keys, minlength=len(c)) / counts
    return centres, c, c[bins]
