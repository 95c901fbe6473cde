"""Implicit Q-Learning: the three losses by hand, the clipped advantage weights, one network per term,
Polyak targets, determinism and learning on a fixed batch."""
import numpy as np
import pytest
import torch

from cgm_lite.agents.iql import IQL
from cgm_lite.config import IQLConfig, MDIConfig
from cgm_lite.data.transitions import TransitionSampler
from tests.toys import ACT, OBS, linear, mlp_cfg, run_updates, state_dicts_equal, toy_dataset, transition_batch

pytestmark = pytest.mark.usefixtures("one_thread")


def test_shapes_and_structure(float64):
    torch.manual_seed(0)
    m = IQL(mlp_cfg(hidden=8, n_layers=3))
    b = transition_batch(6)
    assert m.value(b.states).shape == (6,)
    q1, q2 = m.q(b.states, b.actions)
    assert q1.shape == q2.shape == (6,) and not torch.equal(q1, q2)  # two different critics
    a = m.act(b.states, b.cond)
    assert a.shape == (6, ACT) and (a.abs() < 1).all() and torch.equal(a, m.act(b.states))
    # the targets start as copies of the critics and take no gradient
    for on, tg in ((m.q1, m.q1_target), (m.q2, m.q2_target)):
        for p, pt in zip(on.parameters(), tg.parameters()):
            assert torch.equal(p, pt) and pt is not p and not pt.requires_grad
    assert [mod.in_features for mod in m.q1 if isinstance(mod, torch.nn.Linear)][0] == OBS + ACT
    assert sum(isinstance(mod, torch.nn.Linear) for mod in m.v) == 4  # 3 hidden layers + the output
    parts = m.losses(b)
    assert set(parts) == {"v", "q", "policy", "weight_mean"} and all(v.dim() == 0 for v in parts.values())
    assert m.loss(b).item() == pytest.approx((parts["v"] + parts["q"] + parts["policy"]).item(), rel=1e-12)


def hand_made(iql_cfg: IQLConfig, seed: int = 0):
    """An IQL whose V and Q networks are linear with known weights; the losses recomputed with numpy."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    m = IQL(mlp_cfg(hidden=8), iql_cfg)
    w = {k: rng.normal(size=d) for k, d in (("v", OBS), ("q1", OBS + ACT), ("q2", OBS + ACT),
                                             ("q1t", OBS + ACT), ("q2t", OBS + ACT))}
    bias = {"v": 0.1, "q1": -0.2, "q2": 0.3, "q1t": 0.5, "q2t": 0.4}
    m.v, m.q1, m.q2 = linear(OBS, w["v"], bias["v"]), linear(OBS + ACT, w["q1"], bias["q1"]), \
        linear(OBS + ACT, w["q2"], bias["q2"])
    m.q1_target = linear(OBS + ACT, w["q1t"], bias["q1t"]).requires_grad_(False)
    m.q2_target = linear(OBS + ACT, w["q2t"], bias["q2t"]).requires_grad_(False)
    batch = transition_batch(16, seed=seed)
    s, a, r = batch.states.numpy(), batch.actions.numpy(), batch.rewards.numpy()
    s2, d = batch.next_states.numpy(), batch.terminals.numpy()
    sa = np.concatenate([s, a], axis=1)
    lin = lambda x, k: x @ w[k] + bias[k]  # noqa: E731
    c = iql_cfg
    v = lin(s, "v")
    adv = np.minimum(lin(sa, "q1t"), lin(sa, "q2t")) - v
    loss_v = np.mean(np.where(adv < 0, 1 - c.expectile, c.expectile) * adv ** 2)
    y = r + c.gamma * (1 - d) * lin(s2, "v")
    loss_q = 0.5 * (np.mean((lin(sa, "q1") - y) ** 2) + np.mean((lin(sa, "q2") - y) ** 2))
    raw = np.exp(c.beta * adv)
    weights = np.minimum(raw, c.max_weight)
    pi = m.policy(batch.states).detach().numpy()
    loss_pi = np.mean(weights * ((pi - a) ** 2).sum(1))
    return m, batch, {"v": loss_v, "q": loss_q, "policy": loss_pi, "weight_mean": weights.mean()}, raw


@pytest.mark.parametrize("cfg", [IQLConfig(), IQLConfig(expectile=0.9, beta=1.0, gamma=0.5, max_weight=2.0)])
def test_losses_by_hand(float64, cfg):
    m, batch, want, raw = hand_made(cfg)
    got = {k: v.item() for k, v in m.losses(batch).items()}
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-10), k
    assert m.loss(batch).item() == pytest.approx(want["v"] + want["q"] + want["policy"], rel=1e-10)


def test_weights_clip_at_max_weight(float64):
    cfg = IQLConfig(max_weight=3.0)
    m, batch, want, raw = hand_made(cfg)
    assert (raw > 3.0).any() and (raw < 3.0).any()  # the case has weights on both sides of the clip
    got = m.losses(batch)["weight_mean"].item()
    assert got == pytest.approx(np.minimum(raw, 3.0).mean(), rel=1e-10)
    assert got < raw.mean()  # the clip lowered the mean
    # with a clip above every weight, nothing is clipped
    m2, batch2, _, raw2 = hand_made(IQLConfig(max_weight=10 * float(raw.max())))
    assert m2.losses(batch2)["weight_mean"].item() == pytest.approx(raw2.mean(), rel=1e-10)


def test_each_term_trains_only_its_network(float64):
    torch.manual_seed(1)
    m = IQL(mlp_cfg(hidden=8))
    batch = transition_batch(8)
    owners = {"v": m.v, "q": torch.nn.ModuleList([m.q1, m.q2]), "policy": m.policy}
    for term, owner in owners.items():
        m.zero_grad(set_to_none=True)
        m.losses(batch)[term].backward()
        mine = {id(p) for p in owner.parameters()}
        for name, p in m.named_parameters():
            if id(p) in mine:
                assert p.grad is not None and p.grad.abs().sum() > 0, (term, name)
            else:
                assert p.grad is None, (term, name)


def test_polyak_moves_the_targets_by_tau(float64):
    torch.manual_seed(2)
    m = IQL(mlp_cfg(hidden=8), IQLConfig(tau=0.25))
    with torch.no_grad():
        for p in list(m.q1.parameters()) + list(m.q2.parameters()):
            p.add_(torch.randn_like(p))  # the critics moved away from their targets
    before = {k: v.clone() for k, v in m.state_dict().items()}
    m.after_update()
    after = m.state_dict()
    for k in before:
        if "_target." in k:
            online = before[k.replace("_target", "")]
            torch.testing.assert_close(after[k], 0.75 * before[k] + 0.25 * online, rtol=1e-12, atol=1e-12)
            assert not torch.equal(after[k], before[k])
        else:
            assert torch.equal(after[k], before[k]), k  # only the targets move


def _run(seed, ds, steps=4):
    torch.manual_seed(seed)
    m = IQL(mlp_cfg(hidden=16))
    return run_updates(m, TransitionSampler(ds, seed=seed), steps)


def test_deterministic_under_a_seed():
    ds = toy_dataset(200)
    a, b = _run(0, ds), _run(0, ds)
    assert state_dicts_equal(a, b)
    assert not state_dicts_equal(a, _run(1, ds))
    # the updates moved the targets too (after_update ran)
    torch.manual_seed(0)
    fresh = IQL(mlp_cfg(hidden=16))
    assert not torch.equal(a.q1_target[0].weight, fresh.q1_target[0].weight)


def test_updates_lower_the_loss_on_a_fixed_batch():
    torch.manual_seed(3)
    m = IQL(mlp_cfg(hidden=32))
    batch = transition_batch(32, dtype=torch.float32)
    first = {k: v.item() for k, v in m.losses(batch).items()}
    run_updates(m, batch, 100, lr=3e-3, weight_decay=0.0)  # update_step: the Polyak targets move too
    last = {k: v.item() for k, v in m.losses(batch).items()}
    # seeds 0-2 reach 0.02-0.08 of the first values
    assert last["v"] < 0.2 * first["v"] and last["q"] < 0.2 * first["q"]
    assert last["policy"] < 0.5 * first["policy"]
    assert m.loss(batch).item() < 0.2 * (first["v"] + first["q"] + first["policy"])


def test_bad_config():
    with pytest.raises(ValueError, match="cfg must be an MLPConfig, got MDIConfig"):
        IQL(MDIConfig(obs_dim=3, act_dim=2))
    for kw, match in (({"expectile": 1.0}, "expectile"), ({"beta": -1.0}, "beta"),
                      ({"max_weight": 0.0}, "max_weight"), ({"tau": 0.0}, "tau"), ({"gamma": 1.5}, "gamma"),
                      ({"reward_scale": "d4rl"}, r"reward_scale must be a number > 0.0 \(or 'act'\)")):
        with pytest.raises(ValueError, match=match):
            IQLConfig(**kw)
    assert IQLConfig().reward_scale == "act" and IQLConfig(reward_scale=2.0).reward_scale == 2.0
    assert (IQLConfig().expectile, IQLConfig().beta, IQLConfig().max_weight) == (0.7, 3.0, 100.0)
