"""Generalised advantage estimation and the D^AE relabelling (paper Eq. 2-3 and 6).

Every quantity here is a *reverse discounted sum with resets*: y_t = x_t + f_t * y_{t+1}, where f_t is
zero at the last transition of an episode (so nothing leaks from one episode into the one before it).

    return-to-go   x_t = r_t                                   f_t = gamma * (1 - end_t)
    GAE (Eq. 3)    x_t = delta_t = r_t + gamma (1 - term_t) V(s'_t) - V(s_t)   f_t = gamma lam (1 - end_t)

``end_t`` is True at a terminal, at a timeout and at the dataset's last transition. D4RL semantics: the
TD error bootstraps from V(s') at a timeout (s' is a real state the time limit cut off) but not at a
terminal (the agent fell; nothing follows). :func:`discounted_cumsum` evaluates the recursion without a
Python loop over transitions (a blocked scan, see its docstring); the tests check it against the plain
backward loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cgm_lite.config import GAEConfig
from cgm_lite.data.dataset import OfflineDataset, episode_ends
from cgm_lite.utils import check_arg

# ----------------------------------------------------------------------------- input checks


def _check_gamma(gamma) -> float:
    return float(check_arg("gamma", gamma, lo=0.0, hi=1.0, lo_open=True))


def _check_lam(lam) -> float:
    return float(check_arg("lam", lam, lo=0.0, hi=1.0))


def _as_float(name: str, x, n: int | None = None) -> np.ndarray:
    """A 1-D float array (float32 stays float32: no copy), finite, of length n when n is given."""
    a = np.asarray(x)
    if a.dtype not in (np.float32, np.float64):
        a = a.astype(np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if n is not None and len(a) != n:
        raise ValueError(f"{name} has length {len(a)} but rewards has length {n}; all arrays must match")
    with np.errstate(over="ignore", invalid="ignore"):
        total = a.sum()  # one pass: a NaN or inf anywhere makes the sum non-finite
    if not np.isfinite(total):  # (or the sum overflowed: then look element by element)
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{name} holds a non-finite value ({a[i]}) at index {i}")
    return a


def _as_bool(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 1 or len(a) != n:
        raise ValueError(f"{name} must be 1-D with length {n} (like rewards), got shape {a.shape}")
    if a.dtype != bool:
        if not np.isin(a, (0, 1)).all():
            raise ValueError(f"{name} must hold booleans (or 0/1), got values {np.unique(a)[:5]}")
        a = a.astype(bool)
    return a


# ----------------------------------------------------------------------------- the scan


def discounted_cumsum(x, discount: float, ends, out: np.ndarray | None = None) -> np.ndarray:
    """y_t = x_t + discount * (1 - end_t) * y_{t+1}: a reverse discounted sum that restarts at every
    episode end, computed without a Python loop over the N transitions (see :func:`_blocked_scan`).

    ``out`` (float64, shape (N,), may be ``x`` itself) receives the result, which saves a fresh array.
    """
    x = np.asarray(x, dtype=np.float64)
    ends = np.asarray(ends, dtype=bool)
    n = len(x)
    if out is None:
        out = np.empty(n)
    if n == 0:
        return out
    if discount == 0.0:  # y = x: nothing flows back
        out[:] = x
        return out
    L = int(np.sqrt(n))  # block length: sqrt(n) balances the loop inside blocks against the one above
    m = -(-n // L)
    if m * L > n:  # pad the end with x = 0 behind an episode end: nothing flows into the real steps
        x = np.concatenate([x, np.zeros(m * L - n)])
        ends = np.concatenate([ends, np.ones(m * L - n, dtype=bool)])
    X = x.reshape(m, L).T.copy()  # X[j, k] = step j of block k (a copy: x is left alone)
    F = np.where(np.ascontiguousarray(ends.reshape(m, L).T), 0.0, discount)
    _blocked_scan(X, F, discount)
    if m * L == n:
        np.copyto(out.reshape(m, L), X.T)
    else:
        out[:] = X.T.reshape(-1)[:n]
    return out


def _blocked_scan(X: np.ndarray, F: np.ndarray, f_min: float) -> None:
    """Solve y_t = x_t + f_t y_{t+1} in place for a sequence laid out as L rows x m blocks.

    Column k of X is block k of the sequence (steps k*L .. k*L + L - 1) and row j is step j of every
    block, so one numpy operation advances all m blocks by one step: a loop of L steps, not L * m.
    Afterwards X holds y within each block, ``local``, and F holds P_j = f_j f_{j+1} ... f_{L-1}, the
    weight with which the true value just after the block reaches step j. The true values at the block
    starts obey the same recursion one level up (x = local start, f = P start), a loop over the m blocks;
    then one multiply-add spreads them back. Nothing is divided by a power of f, so nothing overflows.
    Products below 1e-250 are flushed to zero (times a finite carry they are far below float64
    resolution, and left alone they would sink into slow subnormal arithmetic); ``f_min`` > 0, the
    smallest nonzero f, says how often that flush must run.
    """
    L, m = X.shape
    f_min = min(max(f_min, 1e-250), 1.0)
    flush = max(1, int(40 / -np.log10(f_min))) if f_min < 1.0 else L  # steps that can lose 40 decades
    tmp = np.empty(m)
    for j in range(L - 2, -1, -1):
        np.multiply(F[j], X[j + 1], out=tmp)
        X[j] += tmp
        F[j] *= F[j + 1]
        if (L - 1 - j) % flush == 0:
            F[j] *= F[j] > 1e-250
    carry = np.zeros(m)  # what flows into block k from block k + 1: the true y at block k + 1's start
    acc = 0.0
    for k in range(m - 1, 0, -1):
        acc = X[0, k] + F[0, k] * acc
        carry[k - 1] = acc
    F *= carry
    X += F


# ----------------------------------------------------------------------------- the labels


def returns_to_go(rewards, terminals, timeouts, gamma: float = 1.0, bootstrap=None) -> np.ndarray:
    """Return-to-go R_t = sum_{t'>=t} gamma^(t'-t) r_t' to the end of each episode (DT's label).

    gamma = 1 (the default) is Decision Transformer's undiscounted RTG. With ``bootstrap`` (the values
    V(s'_t), shape (N,)) the sum continues past a timeout or the dataset's end with gamma * V(s') at the
    episode's last step, giving the discounted Monte-Carlo return that GAE with lam = 1 is measured from.
    """
    r = _as_float("rewards", rewards)
    n = len(r)
    term, tout = _as_bool("terminals", terminals, n), _as_bool("timeouts", timeouts, n)
    gamma = _check_gamma(gamma)
    ends = episode_ends(term, tout)
    x = r
    if bootstrap is not None:
        b = _as_float("bootstrap", bootstrap, n)
        x = r + gamma * np.where(ends & ~term, b, 0.0)
    return discounted_cumsum(x, gamma, ends)


def td_errors(rewards, values, next_values, terminals, gamma: float) -> np.ndarray:
    """Eq. 2: delta_t = r_t + gamma (1 - terminal_t) V(s'_t) - V(s_t), as float64 (in-place steps:
    this runs on a million transitions every time a slider moves)."""
    delta = np.array(next_values, dtype=np.float64)  # a fresh copy we may overwrite
    delta *= gamma
    np.putmask(delta, np.asarray(terminals, dtype=bool), 0.0)
    np.add(delta, rewards, out=delta)
    np.subtract(delta, values, out=delta)
    return delta


def gae(rewards, values, next_values, terminals, timeouts, gamma: float = 0.99, lam: float = 0.0):
    """Generalised advantage estimate, Eq. 3 (equal to Eq. 6's lam-weighted mix of n-step advantages).

    AE_t = sum_l (gamma lam)^l delta_{t+l}, summed to the end of t's episode, with delta from Eq. 2.
    lam = 0 is the one-step TD error; lam = 1 is the discounted Monte-Carlo return (bootstrapped with
    V(s') at a timeout) minus V(s_t). All arrays have shape (N,); the result is float64, shape (N,).
    """
    r = _as_float("rewards", rewards)
    n = len(r)
    v, nv = _as_float("values", values, n), _as_float("next_values", next_values, n)
    term, tout = _as_bool("terminals", terminals, n), _as_bool("timeouts", timeouts, n)
    gamma, lam = _check_gamma(gamma), _check_lam(lam)
    ends = episode_ends(term, tout)
    delta = td_errors(r, v, nv, term, gamma)
    if lam == 0.0:
        return delta
    return discounted_cumsum(delta, gamma * lam, ends, out=delta)


# ----------------------------------------------------------------------------- D^AE


def normalize_advantages(adv, how: str = "act", scale: float = 2.0) -> tuple[np.ndarray, float]:
    """Rescale advantages the way ACT does before they condition the policy.

    ``"act"``: divide by the standard deviation of the nonzero advantages and multiply by ``scale``
    (ACT's ``adv_scale = 2.0``); no mean is subtracted, so the sign of every label is kept (a positive
    label still means "better than V"). ``"none"``: unchanged. Returns (labels, the factor applied).
    """
    adv = np.asarray(adv, dtype=np.float64)
    if how == "none":
        return adv.copy(), 1.0
    if how != "act":
        check_arg("normalize", how, choices=("act", "none"))
    nz = adv[adv != 0]
    std = float(nz.std()) if nz.size > 1 else 0.0
    if std == 0.0:
        raise ValueError("normalize='act' needs advantages that vary; all nonzero advantages are equal "
                         "(or there are fewer than two); pass normalize='none'")
    factor = scale / std
    return adv * factor, factor


@dataclass
class AEDataset:
    """D^AE = {(AE_t, s_t, a_t)}: the dataset with its return-to-go column replaced by advantages."""
    dataset: OfflineDataset
    advantages: np.ndarray  # (N,) float32, the label the policy is conditioned on
    raw_advantages: np.ndarray  # (N,) float64, in (scaled) reward units, before normalisation
    values: np.ndarray  # (N,) float64, V(s_t) used for the labels
    gamma: float
    lam: float
    reward_scale: float
    normalize: str
    adv_factor: float  # advantages = raw_advantages * adv_factor

    @property
    def observations(self) -> np.ndarray:
        return self.dataset.observations

    @property
    def actions(self) -> np.ndarray:
        return self.dataset.actions

    def __len__(self) -> int:
        return len(self.dataset)


def predict_values(value_fn, observations) -> np.ndarray:
    """V at each row of ``observations`` as float64 (N,): ``value_fn`` is a callable on numpy arrays,
    or a model with a ``predict`` method (such as :class:`cgm_lite.advantage.value.ValueNet`)."""
    fn = value_fn.predict if hasattr(value_fn, "predict") else value_fn
    out = np.asarray(fn(observations), dtype=np.float64).reshape(-1)
    if len(out) != len(observations):
        raise ValueError(f"value_fn returned {len(out)} values for {len(observations)} observations")
    return out


def relabel(dataset: OfflineDataset, value_fn, cfg: GAEConfig = GAEConfig(), gamma: float | None = None,
            reward_scale: float | None = None) -> AEDataset:
    """Build D^AE (the step after Eq. 6): AE_t from :func:`gae` replaces the return-to-go column.

    ``value_fn`` gives V(s) for raw observations (a :class:`~cgm_lite.advantage.value.ValueNet` or any
    callable). ``gamma`` and ``reward_scale`` default to the ones V was fitted with (``value_fn.gamma``,
    ``value_fn.reward_scale``); a plain callable must be given ``gamma`` (its reward scale defaults to 1).
    ``cfg``: lambda and ACT's normalisation (see :func:`normalize_advantages`). One difference from
    ACT's code: ACT's relabelling bootstraps the last step of every trajectory from V(s'), terminal or
    not; here a terminal does not bootstrap (the same rule as the value target of Eq. 4).
    """
    if not isinstance(dataset, OfflineDataset):
        raise ValueError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
    if not isinstance(cfg, GAEConfig):
        raise ValueError(f"cfg must be a GAEConfig, got {type(cfg).__name__}")
    if gamma is None:
        if not hasattr(value_fn, "gamma"):
            raise ValueError("value_fn does not say which discount it was fitted with: pass gamma")
        gamma = value_fn.gamma
    gamma = _check_gamma(gamma)
    if reward_scale is None:
        reward_scale = float(getattr(value_fn, "reward_scale", 1.0))
    check_arg("reward_scale", reward_scale, lo=0.0, lo_open=True)
    v = predict_values(value_fn, dataset.observations)
    nv = predict_values(value_fn, dataset.next_observations)
    raw = gae(dataset.rewards * reward_scale, v, nv, dataset.terminals, dataset.timeouts, gamma, cfg.lam)
    labels, factor = normalize_advantages(raw, cfg.normalize, cfg.adv_scale)
    return AEDataset(dataset=dataset, advantages=labels.astype(np.float32), raw_advantages=raw, values=v,
                     gamma=gamma, lam=float(cfg.lam), reward_scale=float(reward_scale),
                     normalize=cfg.normalize, adv_factor=factor)
