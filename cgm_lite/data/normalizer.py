"""The one observation normaliser: z-scores with fixed dataset statistics, (obs - mean) / (std + eps).

ACT's preprocessing (eps = 1e-3). Every model that reads observations owns the same instance's numbers:
the value network V(s), the predictor c(s) and the policy's window sampler use the statistics of the
same dataset, and a trained agent applies them to the raw observations of the env at test time.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from cgm_lite.data.dataset import OfflineDataset


class ObsNormalizer(nn.Module):
    """(obs - mean) / scale with scale = std + eps; a module so that it is saved in a model's state_dict.

    ``forward`` works on torch tensors, :meth:`transform` on numpy arrays (the same numbers).
    """

    def __init__(self, mean, std, eps: float = 1e-3):
        super().__init__()
        mean = torch.as_tensor(np.asarray(mean, dtype=np.float32))
        std = torch.as_tensor(np.asarray(std, dtype=np.float32))
        if mean.ndim != 1 or mean.shape != std.shape:
            raise ValueError(f"mean and std must be 1-D of equal size, got {tuple(mean.shape)}, "
                             f"{tuple(std.shape)}")
        self.register_buffer("mean", mean)
        self.register_buffer("scale", std + eps)

    @classmethod
    def from_dataset(cls, dataset: OfflineDataset, eps: float = 1e-3) -> "ObsNormalizer":
        """The statistics of ``dataset``'s observations (computed in float64)."""
        obs = dataset.observations.astype(np.float64)
        return cls(obs.mean(0), obs.std(0), eps)

    @classmethod
    def identity(cls, obs_dim: int) -> "ObsNormalizer":
        """No normalisation (mean 0, scale 1): also the placeholder a saved model's weights overwrite."""
        return cls(np.zeros(obs_dim), np.ones(obs_dim), eps=0.0)

    @property
    def obs_dim(self) -> int:
        return self.mean.shape[0]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observations have {obs.shape[-1]} features, the normaliser expects "
                             f"{self.obs_dim}")
        return (obs - self.mean) / self.scale

    def transform(self, obs) -> np.ndarray:
        """The same transform on a numpy array (float32 out)."""
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observations have {obs.shape[-1]} features, the normaliser expects "
                             f"{self.obs_dim}")
        return ((obs - self.mean.numpy()) / self.scale.numpy()).astype(np.float32)
