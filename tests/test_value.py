"""Expectile loss and expectiles, the observation normaliser, Polyak averaging, value fitting."""
import numpy as np
import pytest
import torch

from cgm_lite.advantage import expectile as E
from cgm_lite.advantage import value as V
from cgm_lite.config import ValueConfig, preset
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer


pytestmark = pytest.mark.usefixtures("one_thread")


def one_step_dataset(rewards, obs=None, seed=0):
    """Every transition is its own one-step episode ending in a terminal: V(s) = expectile of r at s."""
    n = len(rewards)
    obs = np.zeros((n, 2), np.float32) if obs is None else obs
    return OfflineDataset(observations=obs, actions=np.zeros((n, 1)), rewards=rewards,
                          next_observations=obs, terminals=np.ones(n, bool), timeouts=np.zeros(n, bool))


# ----------------------------------------------------------------------------- expectile

def test_expectile_loss_values_numpy_and_torch():
    u = np.array([2.0, -2.0, 0.0])
    np.testing.assert_allclose(E.expectile_loss(u, 0.7), [2.8, 1.2, 0.0])
    t = E.expectile_loss(torch.tensor(u), 0.7)
    assert isinstance(t, torch.Tensor)
    np.testing.assert_allclose(t.numpy(), [2.8, 1.2, 0.0])
    # sigma = 0.5 is half the squared error
    np.testing.assert_allclose(E.expectile_loss(u, 0.5), 0.5 * u ** 2)


@pytest.mark.parametrize("sigma", [0.0, 1.0, -0.2, 1.3, float("nan"), "0.5"])
def test_expectile_bad_sigma(sigma):
    with pytest.raises(ValueError, match=r"sigma must be a number in \(0\.0, 1\.0\) \(0\.5 = mean"):
        E.expectile_loss(np.ones(3), sigma)
    with pytest.raises(ValueError, match="sigma"):
        E.expectile(np.ones(3), sigma)
    with pytest.raises(ValueError, match="sigma"):
        ValueConfig(sigma=sigma)


def test_expectile_half_is_mean_and_high_sigma_approaches_max():
    x = np.random.default_rng(0).normal(size=2000)
    assert E.expectile(x, 0.5) == pytest.approx(x.mean(), abs=1e-12)
    e = [E.expectile(x, s) for s in (0.1, 0.5, 0.9, 0.99, 0.99999)]
    assert all(a < b for a, b in zip(e, e[1:]))
    assert x.max() - e[-1] < 0.05 * (x.max() - x.mean()) and e[-1] <= x.max()


@pytest.mark.parametrize("sigma", [0.2, 0.7, 0.98])
def test_expectile_is_the_minimiser(sigma):
    # first-order condition: sigma * sum_{x>=m} (x - m) = (1 - sigma) * sum_{x<m} (m - x)
    x = np.random.default_rng(1).exponential(size=500)
    m = E.expectile(x, sigma)
    up, down = x[x >= m] - m, m - x[x < m]
    assert sigma * up.sum() == pytest.approx((1 - sigma) * down.sum(), rel=1e-9)
    loss = lambda c: E.expectile_loss(x - c, sigma).mean()  # noqa: E731
    assert loss(m) < loss(m + 1e-3) and loss(m) < loss(m - 1e-3)


def test_grouped_expectile_equals_per_group():
    rng = np.random.default_rng(2)
    g = rng.integers(0, 5, 1000)
    x = rng.normal(size=1000) + g
    got = E.grouped_expectile(g, x, 0.8)
    np.testing.assert_allclose(got, [E.expectile(x[g == k], 0.8) for k in range(5)], rtol=1e-12)
    with pytest.raises(ValueError, match="equal length"):
        E.grouped_expectile(g[:3], x, 0.8)
    with pytest.raises(ValueError, match="non-finite"):
        E.grouped_expectile([0, 0], [1.0, np.nan], 0.8)


# ----------------------------------------------------------------------------- pieces

def test_obs_normalizer_statistics_and_roundtrip():
    rng = np.random.default_rng(3)
    obs = (rng.normal(size=(400, 3)) * [1, 10, 0] + [5, -2, 7]).astype(np.float32)
    ds = one_step_dataset(np.zeros(400), obs)
    norm = ObsNormalizer.from_dataset(ds)
    np.testing.assert_allclose(norm.mean.numpy(), obs.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.scale.numpy(), obs.std(0) + 1e-3, rtol=1e-4)
    z = norm(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(z, norm.transform(obs), rtol=1e-6)
    np.testing.assert_allclose(z[:, :2].mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(z[:, 2], 0, atol=1e-3)  # a constant feature stays finite (std + 1e-3)
    with pytest.raises(ValueError, match="3 features, the normaliser expects 4"):
        ObsNormalizer(np.zeros(4), np.ones(4))(torch.zeros(2, 3))


def test_polyak_update_is_eq5():
    torch.manual_seed(0)
    online, target = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [p.detach().clone() for p in target.parameters()]
    V.polyak_update(target, online, 0.1)
    for b, p_t, p in zip(before, target.parameters(), online.parameters()):
        torch.testing.assert_close(p_t, 0.9 * b + 0.1 * p)
    V.polyak_update(target, online, 1.0)  # tau = 1 copies
    for p_t, p in zip(target.parameters(), online.parameters()):
        torch.testing.assert_close(p_t, p)
    with pytest.raises(ValueError, match="tau"):
        V.polyak_update(target, online, 0.0)


def test_polyak_target_approaches_online_geometrically():
    online, target = torch.nn.Linear(1, 1, bias=False), torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        online.weight.fill_(1.0)
        target.weight.fill_(0.0)
    for _ in range(100):
        V.polyak_update(target, online, 0.05)
    assert target.weight.item() == pytest.approx(1 - 0.95 ** 100, rel=1e-5)


def test_value_targets_bootstrap_except_at_terminals():
    y = V.value_targets(torch.tensor([1.0, 1.0]), torch.tensor([10.0, 10.0]),
                        torch.tensor([False, True]), 0.9)
    torch.testing.assert_close(y, torch.tensor([10.0, 1.0]))


def test_act_reward_scale():
    obs = np.zeros((4, 1), np.float32)
    ds = OfflineDataset(observations=obs, actions=np.zeros((4, 1)), rewards=[1, 1, 5, 0],
                        next_observations=obs, terminals=[0, 1, 1, 0], timeouts=[0, 0, 0, 1])
    assert V.act_reward_scale(ds) == pytest.approx(1000 / 5)  # returns 2, 5, 0
    with pytest.raises(ValueError, match="reward_scale=1.0"):
        V.act_reward_scale(one_step_dataset(np.ones(4)))


def test_reward_scale_for_reads_act_as_the_datasets_and_a_number_as_itself():
    obs = np.zeros((4, 1), np.float32)
    ds = OfflineDataset(observations=obs, actions=np.zeros((4, 1)), rewards=[1, 1, 5, 0],
                        next_observations=obs, terminals=[0, 1, 1, 0], timeouts=[0, 0, 0, 1])
    assert V.reward_scale_for("act", ds) == pytest.approx(1000 / 5)  # returns 2, 5, 0
    assert V.reward_scale_for(1, ds) == 1.0 and isinstance(V.reward_scale_for(1, ds), float)
    assert V.reward_scale_for(0.25, ds) == 0.25


# ----------------------------------------------------------------------------- fitting

SMALL = dict(steps=400, batch_size=64, hidden=32, n_layers=2, lr=3e-3, reward_scale=1.0)


def small(**kw) -> ValueConfig:
    return ValueConfig(**(SMALL | kw))


@pytest.mark.parametrize("sigma", [0.5, 0.9])
def test_fit_value_learns_the_expectile_of_the_reward(sigma):
    r = np.tile([0.0, 1.0, 1.0, 4.0], 200)  # one state, four outcomes: V = their expectile
    fit = V.fit_value(one_step_dataset(r), small(sigma=sigma, tau=0.05, steps=1000, batch_size=512, lr=1e-3),
                      progress=False)
    v = fit.model.predict(np.zeros((1, 2)))[0]
    assert v == pytest.approx(E.expectile(r, sigma), abs=0.1)
    assert fit.losses.shape == (1000,)
    assert fit.losses[-100:].mean() < fit.losses[:10].mean()


def test_fit_value_bootstraps_through_a_chain():
    # a deterministic 3-step chain s0 -> s1 -> s2 -> terminal, reward 1 each: V = 1 + g + g^2, ...
    obs = np.eye(3, dtype=np.float32)[[0, 1, 2] * 100]
    nxt = np.eye(3, dtype=np.float32)[[1, 2, 2] * 100]
    ds = OfflineDataset(observations=obs, actions=np.zeros((300, 1)), rewards=np.ones(300),
                        next_observations=nxt, terminals=np.tile([0, 0, 1], 100).astype(bool),
                        timeouts=np.zeros(300, bool))
    fit = V.fit_value(ds, small(sigma=0.5, gamma=0.5, tau=0.05, steps=2000), progress=False)
    np.testing.assert_allclose(fit.model.predict(np.eye(3)), [1.75, 1.5, 1.0], atol=0.1)
    assert fit.model.gamma == 0.5 and fit.target.gamma == 0.5  # the fit records its discount


def test_fit_value_is_deterministic_under_a_seed():
    r = np.random.default_rng(0).normal(size=256)
    obs = np.random.default_rng(1).normal(size=(256, 2)).astype(np.float32)
    ds = one_step_dataset(r, obs)
    cfg = small(sigma=0.7, steps=50)
    a = V.fit_value(ds, cfg, seed=3, progress=False)
    b = V.fit_value(ds, cfg, seed=3, progress=False)
    c = V.fit_value(ds, cfg, seed=4, progress=False)
    np.testing.assert_array_equal(a.losses, b.losses)
    assert not np.array_equal(a.losses, c.losses)
    np.testing.assert_array_equal(a.model.predict(obs), b.model.predict(obs))


def test_fit_value_uses_act_reward_scale_and_a_given_normalizer():
    obs = np.zeros((4, 1), np.float32)
    ds = OfflineDataset(observations=obs, actions=np.zeros((4, 1)), rewards=[1, 1, 5, 0],
                        next_observations=obs, terminals=[0, 1, 1, 0], timeouts=[0, 0, 0, 1])
    norm = ObsNormalizer(np.full(1, 3.0), np.full(1, 2.0))
    fit = V.fit_value(ds, small(steps=2, reward_scale="act"), normalizer=norm, progress=False)
    assert fit.model.reward_scale == pytest.approx(1000 / 5)  # episode returns 2, 5, 0
    assert fit.model.normalizer is norm


def test_value_net_save_load_roundtrip(tmp_path):
    obs = (np.random.default_rng(0).normal(size=(64, 3)) * 5 + 2).astype(np.float32)
    ds = one_step_dataset(np.arange(64.0), obs)
    fit = V.fit_value(ds, small(sigma=0.5, steps=20, reward_scale=0.25, gamma=0.9), progress=False)
    path = fit.model.save(tmp_path / "v.pt")
    back = V.ValueNet.load(path)
    np.testing.assert_array_equal(back.predict(obs), fit.model.predict(obs))
    assert back.reward_scale == 0.25 and back.gamma == pytest.approx(0.9)
    torch.testing.assert_close(back.normalizer.mean, fit.model.normalizer.mean)
    from cgm_lite.advantage.predictor import Predictor
    with pytest.raises(ValueError, match="holds a 'value' model"):
        Predictor.load(path)


@pytest.mark.parametrize("kw, match", [
    (dict(sigma=1.0), "sigma"), (dict(gamma=0.0), "gamma"), (dict(steps=0), "steps"),
    (dict(batch_size=2.5), "batch_size must be a positive integer, got 2.5"),
    (dict(reward_scale=-1.0), "reward_scale"), (dict(reward_scale="d4rl"), "reward_scale"),
    (dict(tau=0.0), "tau"), (dict(lr=0.0), "lr"), (dict(weight_decay=-1e-4), "weight_decay"),
])
def test_fit_value_bad_input(kw, match):
    # bad settings are refused when the config is made, before any fitting
    with pytest.raises(ValueError, match=match):
        ValueConfig(**(dict(sigma=0.5, steps=1) | kw))
    with pytest.raises(ValueError, match="OfflineDataset"):
        V.fit_value(np.zeros(3), ValueConfig(steps=1))
    with pytest.raises(ValueError, match="cfg must be a ValueConfig"):
        V.fit_value(one_step_dataset(np.arange(4.0)), {"sigma": 0.5, "steps": 1})


def test_presets():
    paper, lesson = preset("paper").value, preset("lesson").value
    assert paper.steps == 200_000 and paper.tau == 5e-3 and paper.hidden == 256
    assert paper.n_layers == 3 and paper.gamma == 0.99 and lesson.steps <= 5000
    assert paper == ValueConfig()  # the dataclass defaults are the paper's settings


# ----------------------------------------------------------------------------- tabular

def test_tabular_values_chain_and_branch():
    # states 0 -> 1 -> terminal (r = 1, 1) and 0 -> 2 -> terminal (r = 0, 5): a branch at state 0
    s, s2 = [0, 1, 0, 2], [1, 3, 2, 3]
    r, term = [1.0, 1.0, 0.0, 5.0], [False, True, False, True]
    half = V.tabular_expectile_values(s, s2, r, term, 4, 0.5, gamma=0.9)
    np.testing.assert_allclose(half[:3], [0.5 * (1 + 0.9) + 0.5 * (0.9 * 5), 1.0, 5.0])
    high = V.tabular_expectile_values(s, s2, r, term, 4, 0.999, gamma=0.9)
    assert high[0] == pytest.approx(0.9 * 5, abs=0.01)  # the better branch
    assert high[3] == 0.0  # nothing leaves state 3
    with pytest.raises(ValueError, match="state ids"):
        V.tabular_expectile_values(s, [1, 9, 2, 3], r, term, 4, 0.5)


def test_polyak_steps_checker():
    from cgm_lite.exercises import value_fitting as X
    online, target = torch.nn.Linear(1, 1, bias=False), torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        online.weight.fill_(1.0)
        target.weight.fill_(0.0)
    k = 0
    while 1.0 - target.weight.item() > 0.1 + 1e-9:
        V.polyak_update(target, online, 5e-3)
        k += 1
    assert k == X.polyak_steps(5e-3, 0.9) == 460
    X.check_polyak_steps.strict(460)
    with pytest.raises(AssertionError, match="not quite"):
        X.check_polyak_steps.strict(200)


def test_fit_value_progress_bar_runs(capsys):
    fit = V.fit_value(one_step_dataset(np.arange(8.0)), small(sigma=0.5, steps=3), progress=True)
    assert len(fit.losses) == 3
    assert "fit V" in capsys.readouterr().err  # tqdm writes to stderr
