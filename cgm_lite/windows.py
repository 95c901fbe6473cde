"""Context windows for the sequence models: K consecutive steps of one episode, left-padded, with a mask.

A window *ending* at transition e holds the steps max(start of e's episode, e-K+1) .. e. Near the start of
an episode there are fewer than K real steps; the window is then padded at the LEFT (mask False, zeros
in every field), exactly what the policy sees at test time in the first K steps of an episode. The
sampler draws the end index uniformly over all transitions, so every transition is the "current step"
equally often. (DT instead draws a start index and pads when the episode runs out; same idea.)

Each window carries a per-transition conditioning column chosen by the caller: the GAE advantages AE_t
for CGM (``cgm_lite.gae``), or :func:`returns_to_go` for DT and the paper's No-AE ablation.
States are z-scored with the dataset's mean and std + 1e-3 (as ACT does) unless told otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from cgm_lite.dataset import OfflineDataset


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


def returns_to_go(dataset: OfflineDataset, gamma: float = 1.0) -> np.ndarray:
    """R_t = sum_{t' >= t} gamma^(t'-t) r_t' to the end of each episode, shape (N,) float32.

    gamma = 1 is DT's undiscounted return-to-go. (A dataset-level wrapper of
    :func:`cgm_lite.gae.returns_to_go`, which does the vectorised sum.)
    """
    from cgm_lite.gae import returns_to_go as _rtg
    return _rtg(dataset.rewards, dataset.terminals, dataset.timeouts, gamma=gamma).astype(np.float32)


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
                 normalize_states: bool = True, state_mean=None, state_std=None):
        if not isinstance(dataset, OfflineDataset):
            raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
        cond = np.asarray(cond, dtype=np.float32).reshape(-1) if cond is not None else None
        if cond is None or len(cond) != len(dataset):
            raise ValueError(f"cond must hold one value per transition ({len(dataset)}), got "
                             f"{None if cond is None else len(cond)}")
        if not np.all(np.isfinite(cond)):
            raise ValueError(f"cond holds a non-finite value at index {int(np.argmin(np.isfinite(cond)))}")
        if not isinstance(context, (int, np.integer)) or context < 1:
            raise ValueError(f"context must be a positive integer, got {context!r}")
        self.dataset, self.cond, self.context = dataset, cond, int(context)
        self.rng = np.random.default_rng(seed)
        if normalize_states:
            obs = dataset.observations
            self.state_mean = obs.mean(0) if state_mean is None else np.asarray(state_mean, np.float32)
            self.state_std = obs.std(0) + 1e-3 if state_std is None else np.asarray(state_std, np.float32)
        else:
            self.state_mean = np.zeros(dataset.obs_dim, np.float32)
            self.state_std = np.ones(dataset.obs_dim, np.float32)
        if self.state_mean.shape != (dataset.obs_dim,) or self.state_std.shape != (dataset.obs_dim,):
            raise ValueError(f"state_mean and state_std must have shape ({dataset.obs_dim},)")
        self._start = episode_starts(dataset)

    def __len__(self) -> int:
        return len(self.dataset)

    def normalize(self, states: np.ndarray) -> np.ndarray:
        """Z-score states with the sampler's statistics (what the model saw in training)."""
        return ((states - self.state_mean) / self.state_std).astype(np.float32)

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
        states = np.where(m, self.normalize(d.observations[safe]), 0.0).astype(np.float32)
        actions = np.where(m, d.actions[safe], 0.0).astype(np.float32)
        cond = np.where(mask, self.cond[safe], 0.0).astype(np.float32)
        timesteps = np.where(mask, safe - self._start[safe], 0)
        return WindowBatch(states=torch.from_numpy(states), actions=torch.from_numpy(actions),
                           cond=torch.from_numpy(cond), mask=torch.from_numpy(mask),
                           timesteps=torch.from_numpy(timesteps.astype(np.int64)),
                           index=torch.from_numpy(np.where(mask, idx, -1).astype(np.int64)))

    def sample(self, batch_size: int) -> WindowBatch:
        """``batch_size`` windows whose end indices are drawn uniformly over all transitions."""
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        return self.windows(self.rng.integers(0, len(self.dataset), size=int(batch_size)))
