"""Batches of single transitions (s, a, r, s', terminal) for the MLP agents: BC, RvS, IQL, CQL.

The sequence models read windows of K steps (:mod:`cgm_lite.mdi.windows`); the MLP agents of the
paper's Table 3 read transitions drawn uniformly from the dataset. States come z-scored by the one
:class:`~cgm_lite.data.normalizer.ObsNormalizer`, rewards multiplied by ``reward_scale`` (IQL's and
ACT's 1000 / (max - min episode return)), and an optional per-transition conditioning column rides
along (RvS's average return-to-go).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.utils import check_arg


@dataclass
class TransitionBatch:
    """B transitions as torch tensors (states already normalised)."""
    states: torch.Tensor       # (B, obs_dim) float32
    actions: torch.Tensor      # (B, act_dim) float32
    rewards: torch.Tensor      # (B,) float32, times the sampler's reward_scale
    next_states: torch.Tensor  # (B, obs_dim) float32
    terminals: torch.Tensor    # (B,) float32: 1 where s' ends the episode by a fall (no bootstrap)
    cond: torch.Tensor         # (B,) float32, the conditioning column (zeros if none was given)

    def __len__(self) -> int:
        return self.states.shape[0]

    def to(self, device) -> "TransitionBatch":
        return TransitionBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


class TransitionSampler:
    """Draw transitions uniformly with a seeded numpy Generator (``rng``: what a checkpoint stores)."""

    def __init__(self, dataset: OfflineDataset, seed: int = 0, normalizer: ObsNormalizer | None = None,
                 reward_scale: float = 1.0, cond=None):
        if not isinstance(dataset, OfflineDataset):
            raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
        check_arg("reward_scale", reward_scale, lo=0.0, lo_open=True)
        self.dataset, self.rng = dataset, np.random.default_rng(seed)
        self.normalizer = ObsNormalizer.from_dataset(dataset) if normalizer is None else normalizer
        if self.normalizer.obs_dim != dataset.obs_dim:
            raise ValueError(f"the normaliser takes {self.normalizer.obs_dim} features, the dataset has "
                             f"{dataset.obs_dim}")
        cond = np.zeros(len(dataset), np.float32) if cond is None else np.asarray(cond, np.float32).reshape(-1)
        if len(cond) != len(dataset) or not np.isfinite(cond).all():
            raise ValueError(f"cond must hold one finite value per transition ({len(dataset)})")
        # everything a batch needs, as tensors, once
        self._t = {"states": torch.from_numpy(self.normalizer.transform(dataset.observations)),
                   "actions": torch.from_numpy(dataset.actions),
                   "rewards": torch.from_numpy(dataset.rewards * np.float32(reward_scale)),
                   "next_states": torch.from_numpy(self.normalizer.transform(dataset.next_observations)),
                   "terminals": torch.from_numpy(dataset.terminals.astype(np.float32)),
                   "cond": torch.from_numpy(cond)}

    def __len__(self) -> int:
        return len(self.dataset)

    def batch(self, index) -> TransitionBatch:
        """The transitions at ``index`` (deterministic)."""
        idx = torch.as_tensor(np.asarray(index, dtype=np.int64))
        return TransitionBatch(**{k: v[idx] for k, v in self._t.items()})

    def sample(self, batch_size: int) -> TransitionBatch:
        check_arg("batch_size", batch_size, integer=True, lo=1)
        return self.batch(self.rng.integers(0, len(self.dataset), size=int(batch_size)))
