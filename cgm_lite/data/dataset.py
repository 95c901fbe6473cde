"""The offline-dataset container: D4RL's arrays, episode boundaries, validation, npz storage.

Keys and meaning follow D4RL: ``terminals[i]`` is True when the env ended the episode at transition i
(the agent fell: no bootstrapping from s'), ``timeouts[i]`` when it was cut by the time limit (s' is a
real state whose value still counts). ``qpos`` / ``qvel`` (D4RL's ``infos/qpos``, ``infos/qvel``) are the
MuJoCo state *before* each transition, which lets a notebook replay a trajectory in the simulator.
"""
from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cgm_lite.data.scores import has_reference, normalized_score
from cgm_lite.utils import atomic_write_bytes

ARRAYS = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")
OPTIONAL = ("qpos", "qvel")


def episode_ends(terminals, timeouts) -> np.ndarray:
    """True where an episode ends: a terminal, a timeout, or the last transition of the array."""
    terminals, timeouts = np.asarray(terminals, bool), np.asarray(timeouts, bool)
    both = terminals & timeouts
    if both.any():
        raise ValueError(f"transition {int(np.argmax(both))} is marked both terminal and timeout; "
                         "a transition ends its episode one way or the other")
    ends = terminals | timeouts
    if len(ends):
        ends[-1] = True
    return ends


@dataclass
class OfflineDataset:
    observations: np.ndarray  # (N, obs_dim) float32
    actions: np.ndarray  # (N, act_dim) float32
    rewards: np.ndarray  # (N,) float32
    next_observations: np.ndarray  # (N, obs_dim) float32
    terminals: np.ndarray  # (N,) bool
    timeouts: np.ndarray  # (N,) bool
    qpos: np.ndarray | None = None  # (N, nq) float64, optional
    qvel: np.ndarray | None = None  # (N, nv) float64, optional
    name: str = "custom"
    env_id: str | None = None  # e.g. "Hopper-v5"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.observations = np.asarray(self.observations, dtype=np.float32)
        self.actions = np.asarray(self.actions, dtype=np.float32)
        self.rewards = np.asarray(self.rewards, dtype=np.float32).reshape(-1)
        self.next_observations = np.asarray(self.next_observations, dtype=np.float32)
        self.terminals = np.asarray(self.terminals).astype(bool).reshape(-1)
        self.timeouts = np.asarray(self.timeouts).astype(bool).reshape(-1)
        for k in OPTIONAL:
            v = getattr(self, k)
            if v is not None:
                setattr(self, k, np.asarray(v, dtype=np.float64))
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Shapes agree, values are finite; raises ValueError naming the field (and index)."""
        n = len(self.observations)
        if n == 0:
            raise ValueError("dataset is empty")
        if self.observations.ndim != 2 or self.actions.ndim != 2:
            raise ValueError(f"observations and actions must be 2-D, got {self.observations.shape} and "
                             f"{self.actions.shape}")
        for k in ARRAYS + OPTIONAL:
            v = getattr(self, k)
            if v is not None and len(v) != n:
                raise ValueError(f"{k} has {len(v)} rows but observations has {n}")
        if self.next_observations.shape != self.observations.shape:
            raise ValueError(f"next_observations has shape {self.next_observations.shape}, observations "
                             f"{self.observations.shape}")
        for k in ("observations", "actions", "rewards", "next_observations") + OPTIONAL:
            v = getattr(self, k)
            if v is None:
                continue
            bad = ~np.isfinite(v)
            if bad.any():
                idx = np.argwhere(bad)[0]
                raise ValueError(f"{k} holds a non-finite value ({v[tuple(idx)]}) at index "
                                 f"{tuple(int(i) for i in idx)}")
        episode_ends(self.terminals, self.timeouts)  # refuses a transition marked both

    # ------------------------------------------------------------------ structure
    def __len__(self) -> int:
        return len(self.observations)

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[1]

    @property
    def act_dim(self) -> int:
        return self.actions.shape[1]

    @property
    def episode_ends(self) -> np.ndarray:
        """True at the last transition of each episode (terminal, timeout, or the dataset's end)."""
        return episode_ends(self.terminals, self.timeouts)

    def episode_slices(self) -> list[slice]:
        """One slice per episode, in order."""
        stops = np.flatnonzero(self.episode_ends) + 1
        starts = np.concatenate([[0], stops[:-1]])
        return [slice(int(a), int(b)) for a, b in zip(starts, stops)]

    def episode_ids(self) -> np.ndarray:
        """Episode index of every transition, shape (N,)."""
        ends = self.episode_ends
        return np.concatenate([[0], np.cumsum(ends[:-1])]).astype(np.int64)

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of every episode (a partial last episode included)."""
        return np.bincount(self.episode_ids(), weights=self.rewards.astype(np.float64))

    def episode_lengths(self) -> np.ndarray:
        return np.bincount(self.episode_ids())

    def summary(self) -> dict:
        """Size, episodes and return statistics (D4RL-normalised where the env is known)."""
        rets = self.episode_returns()
        out = {"name": self.name, "env_id": self.env_id, "transitions": len(self),
               "episodes": int(len(rets)), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
               "terminals": int(self.terminals.sum()), "timeouts": int(self.timeouts.sum()),
               "return_mean": float(rets.mean()), "return_std": float(rets.std()),
               "return_min": float(rets.min()), "return_max": float(rets.max())}
        if self.env_id is not None and self.env_id.startswith("AntMaze"):
            # the test's return is the success (0/1); a stored episode's is the steps spent at the goal
            out["success_rate"] = float((rets > 0).mean())
        elif self.env_id is not None and has_reference(self.env_id):
            norm = normalized_score(self.env_id, rets)
            out["normalized_mean"], out["normalized_std"] = float(norm.mean()), float(norm.std())
        return out

    def subset(self, index) -> "OfflineDataset":
        """The transitions at ``index`` (a slice or integer array) as a new dataset."""
        kw = {k: getattr(self, k)[index] for k in ARRAYS}
        kw.update({k: None if getattr(self, k) is None else getattr(self, k)[index] for k in OPTIONAL})
        return OfflineDataset(**kw, name=self.name, env_id=self.env_id, meta=dict(self.meta))

    # ------------------------------------------------------------------ storage
    def to_npz_bytes(self) -> bytes:
        arrays = {k: getattr(self, k) for k in ARRAYS + OPTIONAL if getattr(self, k) is not None}
        header = {"name": self.name, "env_id": self.env_id, "meta": self.meta}
        buf = io.BytesIO()
        np.savez(buf, **arrays, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8))
        return buf.getvalue()

    def save(self, path: str | Path) -> Path:
        """Store as ``.npz`` atomically (temp file + rename)."""
        path = Path(path)
        atomic_write_bytes(path, self.to_npz_bytes())
        return path

    @classmethod
    def load(cls, path: str | Path) -> "OfflineDataset":
        """Read a file written by :meth:`save` (``allow_pickle=False``) and validate it."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in ARRAYS if k not in z.files]
                if missing:
                    raise ValueError(f"{path} misses the arrays {missing}")
                kw = {k: z[k] for k in ARRAYS}
                kw.update({k: z[k] if k in z.files else None for k in OPTIONAL})
                header = json.loads(bytes(z["header"]).decode()) if "header" in z.files else {}
        except (zipfile.BadZipFile, EOFError, OSError) as e:
            raise ValueError(f"{path} is not a readable dataset file ({type(e).__name__}: {e})") from e
        return cls(**kw, name=header.get("name", path.stem), env_id=header.get("env_id"),
                   meta=header.get("meta", {}))

