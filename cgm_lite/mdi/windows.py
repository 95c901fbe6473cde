"""Context windows for the sequence models: K consecutive steps of one episode, left-padded, with a mask.

A window *ending* at transition e holds the steps max(start of e's episode, e-K+1) .. e. Near the start of
an episode there are fewer than K real steps; the window is then padded at the LEFT (mask False, zeros
in every field), exactly what the policy sees at test time in the first K steps of an episode. The
sampler draws the end index uniformly over all transitions, so every transition is the "current step"
equally often. (DT instead draws a start index and pads when the episode runs out; same idea.)

Each window carries a per-transition conditioning column chosen by the caller: the GAE advantages AE_t
for CGM (:func:`cgm_lite.advantage.gae.relabel`), or the return-to-go
(:func:`cgm_lite.advantage.gae.returns_to_go`) for DT and the paper's No-AE ablation. States are z-scored
by the one :class:`~cgm_lite.data.normalizer.ObsNormalizer` (the dataset's statistics unless given).

This module also holds :func:`check_inputs`, the input contract every sequence model shares.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from cgm_lite.config import MDIConfig
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.utils import check_arg


@dataclass
class WindowBatch:
    """A batch of B windows of K steps (torch tensors); padding is at the left, where mask is False."""
    states: torch.Tensor     # (B, K, obs_dim) float32, z-scored; 0 at padding
    actions: torch.Tensor    # (B, K, act_dim) float32; 0 at padding
    cond: torch.Tensor       # (B, K) float32: advantage or return-to-go; 0 at padding
    mask: torch.Tensor       # (B, K) bool, True = real step
    timesteps: torch.Tensor  # (B, K) int64, step within the episode; 0 at padding
    index: torch.Tensor      # (B, K) int64, transition index in the dataset; -1 at padding

    def __len__(self) -> int:
        return self.states.shape[0]

    def to(self, device) -> "WindowBatch":
        return WindowBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


def episode_starts(dataset: OfflineDataset) -> np.ndarray:
    """Index of the first transition of the episode each transition belongs to, shape (N,)."""
    starts = np.array([sl.start for sl in dataset.episode_slices()], dtype=np.int64)
    return starts[dataset.episode_ids()]


class WindowSampler:
    """Draw windows of ``context`` steps from ``dataset`` with the conditioning column ``cond`` (N,).

    ``sample(batch_size)`` draws end indices with a seeded ``numpy.random.Generator``;
    ``windows(ends)`` builds the windows ending at given transition indices (deterministic).
    """

    def __init__(self, dataset: OfflineDataset, cond, context: int = 20, seed: int = 0,
                 normalizer: ObsNormalizer | None = None):
        if not isinstance(dataset, OfflineDataset):
            raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
        cond = np.asarray(cond, dtype=np.float32).reshape(-1) if cond is not None else None
        if cond is None or len(cond) != len(dataset):
            raise ValueError(f"cond must hold one value per transition ({len(dataset)}), got "
                             f"{None if cond is None else len(cond)}")
        if not np.all(np.isfinite(cond)):
            raise ValueError(f"cond holds a non-finite value at index {int(np.argmin(np.isfinite(cond)))}")
        check_arg("context", context, integer=True, lo=1)
        self.dataset, self.cond, self.context = dataset, cond, int(context)
        self.rng = np.random.default_rng(seed)
        self.normalizer = ObsNormalizer.from_dataset(dataset) if normalizer is None else normalizer
        if self.normalizer.obs_dim != dataset.obs_dim:
            raise ValueError(f"the normaliser takes {self.normalizer.obs_dim} features, the dataset has "
                             f"{dataset.obs_dim}")
        self._start = episode_starts(dataset)

    def __len__(self) -> int:
        return len(self.dataset)

    def windows(self, ends) -> WindowBatch:
        """The windows whose last real step is each transition index in ``ends`` (B,)."""
        ends = np.asarray(ends, dtype=np.int64).reshape(-1)
        n = len(self.dataset)
        if len(ends) == 0 or ends.min() < 0 or ends.max() >= n:
            raise ValueError(f"ends must be a non-empty list of transition indices in [0, {n}), got "
                             f"{ends[:5]}{'...' if len(ends) > 5 else ''}")
        K = self.context
        idx = ends[:, None] + np.arange(-K + 1, 1)[None, :]              # (B, K), oldest first
        mask = idx >= self._start[ends][:, None]                         # same episode as the end
        safe = np.where(mask, idx, 0)
        m = mask[..., None]
        d = self.dataset
        states = np.where(m, self.normalizer.transform(d.observations[safe]), 0.0).astype(np.float32)
        actions = np.where(m, d.actions[safe], 0.0).astype(np.float32)
        cond = np.where(mask, self.cond[safe], 0.0).astype(np.float32)
        timesteps = np.where(mask, safe - self._start[safe], 0)
        return WindowBatch(states=torch.from_numpy(states), actions=torch.from_numpy(actions),
                           cond=torch.from_numpy(cond), mask=torch.from_numpy(mask),
                           timesteps=torch.from_numpy(timesteps.astype(np.int64)),
                           index=torch.from_numpy(np.where(mask, idx, -1).astype(np.int64)))

    def sample(self, batch_size: int) -> WindowBatch:
        """``batch_size`` windows whose end indices are drawn uniformly over all transitions."""
        check_arg("batch_size", batch_size, integer=True, lo=1)
        return self.windows(self.rng.integers(0, len(self.dataset), size=int(batch_size)))


def check_inputs(cfg: MDIConfig, states, actions, cond=None, mask=None, timesteps=None):
    """Validate one batch of windows; return (states, actions, cond (B,K,1) or None, mask, timesteps).

    states (B,K,obs_dim), actions (B,K,act_dim), cond (B,K) or (B,K,1), mask (B,K) bool (True = real
    token; padding sits at the left of a window, as in DT), timesteps (B,K) integers. K may be shorter
    than ``cfg.context`` (the first steps of an episode) but not longer.
    """
    if not torch.is_tensor(states) or states.dim() != 3 or states.shape[-1] != cfg.obs_dim:
        raise ValueError(f"states must be a tensor (B, K, obs_dim={cfg.obs_dim}), got "
                         f"{getattr(states, 'shape', type(states))}")
    B, K = states.shape[:2]
    if K < 1 or K > cfg.context:
        raise ValueError(f"window length K must be in [1, context={cfg.context}], got {K}")
    if not torch.is_tensor(actions) or tuple(actions.shape) != (B, K, cfg.act_dim):
        raise ValueError(f"actions must be a tensor ({B}, {K}, act_dim={cfg.act_dim}), got "
                         f"{getattr(actions, 'shape', type(actions))}")
    if cond is not None:
        if not torch.is_tensor(cond):
            raise ValueError(f"cond must be a tensor (B, K) or (B, K, 1), got {type(cond)}")
        if cond.dim() == 2:
            cond = cond.unsqueeze(-1)
        if tuple(cond.shape) != (B, K, 1):
            raise ValueError(f"cond (advantage or return-to-go) must be ({B}, {K}) or ({B}, {K}, 1), "
                             f"got {tuple(cond.shape)}")
        cond = cond.to(states.dtype)
    if mask is not None:
        if not torch.is_tensor(mask) or tuple(mask.shape) != (B, K):
            raise ValueError(f"mask must be a bool tensor ({B}, {K}), got {getattr(mask, 'shape', mask)}")
        if mask.dtype != torch.bool:
            if mask.dtype.is_floating_point or not ((mask == 0) | (mask == 1)).all():
                raise ValueError(f"mask must be bool (True = real token) or 0/1 integers, got {mask.dtype}")
            mask = mask.bool()
    if timesteps is not None:
        if not torch.is_tensor(timesteps) or tuple(timesteps.shape) != (B, K) or \
                timesteps.dtype.is_floating_point:
            raise ValueError(f"timesteps must be an integer tensor ({B}, {K}), got "
                             f"{getattr(timesteps, 'shape', timesteps)}")
        if (timesteps < 0).any():
            raise ValueError("timesteps must be >= 0")
    return states, actions, cond, mask, timesteps
