"""Value fitting by expectile regression with a Polyak target network (paper Eq. 4-5).

    L_sigma(u) = |sigma - 1(u < 0)| u^2                     (the expectile loss)
    u = r + gamma (1 - terminal) V_target(s') - V_psi(s)     (Eq. 4; no bootstrap at a terminal)
    psi_target <- (1 - tau) psi_target + tau psi             (Eq. 5, Polyak averaging)

sigma = 0.5 fits the mean of the target (the behaviour policy's value); sigma -> 1 fits its maximum over
the actions seen in the data, which is what lets advantages "stitch" good pieces of different trajectories.
ACT's preprocessing is included: observations z-scored with the dataset's statistics (std + 1e-3), MuJoCo
rewards multiplied by 1000 / (max episode return - min episode return).
"""
from __future__ import annotations

import copy
import io
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from cgm_lite.dataset import OfflineDataset
from cgm_lite.utils import atomic_write_bytes


def check_sigma(sigma, name: str = "sigma") -> float:
    if not isinstance(sigma, (int, float, np.floating)) or not 0.0 < float(sigma) < 1.0:
        raise ValueError(f"{name} must lie strictly between 0 and 1 (0.5 = mean, -> 1 = maximum), "
                         f"got {sigma!r}")
    return float(sigma)


# ----------------------------------------------------------------------------- the expectile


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


# ----------------------------------------------------------------------------- preprocessing


class ObsNormalizer(nn.Module):
    """z-scores raw observations with fixed dataset statistics: (obs - mean) / (std + eps), ACT's eps 1e-3.

    A module so that every model that owns one saves it in its state_dict and applies it to the raw
    observations it is given at test time.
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
        obs = dataset.observations.astype(np.float64)
        return cls(obs.mean(0), obs.std(0), eps)

    @classmethod
    def identity(cls, obs_dim: int) -> "ObsNormalizer":
        return cls(np.zeros(obs_dim), np.ones(obs_dim), eps=0.0)

    @property
    def obs_dim(self) -> int:
        return self.mean.shape[0]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"observations have {obs.shape[-1]} features, the normaliser expects "
                             f"{self.obs_dim}")
        return (obs - self.mean) / self.scale

    def apply(self, obs) -> np.ndarray:
        """The same transform on a numpy array."""
        return ((np.asarray(obs, np.float32) - self.mean.numpy()) / self.scale.numpy()).astype(np.float32)


def act_reward_scale(dataset: OfflineDataset) -> float:
    """ACT's MuJoCo reward scale: 1000 / (max episode return - min episode return)."""
    rets = dataset.episode_returns()
    spread = float(rets.max() - rets.min())
    if spread <= 0:
        raise ValueError("reward_scale='act' needs episodes with different returns (max return - min "
                         f"return = {spread}); pass reward_scale=1.0 or another positive number")
    return 1000.0 / spread


# ----------------------------------------------------------------------------- the network


def mlp(in_dim: int, hidden: int, n_layers: int, out_dim: int = 1) -> nn.Sequential:
    """n_layers hidden layers of ``hidden`` units with ReLU, then a linear output (ACT: 3 x 256)."""
    layers, d = [], in_dim
    for _ in range(n_layers):
        layers += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class StateMLP(nn.Module):
    """A scalar function of the state: normaliser -> MLP -> (B,). Base of V(s) and of the predictor c(s)."""
    kind = "state_mlp"

    def __init__(self, normalizer: ObsNormalizer, hidden: int = 256, n_layers: int = 3,
                 reward_scale: float = 1.0):
        super().__init__()
        self.normalizer = normalizer
        self.hidden, self.n_layers = hidden, n_layers
        self.net = mlp(normalizer.obs_dim, hidden, n_layers)
        self.register_buffer("_reward_scale", torch.tensor(float(reward_scale), dtype=torch.float64))

    @property
    def reward_scale(self) -> float:
        """The factor the training rewards were multiplied by (relabelling uses the same)."""
        return float(self._reward_scale)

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

    def save(self, path: str | Path) -> Path:
        """Weights, normaliser and reward scale in one file, written atomically."""
        blob = {"kind": self.kind, "obs_dim": self.normalizer.obs_dim, "hidden": self.hidden,
                "n_layers": self.n_layers, "state_dict": self.state_dict()}
        buf = io.BytesIO()
        torch.save(blob, buf)
        atomic_write_bytes(path, buf.getvalue())
        return Path(path)

    @classmethod
    def load(cls, path: str | Path):
        blob = torch.load(path, weights_only=True)
        if blob.get("kind") != cls.kind:
            raise ValueError(f"{path} holds a {blob.get('kind')!r} model, not a {cls.kind!r}")
        model = cls(ObsNormalizer.identity(blob["obs_dim"]), blob["hidden"], blob["n_layers"])
        model.load_state_dict(blob["state_dict"])
        return model


class ValueNet(StateMLP):
    """V_psi(s) of Eq. 4: a 3-layer MLP on z-scored observations."""
    kind = "value"


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """Eq. 5: psi_target <- (1 - tau) psi_target + tau psi, for every parameter, in place."""
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must lie in (0, 1], got {tau!r}")
    for p_t, p in zip(target.parameters(), online.parameters()):
        p_t.lerp_(p, tau)


def value_targets(rewards, next_values, terminals, gamma: float):
    """The regression target of Eq. 4: y = r + gamma (1 - terminal) V_target(s') (timeouts bootstrap)."""
    return rewards + gamma * (~terminals).to(next_values.dtype) * next_values


# ----------------------------------------------------------------------------- fitting


@dataclass(frozen=True)
class ValueConfig:
    """Settings of :func:`fit_value` (its keyword arguments)."""
    sigma: float = 0.5
    gamma: float = 0.99
    tau: float = 5e-3
    steps: int = 3000
    batch_size: int = 256
    lr: float = 3e-4
    weight_decay: float = 0.0
    hidden: int = 256
    n_layers: int = 3
    reward_scale: float | str = "act"
    seed: int = 0


# ACT's settings (reference.md §2; batch 256 and weight decay 1e-4 are its critic's config). ACT trains
# ~150k-200k steps (400k on hopper-medium-replay) with a 10k-step learning-rate warm-up, omitted here.
PAPER = ValueConfig(steps=200_000, batch_size=256, weight_decay=1e-4)
# Lesson size: ~10 s on one CPU core. With ACT's tau = 5e-3 the target lags ~1/tau = 200 updates behind
# and a few thousand updates leave V far from converged, so the lesson uses a faster target (tau = 0.05),
# lr 1e-3 and 128 units. On hopper-medium-replay (30k) this reaches corr ~0.9 with the Monte-Carlo returns.
LESSON = ValueConfig(steps=3000, batch_size=256, lr=1e-3, tau=0.05, hidden=128)


class ValueFit(NamedTuple):
    model: ValueNet  # the online network V_psi (the one relabelling uses)
    target: ValueNet  # its Polyak copy V_target
    losses: np.ndarray  # (steps,) float64, the batch loss of every update


def fit_value(dataset: OfflineDataset, sigma: float = 0.5, gamma: float = 0.99, tau: float = 5e-3,
              steps: int = 3000, batch_size: int = 256, seed: int = 0, lr: float = 3e-4,
              weight_decay: float = 0.0, hidden: int = 256, n_layers: int = 3,
              reward_scale: float | str = "act", progress: bool = True) -> ValueFit:
    """Fit V_psi by expectile regression on uniformly sampled transitions (Eq. 4) with a Polyak
    target network (Eq. 5). The defaults are ACT's per-update settings with a lesson-sized budget;
    ``fit_value(ds, **asdict(PAPER))`` is ACT's full run, ``**asdict(LESSON)`` a fast-converging one.

    reward_scale: "act" (1000 / return spread, see :func:`act_reward_scale`) or a positive number.
    Deterministic for a seed (torch.manual_seed for the weights, a numpy Generator for the batches).
    """
    if not isinstance(dataset, OfflineDataset):
        raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
    sigma = check_sigma(sigma)
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"gamma must lie in (0, 1], got {gamma!r}")
    for name, v in (("steps", steps), ("batch_size", batch_size), ("hidden", hidden), ("n_layers", n_layers)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if reward_scale == "act":
        reward_scale = act_reward_scale(dataset)
    if isinstance(reward_scale, str) or not np.isfinite(reward_scale) or reward_scale <= 0:
        raise ValueError(f"reward_scale must be 'act' or a positive number, got {reward_scale!r}")
    from tqdm.auto import tqdm

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = ValueNet(ObsNormalizer.from_dataset(dataset), hidden, n_layers, reward_scale)
    target = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    obs, next_obs = torch.from_numpy(dataset.observations), torch.from_numpy(dataset.next_observations)
    rewards = torch.from_numpy(dataset.rewards) * float(reward_scale)
    terminals = torch.from_numpy(dataset.terminals)
    losses = np.empty(steps)
    bar = tqdm(range(steps), desc=f"fit V (sigma={sigma})", disable=not progress, mininterval=0.5)
    for step in bar:
        idx = torch.from_numpy(rng.integers(0, len(dataset), batch_size))
        with torch.no_grad():
            y = value_targets(rewards[idx], target(next_obs[idx]), terminals[idx], gamma)
        loss = expectile_loss(y - model(obs[idx]), sigma).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        polyak_update(target, model, tau)
        losses[step] = loss.item()
        if progress and step % 200 == 0:
            bar.set_postfix(loss=f"{losses[step]:.4g}")
    return ValueFit(model.eval(), target.eval(), losses)


# ----------------------------------------------------------------------------- the exact tabular answer


def tabular_expectile_values(states, next_states, rewards, terminals, n_states: int, sigma: float,
                             gamma: float = 0.99, iters: int = 2000, tol: float = 1e-12) -> np.ndarray:
    """The fixed point of Eq. 4 on a finite state space, exactly: V(s) = the sigma-expectile, over the
    dataset's transitions out of s, of r + gamma (1 - terminal) V(s'). What the network approximates.

    For deterministic transitions sigma -> 1 gives the best return reachable by recombining pieces of
    the dataset's trajectories (in-sample value iteration); sigma = 0.5 the behaviour policy's value.
    States that no transition leaves get V = 0.
    """
    sigma = check_sigma(sigma)
    s, s2 = np.asarray(states, np.int64), np.asarray(next_states, np.int64)
    r, term = np.asarray(rewards, np.float64), np.asarray(terminals, bool)
    if not (len(s) == len(s2) == len(r) == len(term)):
        raise ValueError("states, next_states, rewards and terminals must have equal lengths")
    if len(s) == 0 or min(s.min(), s2.min()) < 0 or max(s.max(), s2.max()) >= n_states:
        raise ValueError(f"state ids must lie in [0, {n_states})")
    v = np.zeros(n_states)
    seen = np.bincount(s, minlength=n_states) > 0
    for _ in range(iters):
        y = r + gamma * np.where(term, 0.0, v[s2])
        new = np.zeros(n_states)
        new[: int(s.max()) + 1] = grouped_expectile(s, y, sigma)
        new[~seen] = 0.0
        if np.max(np.abs(new - v)) < tol:
            return new
        v = new
    return v
