"""The advantage predictor c(s) (paper Eq. 7): what advantage to ask the policy for at test time.

    L = E_{(AE_t, s_t) ~ D^AE} [ L_sigma2(AE_t - c(s_t)) ]

c sees the state only. With sigma2 = 0.5 it would learn the mean advantage at s (about zero: nothing to
gain by asking for it); with sigma2 -> 1 (ACT's 0.98) it learns the largest advantage the data shows at
states like s, i.e. "act like the best action seen here". :func:`binned_expectile` is the same Eq. 7
solved exactly on a discretised state space, which the sigma2 explorer uses to redraw instantly.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from cgm_lite.advantage.expectile import StateMLP, check_sigma, expectile_loss, fit_expectile, grouped_expectile
from cgm_lite.advantage.gae import AEDataset
from cgm_lite.config import PredictorConfig
from cgm_lite.data.normalizer import ObsNormalizer


class Predictor(StateMLP):
    """c(s) of Eq. 7: a 3-layer MLP on z-scored observations (the same statistics as V and the policy)."""
    kind = "predictor"


def predictor_loss(predictions: torch.Tensor, labels: torch.Tensor, sigma2: float) -> torch.Tensor:
    """Eq. 7 on a batch: the mean of L_sigma2(AE_t - c(s_t)) (the residual is label minus prediction, so
    sigma2 -> 1 pushes c up towards the largest labels). What :func:`fit_predictor` minimises."""
    return expectile_loss(labels - predictions, check_sigma(sigma2, "sigma2")).mean()


class PredictorFit(NamedTuple):
    model: Predictor
    losses: np.ndarray  # (steps,) float64


def fit_predictor(dataset_ae: AEDataset, cfg: PredictorConfig = PredictorConfig(), seed: int = 0,
                  normalizer: ObsNormalizer | None = None, progress: bool = True) -> PredictorFit:
    """Fit c(s) to the AE labels by expectile regression with sigma2 (Eq. 7), Adam with weight decay.

    ``cfg``: the settings (default ACT's; ``preset("lesson").predictor`` runs in seconds).
    ``normalizer`` defaults to the statistics of ``dataset_ae``'s observations (what V used, and what
    the policy must use).
    """
    if not isinstance(dataset_ae, AEDataset):
        raise ValueError(f"dataset_ae must be an AEDataset (from cgm_lite.advantage.gae.relabel), got "
                         f"{type(dataset_ae).__name__}")
    if not isinstance(cfg, PredictorConfig):
        raise ValueError(f"cfg must be a PredictorConfig, got {type(cfg).__name__}")
    torch.manual_seed(seed)
    model = Predictor(normalizer or ObsNormalizer.from_dataset(dataset_ae.dataset), cfg.hidden, cfg.n_layers)
    labels = torch.from_numpy(np.asarray(dataset_ae.advantages, dtype=np.float32))
    losses = fit_expectile(model, torch.from_numpy(dataset_ae.observations), lambda idx: labels[idx],
                           cfg.sigma2, cfg, seed, desc=f"fit c(s) (sigma2={cfg.sigma2})", progress=progress)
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
