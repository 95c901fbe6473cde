"""Value fitting by expectile regression with a Polyak target network (paper Eq. 4-5).

    L_sigma(u) = |sigma - 1(u < 0)| u^2                     (the expectile loss, cgm_lite.advantage.expectile)
    u = r + gamma (1 - terminal) V_target(s') - V_psi(s)     (Eq. 4; no bootstrap at a terminal)
    psi_target <- (1 - tau) psi_target + tau psi             (Eq. 5, Polyak averaging)

sigma = 0.5 fits the mean of the target (the behaviour policy's value); sigma -> 1 fits its maximum over
the actions seen in the data, which is what lets advantages "stitch" good pieces of different trajectories.
ACT's preprocessing is included: observations z-scored with the dataset's statistics (std + 1e-3), MuJoCo
rewards multiplied by 1000 / (max episode return - min episode return).
"""
from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from cgm_lite.advantage.expectile import StateMLP, check_sigma, expectile_step, fit_expectile, grouped_expectile
from cgm_lite.config import ValueConfig
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer


def act_reward_scale(dataset: OfflineDataset) -> float:
    """ACT's MuJoCo reward scale: 1000 / (max episode return - min episode return)."""
    rets = dataset.episode_returns()
    spread = float(rets.max() - rets.min())
    if spread <= 0:
        raise ValueError("reward_scale='act' needs episodes with different returns (max return - min "
                         f"return = {spread}); pass reward_scale=1.0 or another positive number")
    return 1000.0 / spread


def reward_scale_for(setting: float | str, dataset: OfflineDataset) -> float:
    """The factor a ``reward_scale`` setting means on ``dataset``: "act" -> :func:`act_reward_scale`, a
    number -> itself."""
    return act_reward_scale(dataset) if setting == "act" else float(setting)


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


def value_update(model: nn.Module, target: nn.Module, opt: torch.optim.Optimizer, observations: torch.Tensor,
                 rewards: torch.Tensor, next_observations: torch.Tensor, terminals: torch.Tensor, gamma: float,
                 sigma: float, tau: float) -> torch.Tensor:
    """One update of V on a batch of transitions, as :func:`fit_value` makes them: the targets
    y = r + gamma (1 - terminal) V_target(s') without gradient (Eq. 4, :func:`value_targets`), one step of
    the mean expectile loss L_sigma(y - V(s)) (:func:`~cgm_lite.advantage.expectile.expectile_step`), then
    the Polyak step of the target (Eq. 5). ``rewards`` are already scaled; ``terminals`` is bool.
    Returns the batch loss (detached)."""
    with torch.no_grad():
        y = value_targets(rewards, target(next_observations), terminals, gamma)
    loss = expectile_step(model, opt, observations, y, sigma)
    polyak_update(target, model, tau)
    return loss


class ValueFit(NamedTuple):
    model: ValueNet  # the online network V_psi (the one relabelling uses)
    target: ValueNet  # its Polyak copy V_target
    losses: np.ndarray  # (steps,) float64, the batch loss of every update


def fit_value(dataset: OfflineDataset, cfg: ValueConfig = ValueConfig(), seed: int = 0,
              normalizer: ObsNormalizer | None = None, progress: bool = True) -> ValueFit:
    """Fit V_psi by expectile regression on uniformly sampled transitions (Eq. 4) with a Polyak
    target network (Eq. 5). ``cfg``: the settings (default ACT's; ``preset("lesson").value`` converges
    in seconds). ``normalizer``: the observation statistics (default: ``dataset``'s own).
    Deterministic for a seed (torch.manual_seed for the weights, a numpy Generator for the batches).
    """
    if not isinstance(dataset, OfflineDataset):
        raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
    if not isinstance(cfg, ValueConfig):
        raise ValueError(f"cfg must be a ValueConfig, got {type(cfg).__name__}")
    reward_scale = reward_scale_for(cfg.reward_scale, dataset)
    torch.manual_seed(seed)
    model = ValueNet(normalizer or ObsNormalizer.from_dataset(dataset), cfg.hidden, cfg.n_layers,
                     reward_scale, cfg.gamma)
    target = copy.deepcopy(model).requires_grad_(False)
    next_obs = torch.from_numpy(dataset.next_observations)
    rewards = torch.from_numpy(dataset.rewards) * reward_scale
    terminals = torch.from_numpy(dataset.terminals)

    def td_target(idx):
        return value_targets(rewards[idx], target(next_obs[idx]), terminals[idx], cfg.gamma)

    losses = fit_expectile(model, torch.from_numpy(dataset.observations), td_target, cfg.sigma, cfg, seed,
                           after_step=lambda: polyak_update(target, model, cfg.tau),
                           desc=f"fit V (sigma={cfg.sigma})", progress=progress)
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
