"""Conservative Q-Learning: the tanh-Gaussian actor's log-density, the frozen critics in the actor's loss,
the slower actor learning rate, the losses on a hand-made case, Polyak targets, determinism, learning."""
import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from cgm_lite.agents.cql import CQL, LOG_STD_MAX, LOG_STD_MIN, TanhGaussianActor, frozen, init_corl
from cgm_lite.config import CQLConfig, MDIConfig, TrainConfig
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.experiments.train import make_optimizer, update_step
from tests.toys import ACT, OBS, linear, mlp_cfg, run_updates, state_dicts_equal, toy_dataset, transition_batch

pytestmark = pytest.mark.usefixtures("one_thread")


def set_head(actor: TanhGaussianActor, mu, log_std):
    """Make the actor's output layer ignore the state: mu and log_std become these constants."""
    last = actor.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor(list(mu) + list(log_std)))


# ----------------------------------------------------------------------------- the actor

def test_actor_log_prob_is_the_change_of_variables(float64):
    """log pi(a|s) = log N(atanh a; mu, sigma) - sum log(1 - a^2), against torch's TanhTransform."""
    torch.manual_seed(0)
    actor = TanhGaussianActor(mlp_cfg(hidden=8))
    s = torch.randn(64, OBS)
    a, logp = actor(s)
    assert a.shape == (64, ACT) and logp.shape == (64,) and (a.abs() < 1).all()
    mu, log_std = actor.net(s).chunk(2, dim=-1)
    ref = TransformedDistribution(Normal(mu, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()), [TanhTransform()])
    want = ref.log_prob(a).sum(-1)
    # the actor adds 1e-6 inside log(1 - a^2) for stability: a difference of ~1e-6 / (1 - a^2) per dimension
    torch.testing.assert_close(logp, want.detach(), rtol=0, atol=1e-3)
    assert (logp - want).abs().mean() < 1e-4
    # the density of other actions is not the returned one (the check can tell them apart)
    assert not torch.allclose(ref.log_prob(a.flip(0)).sum(-1), logp, atol=1e-2)


@pytest.mark.parametrize("mu, log_std, std", [((0.3, -0.5), (0.0, -1.0), (1.0, math.exp(-1.0))),
                                              ((0.0, 0.1), (5.0, -30.0), (math.exp(LOG_STD_MAX),
                                                                        math.exp(LOG_STD_MIN)))])
def test_actor_by_hand_with_constant_outputs(float64, mu, log_std, std):
    """A state-independent head: u = atanh(a) is N(mu, std) with std clamped to [e^-20, e^2], and the
    log-density is log N(u) - log(1 - a^2) written out by hand."""
    torch.manual_seed(1)
    actor = TanhGaussianActor(mlp_cfg(hidden=8))
    set_head(actor, mu, log_std)
    a, logp = actor(torch.randn(4000, OBS))
    torch.testing.assert_close(actor.deterministic(torch.randn(3, OBS)), torch.tanh(torch.tensor([mu] * 3)))
    u = torch.atanh(a.clamp(-1 + 1e-12, 1 - 1e-12))
    mu_t, std_t = torch.tensor(mu), torch.tensor(std)
    if std[0] < 5:  # std e^2 saturates tanh too often to recover u; the clamp shows in the density below
        np.testing.assert_allclose(u.mean(0)[0].item(), mu[0], atol=4 * std[0] / math.sqrt(4000))
        np.testing.assert_allclose(u.std(0)[0].item(), std[0], rtol=0.05)
    lo = a.abs().max(-1).values < 0.999  # away from the box edges, where atanh loses digits
    z = (u - mu_t) / std_t
    by_hand = (-0.5 * z ** 2 - torch.log(std_t) - 0.5 * math.log(2 * math.pi)).sum(-1) \
        - torch.log1p(-a.double() ** 2).sum(-1).float()  # change of variables, without the 1e-6 fudge
    torch.testing.assert_close(logp[lo], by_hand[lo], rtol=1e-4, atol=1e-4)


def test_actor_n_samples_per_state():
    torch.manual_seed(2)
    actor = TanhGaussianActor(mlp_cfg(hidden=8))
    s = torch.randn(3, OBS)
    a, logp = actor(s, n=7)
    assert a.shape == (3, 7, ACT) and logp.shape == (3, 7)
    assert torch.unique(a[:, :, 0]).numel() == 21  # independent draws, not one draw repeated
    det = actor.deterministic(s)
    assert det.shape == (3, ACT) and torch.equal(det, torch.tanh(actor.net(s).chunk(2, -1)[0]))


# ----------------------------------------------------------------------------- the critics held fixed

def test_frozen_stops_the_critics_gradient_and_restores_the_flags():
    torch.manual_seed(3)
    m = CQL(mlp_cfg(hidden=8))
    m.q2[0].bias.requires_grad_(False)  # a flag that was already off stays off
    batch = transition_batch(8, dtype=torch.float32)
    m.losses(batch)["policy"].backward()
    critics = list(m.q1.parameters()) + list(m.q2.parameters())
    assert all(p.grad is None for p in critics)          # L_pi trains no critic ...
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in m.actor.parameters())  # ... the actor
    assert m.log_alpha.grad is None                       # the temperature is detached in L_pi
    assert [p.requires_grad for p in critics] == [p is not m.q2[0].bias for p in critics]  # restored
    # without the context manager the same computation would reach the critics
    m.zero_grad(set_to_none=True)
    new_a, _ = m.actor(batch.states)
    (-torch.minimum(m._q(m.q1, batch.states, new_a), m._q(m.q2, batch.states, new_a)).mean()).backward()
    assert any(p.grad is not None for p in critics)
    # an exception inside the block still restores the flags
    with pytest.raises(RuntimeError):
        with frozen(m.q1):
            assert not any(p.requires_grad for p in m.q1.parameters())
            raise RuntimeError
    assert all(p.requires_grad for p in m.q1.parameters())


def test_each_term_trains_only_its_parameters():
    torch.manual_seed(4)
    m = CQL(mlp_cfg(hidden=8))
    batch = transition_batch(8, dtype=torch.float32)
    owners = {"q": list(m.q1.parameters()) + list(m.q2.parameters()), "policy": list(m.actor.parameters()),
              "alpha": [m.log_alpha]}
    for term, mine in owners.items():
        m.zero_grad(set_to_none=True)
        torch.manual_seed(5)
        m.losses(batch)[term].backward()
        ids = {id(p) for p in mine}
        for name, p in m.named_parameters():
            assert (p.grad is not None) == (id(p) in ids), (term, name)


def test_optimizer_groups_slow_the_actor_and_temperature():
    m = CQL(mlp_cfg(hidden=8), CQLConfig(policy_lr_scale=0.1))
    opt, _ = make_optimizer(m, TrainConfig(lr=3e-4, warmup_steps=0))
    lrs = [g["lr"] for g in opt.param_groups]
    assert lrs == [pytest.approx(3e-4), pytest.approx(3e-5)]
    ids = [{id(p) for p in g["params"]} for g in opt.param_groups]
    assert ids[0] == {id(p) for p in list(m.q1.parameters()) + list(m.q2.parameters())}
    assert ids[1] == {id(p) for p in m.actor.parameters()} | {id(m.log_alpha)}
    # every trainable parameter once; the Polyak targets are not optimised
    trainable = {id(p) for p in m.parameters() if p.requires_grad}
    assert ids[0] | ids[1] == trainable and not ids[0] & ids[1]
    # a warm-up scales both groups alike
    opt, _ = make_optimizer(CQL(mlp_cfg(hidden=8), CQLConfig(policy_lr_scale=0.5)),
                            TrainConfig(lr=1e-3, warmup_steps=4))
    assert [g["lr"] for g in opt.param_groups] == [pytest.approx(2.5e-4), pytest.approx(1.25e-4)]


# ----------------------------------------------------------------------------- the losses

@pytest.mark.parametrize("temperature", [1.0, 0.5])
def test_losses_on_a_hand_made_case(float64, temperature):
    """Constant critics c_i, constant targets, and an actor so narrow (std e^-20) that its log-density is
    ~ +38 per state: in the log-sum-exp only the n uniform actions count, each Q = c_i with density
    0.5^A, so the gap is T log(n exp((c_i + A log 2) / T)) - c_i = A log 2 + T log n for both critics."""
    n, alpha, gamma = 5, 2.0, 0.9
    torch.manual_seed(6)
    m = CQL(mlp_cfg(hidden=8), CQLConfig(alpha=alpha, n_actions=n, temperature=temperature, gamma=gamma))
    c = {"q1": 0.7, "q2": -0.4, "q1_target": 1.5, "q2_target": 2.0}
    for name, value in c.items():
        setattr(m, name, linear(OBS + ACT, np.zeros(OBS + ACT), value))
    set_head(m.actor, [0.0] * ACT, [-30.0] * ACT)
    with torch.no_grad():
        m.log_alpha.fill_(-50.0)  # e^-50 x log pi: nothing next to the Q values
    batch = transition_batch(16)
    r, d = batch.rewards.numpy(), batch.terminals.numpy()
    y = r + gamma * (1 - d) * min(c["q1_target"], c["q2_target"])
    gap = ACT * math.log(2.0) + temperature * math.log(n)
    want_q = sum(np.mean((c[k] - y) ** 2) + alpha * gap for k in ("q1", "q2"))
    torch.manual_seed(11)
    parts = m.losses(batch)
    assert set(parts) == {"q", "policy", "alpha", "cql_gap", "entropy_temperature"}
    assert parts["cql_gap"].item() == pytest.approx(gap, rel=1e-9)
    assert parts["q"].item() == pytest.approx(want_q, rel=1e-9)
    assert parts["policy"].item() == pytest.approx(-min(c["q1"], c["q2"]), abs=1e-15)
    assert parts["entropy_temperature"].item() == pytest.approx(math.exp(-50.0))
    torch.manual_seed(11)  # the same samples: loss() is the sum of the three terms
    total = m.loss(batch).item()
    assert total == pytest.approx((parts["q"] + parts["policy"] + parts["alpha"]).item(), rel=1e-9)


def test_alpha_zero_leaves_the_td_loss(float64):
    """alpha = 0: L_Q is the TD error of the two critics alone, whatever the sampled actions."""
    torch.manual_seed(7)
    m = CQL(mlp_cfg(hidden=8), CQLConfig(alpha=0.0))
    for name, value in {"q1": 0.2, "q2": 0.1, "q1_target": -1.0, "q2_target": 3.0}.items():
        setattr(m, name, linear(OBS + ACT, np.zeros(OBS + ACT), value))
    batch = transition_batch(8)
    y = batch.rewards.numpy() + 0.99 * (1 - batch.terminals.numpy()) * (-1.0)
    assert m.losses(batch)["q"].item() == pytest.approx(np.mean((0.2 - y) ** 2) + np.mean((0.1 - y) ** 2),
                                                          rel=1e-10)


def test_polyak_moves_the_targets_by_tau(float64):
    torch.manual_seed(8)
    m = CQL(mlp_cfg(hidden=8), CQLConfig(tau=0.1))
    with torch.no_grad():
        for p in list(m.q1.parameters()) + list(m.q2.parameters()):
            p.add_(torch.randn_like(p))
    before = {k: v.clone() for k, v in m.state_dict().items()}
    m.after_update()
    after = m.state_dict()
    for k in before:
        if "_target." in k:
            torch.testing.assert_close(after[k], 0.9 * before[k] + 0.1 * before[k.replace("_target", "")],
                                       rtol=1e-12, atol=1e-12)
            assert not torch.equal(after[k], before[k])
        else:
            assert torch.equal(after[k], before[k]), k


def test_act_is_the_deterministic_actor():
    torch.manual_seed(9)
    m = CQL(mlp_cfg(hidden=8))
    s = torch.randn(5, OBS)
    a = m.act(s, torch.zeros(5))
    assert a.shape == (5, ACT) and torch.equal(a, m.actor.deterministic(s)) and torch.equal(a, m.act(s))


def _run(seed, ds, steps=3):
    torch.manual_seed(seed)
    m = CQL(mlp_cfg(hidden=16), CQLConfig(n_actions=4))
    return run_updates(m, TransitionSampler(ds, seed=seed), steps)


def test_deterministic_under_a_seed():
    ds = toy_dataset(200)
    a = _run(0, ds)
    assert state_dicts_equal(a, _run(0, ds))
    assert not state_dicts_equal(a, _run(1, ds))


def test_updates_lower_the_critic_loss_on_a_fixed_batch():
    """The critic loss at a fixed sampling seed, before and after 60 updates: its TD part and its
    conservative gap both fall (the gap has a floor near A log 2 + log 3n, so the total falls less)."""
    torch.manual_seed(10)
    m = CQL(mlp_cfg(hidden=32), CQLConfig(n_actions=4))
    batch = transition_batch(32, dtype=torch.float32)
    tcfg = TrainConfig(lr=3e-3, warmup_steps=0, grad_clip=None, weight_decay=0.0)
    opt, sched = make_optimizer(m, tcfg)

    def critic_loss():
        torch.manual_seed(123)
        with torch.no_grad():
            p = m.losses(batch)
        q, gap = p["q"].item(), p["cql_gap"].item()
        return q, q - 2 * m.cql.alpha * gap, gap  # total, TD part, gap (the mean of the two critics')

    first = critic_loss()
    for _ in range(60):
        update_step(m, batch, opt, sched, tcfg)
    last = critic_loss()
    # seeds 0-3: TD 0.55-0.65 of its first value, the gap down by ~0.5, the total by ~13 %
    assert last[0] < 0.95 * first[0] and last[1] < 0.8 * first[1] and last[2] < first[2] - 0.2


def test_corl_init_by_hand():
    """cql.init = "corl": each critic's hidden weights orthogonal with gain sqrt(2) (W^T W = 2 I for a tall
    layer, W W^T = 2 I for a wide one), its output a row of norm 1e-2, every critic bias 0, the targets
    copies of the critics; the actor's output layer tiny, its bias 0 on the means and -1 on the log-stds,
    so a new policy's std before the tanh is about e^-1 where PyTorch's default gives about 1."""
    torch.manual_seed(0)
    cfg = mlp_cfg(hidden=32, n_layers=3)
    m = CQL(cfg, CQLConfig(init="corl"))
    for q, q_t in ((m.q1, m.q1_target), (m.q2, m.q2_target)):
        lins = [l for l in q if isinstance(l, torch.nn.Linear)]
        assert len(lins) == 4
        first = lins[0].weight  # 32 x (OBS + ACT): tall, orthonormal columns x sqrt(2)
        assert torch.allclose(first.T @ first, 2.0 * torch.eye(first.shape[1]), atol=1e-5)
        for lin in lins[1:3]:   # 32 x 32
            assert torch.allclose(lin.weight @ lin.weight.T, 2.0 * torch.eye(32), atol=1e-5)
        assert lins[-1].weight.norm().item() == pytest.approx(1e-2, rel=1e-5)
        assert all(torch.count_nonzero(l.bias) == 0 for l in lins)
        assert state_dicts_equal(q, q_t)
    out = m.actor.net[-1]
    bound = 1e-2 * math.sqrt(6.0 / (out.in_features + out.out_features))  # Xavier-uniform's limit
    assert out.weight.abs().max().item() <= bound
    assert out.bias.tolist() == [0.0] * ACT + [-1.0] * ACT
    s = torch.randn(256, OBS)
    mu, log_std = m.actor.net(s).chunk(2, dim=-1)
    assert mu.abs().max().item() < 0.05 and (log_std + 1.0).abs().max().item() < 0.05
    torch.manual_seed(0)
    d = CQL(cfg)  # PyTorch's default: outputs of order 0.1-1, not pinned to (0, -1)
    assert d.actor.net(s).chunk(2, dim=-1)[1].add(1.0).abs().max().item() > 0.2
    a = TanhGaussianActor(cfg)
    init_corl(a, [])   # the actor alone: the critics' list may be empty
    assert a.net[-1].bias.tolist() == [0.0] * ACT + [-1.0] * ACT


def test_bad_config():
    with pytest.raises(ValueError, match="cfg must be an MLPConfig, got MDIConfig"):
        CQL(MDIConfig(obs_dim=3, act_dim=2))
    for kw, match in (({"alpha": -1.0}, "alpha"), ({"n_actions": 0}, "n_actions"),
                      ({"temperature": 0.0}, "temperature"), ({"policy_lr_scale": 0.0}, "policy_lr_scale"),
                      ({"tau": 1.5}, "tau"), ({"reward_scale": 0}, "reward_scale"), ({"init": "xavier"}, "init")):
        with pytest.raises(ValueError, match=match):
            CQLConfig(**kw)
    d = CQLConfig()
    assert (d.alpha, d.n_actions, d.policy_lr_scale, d.reward_scale, d.init) == (10.0, 10, 0.1, 1.0, "pytorch")
    assert CQLConfig(reward_scale="act").reward_scale == "act"
