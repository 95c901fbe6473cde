"""Checkers for the exercises of notebook 02 (value fitting): the expectile loss (Eq. 4), one value
update with its Polyak target (Eq. 4-5), and how fast a Polyak target follows (Eq. 5).

Each compares the student's answer with the library's on several inputs and names the likely mistakes:
for the loss, the two sides swapped, |u| for u^2, a mean for the elementwise loss, a weight without the
absolute value; for the update, a target from the online network, a bootstrap through a terminal, the
Polyak step reversed or left out, a gradient that flows into the target, gradients not cleared; for the
Polyak count, stopping one update early or late, covering 10 % of the way instead of 90 %, the lesson's
faster rate, and the 1/tau rule of thumb instead of the count.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import torch

from cgm_lite.advantage.expectile import expectile_loss
from cgm_lite.advantage.value import ValueNet, polyak_update, value_update
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.exercises.answers import call, checker, close, compare, resolve


# ----------------------------------------------------------------------------- the expectile loss (Eq. 4)

def expectile_mistakes(u, sigma: float) -> list:
    """(output, hint) of the likely wrong versions of L_sigma(u) on ``u`` (numpy)."""
    neg = (u < 0).astype(np.float64)
    return [(np.abs((1 - sigma) - neg) * u ** 2, "the two sides are swapped: a residual u > 0 (target above "
                                                 "the prediction) weighs sigma, one below weighs 1 - sigma"),
            (np.abs(sigma - neg) * np.abs(u), "the loss is squared: |sigma - 1(u < 0)| * u**2, not * |u| "
                                              "(that is the quantile loss)"),
            ((sigma - neg) * u ** 2, "the weight needs its absolute value: sigma - 1 is negative for u < 0"),
            (np.full_like(u, np.mean(np.abs(sigma - neg) * u ** 2)),
             "return the loss of every element (same shape as u); the mean over a batch comes later")]


@checker
def check_expectile_loss(fn) -> None:
    """Exercise 02.1: ``fn(u, sigma)`` -> L_sigma(u) elementwise, for numpy arrays and torch tensors."""
    rng = np.random.default_rng(0)
    for shape, sigma in [((9,), 0.9), ((3, 4), 0.1), ((5,), 0.5), ((2, 3, 2), 0.7)]:
        u = rng.normal(size=shape) * 2
        u.flat[0] = 0.0  # the residual 0 has loss 0 on either side
        case = f"u of shape {shape}, sigma {sigma}"
        got = call(fn, u.copy(), sigma, what="expectile_loss")
        compare(got, expectile_loss(u, sigma), case, expectile_mistakes(u, sigma))
    t = torch.tensor(rng.normal(size=(4, 3)), requires_grad=True)
    stay = ("on a torch tensor the loss must stay a tensor (fit_value differentiates it): use abs(...) and "
            "** 2, which work on both, and (u < 0) * 1.0 for the indicator")
    try:
        got = call(fn, t, 0.8, what="expectile_loss on a torch tensor")
    except AssertionError as e:
        raise AssertionError(f"{e}; {stay}" if " raised " in str(e) else str(e)) from None
    if not isinstance(got, torch.Tensor):
        raise AssertionError(stay)
    compare(got, expectile_loss(t.detach(), 0.8), "a torch tensor (4, 3), sigma 0.8",
            expectile_mistakes(t.detach().numpy(), 0.8))
    if not got.requires_grad:
        raise AssertionError("the loss of a tensor that requires grad must carry the gradient (no .numpy(), "
                             "no .detach() inside)")
    print("Correct: L_sigma(u) = |sigma - 1(u < 0)| u^2, elementwise, on numpy arrays and torch tensors.")


# ----------------------------------------------------------------------------- one value update (Eq. 4-5)

def _value_nets(obs_dim: int, seed: int):
    torch.manual_seed(seed)
    norm = ObsNormalizer(np.zeros(obs_dim, np.float32), np.ones(obs_dim, np.float32))
    V = ValueNet(norm, hidden=16, n_layers=2)
    target = copy.deepcopy(V).requires_grad_(False)
    with torch.no_grad():  # a target that lags behind: as after some updates
        for p in target.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return V, target


def _batch(n: int, obs_dim: int, seed: int, terminal_share: float):
    g = torch.Generator().manual_seed(seed)
    obs, next_obs = torch.randn(n, obs_dim, generator=g), torch.randn(n, obs_dim, generator=g)
    rewards = torch.randn(n, generator=g)
    terminals = torch.rand(n, generator=g) < terminal_share
    terminals[0] = True
    return obs, rewards, next_obs, terminals


def _stale_optimizer(V):
    """SGD on ``V`` with gradients left over, as an earlier update's backward() leaves them."""
    opt = torch.optim.SGD(V.parameters(), lr=0.1)
    for p in V.parameters():
        p.grad = torch.ones_like(p)
    return opt


def value_update_mistakes(V0, T0, batch, gamma, sigma, tau) -> dict:
    """(V after, target after, hint) of the likely wrong updates, from copies of ``V0`` and ``T0``."""
    obs, rewards, next_obs, terminals = batch

    def variant(bootstrap_terminal, polyak, zero_grad=True, detach=True, online_target=False):
        V, T = copy.deepcopy(V0), copy.deepcopy(T0)
        opt = _stale_optimizer(V)
        nxt = (V if online_target else T)(next_obs)
        nxt = nxt.detach() if detach else nxt
        keep = torch.ones_like(nxt) if bootstrap_terminal else (~terminals).to(nxt.dtype)
        y = rewards + gamma * keep * nxt
        loss = expectile_loss(y - V(obs), sigma).mean()
        if zero_grad:
            opt.zero_grad()
        loss.backward()
        opt.step()
        if polyak == "ok":
            polyak_update(T, V, tau)
        elif polyak == "reversed":
            polyak_update(T, V, 1 - tau)
        return V, T

    return {"online": (*variant(False, "ok", online_target=True, detach=True),
                       "the target y must use the target network V_target(s'), not the online V(s'): that "
                       "is what keeps the regression from chasing itself (Eq. 4)"),
            "through": (*variant(False, "ok", online_target=True, detach=False),
                        "y must come from the target network, with no gradient: compute it under "
                        "torch.no_grad() from V_target(s')"),
            "terminal": (*variant(True, "ok"),
                         "no bootstrap after a terminal: y = r + gamma * (1 - terminal) * V_target(s') "
                         "(a fall has no future; a timeout keeps it)"),
            "reversed": (*variant(False, "reversed"),
                         "the Polyak step is reversed: the target moves a share tau towards the online "
                         "network, target <- (1 - tau) target + tau online (Eq. 5)"),
            "no_polyak": (*variant(False, "none"),
                          "the target network did not move: end the update with the Polyak step, "
                          "value.polyak_update(target, model, tau) (Eq. 5)"),
            "zero_grad": (*variant(False, "ok", zero_grad=False),
                          "clear the gradients before backward() (opt.zero_grad()): they add up across "
                          "updates otherwise")}


def _same_weights(a, b) -> bool:
    return all(close(x, y, atol=1e-6, rtol=1e-5) for x, y in zip(a.parameters(), b.parameters()))


@checker
def check_value_update(fn) -> None:
    """Exercise 02.2: ``fn(model, target, opt, observations, rewards, next_observations, terminals, gamma,
    sigma, tau)`` -> the batch loss, after one update of ``model`` and one Polyak step of ``target``."""
    for seed, (n, obs_dim, sigma, tau) in enumerate([(32, 4, 0.5, 0.05), (16, 3, 0.9, 0.2), (8, 5, 0.7, 0.5)]):
        case = f"a batch of {n} transitions ({int(0.25 * n)}+ of them terminal), sigma {sigma}, tau {tau}"
        V0, T0 = _value_nets(obs_dim, seed)
        batch = _batch(n, obs_dim, seed, 0.25)
        V_ref, T_ref = copy.deepcopy(V0), copy.deepcopy(T0)
        want = value_update(V_ref, T_ref, _stale_optimizer(V_ref), *batch, 0.99, sigma, tau)
        V, T = copy.deepcopy(V0), copy.deepcopy(T0)
        got = call(fn, V, T, _stale_optimizer(V), *batch, 0.99, sigma, tau, what="value_update")
        if _same_weights(V, V_ref) and _same_weights(T, T_ref):
            compare(got, want, case + " (the returned loss)",
                    [(want * n, "return the batch mean of the expectile loss, not its sum")])
            continue
        for V_bad, T_bad, hint in value_update_mistakes(V0, T0, batch, 0.99, sigma, tau).values():
            if _same_weights(V, V_bad) and _same_weights(T, T_bad):
                raise AssertionError(f"for {case}: {hint}")
        which = "the online network" if not _same_weights(V, V_ref) else "the target network"
        raise AssertionError(f"for {case}, {which} ends with other weights than the library's value_update "
                             "(check y, the mean loss, the optimiser step and the Polyak step, in that order)")
    print("Correct: y from the target network without gradient, no bootstrap after a terminal, one step of "
          "the mean expectile loss, then target <- (1 - tau) target + tau online.")


# ----------------------------------------------------------------------------- a Polyak target's lag (Eq. 5)


def polyak_steps(tau: float = 5e-3, fraction: float = 0.9) -> int:
    """Updates until a Polyak target has covered ``fraction`` of the way to a frozen online network:
    after k updates the remaining gap is (1 - tau)^k, so k = ceil(log(1 - fraction) / log(1 - tau))."""
    return math.ceil(math.log(1 - fraction) / math.log(1 - tau))


@checker
def check_polyak_steps(answer, tau: float = 5e-3, fraction: float = 0.9) -> None:
    """``answer``: the number of updates, or a function that returns it."""
    answer = resolve(answer)
    expected = polyak_steps(tau, fraction)
    if answer == expected:
        print(f"Correct: {expected} updates. With tau = {tau} the target averages the online network over "
              f"roughly the last 1/tau = {1 / tau:.0f} updates, which keeps the bootstrapped targets steady.")
        return
    if abs(answer - expected) == 1:
        hint = ("one update off: stop as soon as the gap is at most (1 - fraction) of the start, checking "
                "after each call of polyak_update (< versus <=, or checking before the update)")
    elif answer == polyak_steps(tau, 1 - fraction):
        hint = f"that covers {100 * (1 - fraction):.0f}% of the way; the question asks for {100 * fraction:.0f}%"
    elif answer == polyak_steps(0.05, fraction):
        hint = "that is the lesson's faster rate tau = 0.05; the question uses ACT's tau = 5e-3"
    elif answer == round(1 / tau):
        hint = ("1/tau is the averaging window, not the count: the gap shrinks by (1 - tau) per update, "
                "so count the updates until (1 - tau)^k <= 1 - fraction")
    else:
        hint = ("count the calls of polyak_update until |target - online| <= (1 - fraction) * the "
                "starting gap; each call keeps a share (1 - tau) of the gap")
    raise AssertionError(f"not quite: you found {answer}; {hint}")
