"""GAE and return-to-go: analytic cases, the vectorised scan against the plain loop, relabelling."""
import numpy as np
import pytest

from cgm_lite.advantage import gae as G
from cgm_lite.config import GAEConfig
from cgm_lite.data.dataset import OfflineDataset
from tests.reference import reference_discounted_cumsum, reference_episode_ends, reference_gae


def random_episodes(n, seed, p_end=0.01):
    """Random rewards and values with random episode ends, half terminals, half timeouts; within an
    episode V(s'_t) = V(s_{t+1}) as in real data."""
    rng = np.random.default_rng(seed)
    r = rng.normal(size=n)
    v = rng.normal(size=n)
    ends = rng.random(n) < p_end
    term = ends & (rng.random(n) < 0.5)
    tout = ends & ~term
    nv = np.append(v[1:], rng.normal())
    nv[ends] = rng.normal(size=int(ends.sum()))  # s' after an episode end is not the next row's state
    return r, v, nv, term, tout


# ----------------------------------------------------------------------------- the scan

# The library has no small-input loop any more: the blocked scan runs for every n, so small n (one block
# of one step, padded last blocks: n = 5 -> 2 x 3 blocks, n = 17 -> 4 x 5) are checked as well as large.
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 9, 17, 100, 4096, 4097, 20_000, 123_457])
@pytest.mark.parametrize("discount", [0.0, 0.3 * 0.99, 0.95 * 0.99, 0.99, 1.0])
def test_discounted_cumsum_equals_loop(n, discount):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n)
    ends = rng.random(n) < (0.004 if n > 100 else 0.2)
    ends[-1] = True
    got = G.discounted_cumsum(x, discount, ends)
    want = reference_discounted_cumsum(x, discount, ends)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("n", range(1, 9))
def test_discounted_cumsum_every_end_pattern_of_short_sequences(n):
    # every placement of episode ends (the last step open or closed) on sequences of 1..8 steps
    x = np.random.default_rng(n).normal(size=n)
    for bits in range(2 ** n):
        ends = np.array([(bits >> i) & 1 for i in range(n)], dtype=bool)
        np.testing.assert_allclose(G.discounted_cumsum(x, 0.9, ends),
                                   reference_discounted_cumsum(x, 0.9, ends), rtol=1e-12, atol=1e-12,
                                   err_msg=f"ends={ends.astype(int).tolist()}")


def test_discounted_cumsum_hand_computed_small_cases():
    # n = 1: y = x; n = 2 without an end: y0 = x0 + d x1; with an end at 0: nothing flows back
    np.testing.assert_allclose(G.discounted_cumsum([3.0], 0.5, [False]), [3.0])
    np.testing.assert_allclose(G.discounted_cumsum([1.0, 2.0], 0.5, [False, True]), [2.0, 2.0])
    np.testing.assert_allclose(G.discounted_cumsum([1.0, 2.0], 0.5, [True, True]), [1.0, 2.0])
    np.testing.assert_allclose(G.discounted_cumsum([1.0, 2.0, 4.0], 0.5, [False, False, False]),
                               [1.0 + 1.0 + 1.0, 2.0 + 2.0, 4.0])
    assert G.discounted_cumsum(np.zeros(0), 0.5, np.zeros(0, bool)).shape == (0,)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 9, 16, 17, 100, 5000])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_discounted_cumsum_leaves_its_input_unchanged(n, dtype):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n).astype(dtype)
    ends = rng.random(n) < 0.1
    x_before, ends_before = x.copy(), ends.copy()
    for discount in (0.0, 0.5, 1.0):
        y = G.discounted_cumsum(x, discount, ends)
        assert y is not x
        np.testing.assert_array_equal(x, x_before)
        np.testing.assert_array_equal(ends, ends_before)


def test_discounted_cumsum_small_discount_long_episode_no_underflow_trouble():
    # one 200k-step episode with discount 1e-3: products underflow long before the block ends
    n = 200_000
    x = np.random.default_rng(0).normal(size=n)
    ends = np.zeros(n, bool)
    ends[-1] = True
    for d in (1e-3, 1e-30):
        np.testing.assert_allclose(G.discounted_cumsum(x, d, ends),
                                   reference_discounted_cumsum(x, d, ends), rtol=1e-12, atol=1e-12)


def test_discounted_cumsum_discount_one_without_ends_is_reverse_cumsum():
    x = np.arange(10_000, dtype=float)
    ends = np.zeros(10_000, bool)
    ends[-1] = True
    np.testing.assert_allclose(G.discounted_cumsum(x, 1.0, ends), np.cumsum(x[::-1])[::-1])


def test_discounted_cumsum_writes_into_out():
    x = np.random.default_rng(1).normal(size=10_000)
    ends = np.zeros(10_000, bool)
    want = reference_discounted_cumsum(x, 0.9, ends)
    out = x.copy()
    assert G.discounted_cumsum(out, 0.9, ends, out=out) is out
    np.testing.assert_allclose(out, want, rtol=1e-10, atol=1e-12)


# ----------------------------------------------------------------------------- GAE

@pytest.mark.parametrize("lam", [0.0, 0.3, 0.95, 1.0])
@pytest.mark.parametrize("n", [1, 2, 3, 17, 50, 30_000])
def test_gae_equals_reference_loop(lam, n):
    r, v, nv, term, tout = random_episodes(n, seed=int(lam * 100) + n, p_end=0.01 if n > 50 else 0.2)
    got = G.gae(r, v, nv, term, tout, 0.99, lam)
    want = reference_gae(r, v, nv, term, tout, 0.99, lam)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_gae_lambda_zero_is_td_error():
    r, v, nv, term, tout = random_episodes(1000, seed=3)
    td = r + 0.9 * (1 - term) * nv - v
    np.testing.assert_allclose(G.gae(r, v, nv, term, tout, 0.9, 0.0), td)


def test_gae_lambda_one_is_monte_carlo_return_minus_value():
    r, v, nv, term, tout = random_episodes(5000, seed=4, p_end=0.02)
    gamma = 0.97
    mc = G.returns_to_go(r, term, tout, gamma, bootstrap=nv)
    np.testing.assert_allclose(G.gae(r, v, nv, term, tout, gamma, 1.0), mc - v, rtol=1e-9, atol=1e-9)


def test_hand_computed_three_steps_with_terminal():
    # one episode of three steps that ends in a terminal: no bootstrap after the last step
    r = np.array([1.0, 2.0, 3.0])
    v = np.array([0.5, 1.0, 1.5])
    nv = np.array([1.0, 1.5, 9.0])  # 9.0 must be ignored (terminal)
    term = np.array([False, False, True])
    tout = np.zeros(3, bool)
    g, lam = 0.9, 0.5
    d2 = 3.0 - 1.5  # 1.5
    d1 = 2.0 + 0.9 * 1.5 - 1.0  # 2.35
    d0 = 1.0 + 0.9 * 1.0 - 0.5  # 1.4
    want = [d0 + 0.45 * d1 + 0.45 ** 2 * d2, d1 + 0.45 * d2, d2]
    np.testing.assert_allclose(G.gae(r, v, nv, term, tout, g, lam), want)
    np.testing.assert_allclose(reference_gae(r, v, nv, term, tout, g, lam), want)  # the reference too
    assert want[2] == pytest.approx(1.5)


def test_hand_computed_three_steps_with_timeout():
    # the same episode cut by the time limit: the last step bootstraps from V(s') = 9.0
    r = np.array([1.0, 2.0, 3.0])
    v = np.array([0.5, 1.0, 1.5])
    nv = np.array([1.0, 1.5, 9.0])
    term = np.zeros(3, bool)
    tout = np.array([False, False, True])
    d2 = 3.0 + 0.9 * 9.0 - 1.5  # 9.6
    d1, d0 = 2.35, 1.4
    want = [d0 + 0.45 * d1 + 0.45 ** 2 * d2, d1 + 0.45 * d2, d2]
    np.testing.assert_allclose(G.gae(r, v, nv, term, tout, 0.9, 0.5), want)
    np.testing.assert_allclose(reference_gae(r, v, nv, term, tout, 0.9, 0.5), want)


def test_reference_episode_ends_agrees_with_the_library():
    from cgm_lite.data.dataset import episode_ends
    _, _, _, term, tout = random_episodes(500, seed=6, p_end=0.05)
    np.testing.assert_array_equal(episode_ends(term, tout), reference_episode_ends(term, tout))
    assert episode_ends([False, True, False], [False, False, False]).tolist() == [False, True, True]


def test_gae_resets_at_episode_end():
    # two episodes: changing the second never changes the first (no leak backwards across the boundary)
    r, v, nv, term, tout = random_episodes(200, seed=5, p_end=0.0)
    tout[99] = True
    a = G.gae(r, v, nv, term, tout, 0.99, 0.95)
    r2 = r.copy()
    r2[100:] += 100.0
    b = G.gae(r2, v, nv, term, tout, 0.99, 0.95)
    np.testing.assert_array_equal(a[:100], b[:100])
    assert not np.allclose(a[100:], b[100:])


def test_gae_last_row_of_dataset_bootstraps():
    # the dataset's last transition is an episode end that is neither terminal nor timeout: bootstrap
    a = G.gae([1.0], [0.0], [10.0], [False], [False], 0.5, 1.0)
    assert a[0] == pytest.approx(6.0)


def test_returns_to_go_undiscounted_and_discounted():
    r = np.array([1.0, 1.0, 1.0, 2.0, 2.0])
    term = np.array([False, False, True, False, False])
    tout = np.array([False, False, False, False, True])
    np.testing.assert_allclose(G.returns_to_go(r, term, tout), [3, 2, 1, 4, 2])
    np.testing.assert_allclose(G.returns_to_go(r, term, tout, 0.5), [1.75, 1.5, 1, 3, 2])
    # bootstrap only past the timeout, not past the terminal
    np.testing.assert_allclose(G.returns_to_go(r, term, tout, 0.5, bootstrap=[9, 9, 9, 9, 8]),
                               [1.75, 1.5, 1, 3 + 0.25 * 8, 2 + 0.5 * 8])


@pytest.mark.parametrize("kw, match", [
    (dict(lam=-0.1), "lam"), (dict(lam=1.5), "lam"), (dict(lam=float("nan")), "lam"),
    (dict(gamma=0.0), "gamma"), (dict(gamma=1.01), "gamma"),
])
def test_gae_bad_hyperparameters(kw, match):
    r, v, nv, term, tout = random_episodes(10, seed=0)
    args = dict(gamma=0.99, lam=0.5) | kw
    with pytest.raises(ValueError, match=match):
        G.gae(r, v, nv, term, tout, **args)


def test_gae_bad_arrays():
    r, v, nv, term, tout = random_episodes(10, seed=0)
    with pytest.raises(ValueError, match="values has length 9"):
        G.gae(r, v[:9], nv, term, tout)
    with pytest.raises(ValueError, match="terminals"):
        G.gae(r, v, nv, term[:9], tout)
    bad = v.copy()
    bad[4] = np.nan
    with pytest.raises(ValueError, match="values holds a non-finite value .* at index 4"):
        G.gae(r, bad, nv, term, tout)
    both = term.copy()
    both[2] = tout[2] = True
    with pytest.raises(ValueError, match="both terminal and timeout"):
        G.gae(r, v, nv, both, tout)
    with pytest.raises(ValueError, match="booleans"):
        G.gae(r, v, nv, np.full(10, 2), tout)
    with pytest.raises(ValueError, match="rewards holds a non-finite"):
        G.returns_to_go(np.full(3, np.inf), [0, 0, 1], [0, 0, 0])


# ----------------------------------------------------------------------------- D^AE

def tiny_dataset():
    obs = np.arange(6, dtype=np.float32)[:, None]
    next_obs = obs + 1
    return OfflineDataset(observations=obs, actions=np.zeros((6, 1)), rewards=[1, 0, 2, 1, 1, 3],
                          next_observations=next_obs, terminals=[0, 0, 1, 0, 0, 0],
                          timeouts=[0, 0, 0, 0, 0, 1])


def test_relabel_matches_gae_and_normalises_like_act():
    ds = tiny_dataset()
    value_fn = lambda o: 0.5 * o[:, 0]  # noqa: E731
    d_ae = G.relabel(ds, value_fn, GAEConfig(lam=0.7, normalize="none"), gamma=0.9, reward_scale=2.0)
    raw = reference_gae(ds.rewards * 2.0, 0.5 * ds.observations[:, 0], 0.5 * ds.next_observations[:, 0],
                        ds.terminals, ds.timeouts, 0.9, 0.7)
    np.testing.assert_allclose(d_ae.advantages, raw, rtol=1e-6)
    assert (d_ae.gamma, d_ae.lam, d_ae.reward_scale, d_ae.normalize) == (0.9, 0.7, 2.0, "none")
    act = G.relabel(ds, value_fn, GAEConfig(lam=0.7, normalize="act"), gamma=0.9, reward_scale=2.0)
    nz = raw[raw != 0]
    np.testing.assert_allclose(act.advantages, raw / nz.std() * 2.0, rtol=1e-6)
    assert act.adv_factor == pytest.approx(2.0 / nz.std())
    # the factor after the division is GAEConfig.adv_scale
    act3 = G.relabel(ds, value_fn, GAEConfig(lam=0.7, adv_scale=3.0), gamma=0.9, reward_scale=2.0)
    np.testing.assert_allclose(act3.advantages, raw / nz.std() * 3.0, rtol=1e-6)
    # no mean-centring: signs are kept
    np.testing.assert_array_equal(np.sign(act.advantages), np.sign(raw))
    assert act.advantages.dtype == np.float32 and act.observations is ds.observations


def test_relabel_default_config_is_acts():
    ds = tiny_dataset()
    value_fn = lambda o: 0.5 * o[:, 0]  # noqa: E731
    raw = reference_gae(ds.rewards, 0.5 * ds.observations[:, 0], 0.5 * ds.next_observations[:, 0],
                        ds.terminals, ds.timeouts, 0.9, 0.0)  # lam = 0 (ACT's MuJoCo value)
    d_ae = G.relabel(ds, value_fn, gamma=0.9)
    nz = raw[raw != 0]
    np.testing.assert_allclose(d_ae.advantages, raw / nz.std() * 2.0, rtol=1e-6)
    assert d_ae.lam == 0.0 and d_ae.normalize == "act" and d_ae.reward_scale == 1.0


def test_relabel_uses_the_value_functions_reward_scale_and_gamma():
    class Fitted:
        reward_scale = 3.0
        gamma = 0.5

        def predict(self, o):
            return o[:, 0].astype(np.float64)
    ds = tiny_dataset()
    d_ae = G.relabel(ds, Fitted(), GAEConfig(lam=0.0, normalize="none"))
    want = ds.rewards * 3.0 + 0.5 * (~ds.terminals) * ds.next_observations[:, 0] - ds.observations[:, 0]
    np.testing.assert_allclose(d_ae.advantages, want, rtol=1e-6)
    assert d_ae.gamma == 0.5 and d_ae.reward_scale == 3.0
    # explicit arguments win over what the value function says
    d_ae = G.relabel(ds, Fitted(), GAEConfig(lam=0.0, normalize="none"), gamma=0.9, reward_scale=1.0)
    want = ds.rewards + 0.9 * (~ds.terminals) * ds.next_observations[:, 0] - ds.observations[:, 0]
    np.testing.assert_allclose(d_ae.advantages, want, rtol=1e-6)


def test_relabel_reads_gamma_from_a_fitted_value_net():
    from cgm_lite.advantage.value import fit_value
    from cgm_lite.config import ValueConfig
    ds = tiny_dataset()
    fit = fit_value(ds, ValueConfig(gamma=0.8, steps=2, batch_size=4, hidden=4, n_layers=1,
                                    reward_scale=2.0), progress=False)
    assert fit.model.gamma == pytest.approx(0.8)
    d_ae = G.relabel(ds, fit.model, GAEConfig(lam=0.5, normalize="none"))
    want = reference_gae(ds.rewards * 2.0, fit.model.predict(ds.observations),
                         fit.model.predict(ds.next_observations), ds.terminals, ds.timeouts, 0.8, 0.5)
    np.testing.assert_allclose(d_ae.raw_advantages, want, rtol=1e-6, atol=1e-6)
    assert d_ae.gamma == pytest.approx(0.8) and d_ae.reward_scale == pytest.approx(2.0)


def test_relabel_bad_input():
    ds = tiny_dataset()
    fn = lambda o: o[:, 0]  # noqa: E731
    with pytest.raises(ValueError, match="normalize must be one of 'act', 'none'"):
        GAEConfig(normalize="zscore")
    with pytest.raises(ValueError, match="lam"):
        GAEConfig(lam=2.0)
    with pytest.raises(ValueError, match="adv_scale"):
        GAEConfig(adv_scale=0.0)
    with pytest.raises(ValueError, match="cfg must be a GAEConfig"):
        G.relabel(ds, fn, {"lam": 0.5}, gamma=0.9)
    with pytest.raises(ValueError, match="pass gamma"):  # a plain callable does not know its discount
        G.relabel(ds, fn)
    with pytest.raises(ValueError, match="gamma"):
        G.relabel(ds, fn, gamma=1.5)
    with pytest.raises(ValueError, match="reward_scale"):
        G.relabel(ds, fn, gamma=0.9, reward_scale=0.0)
    with pytest.raises(ValueError, match="returned 1 values"):
        G.relabel(ds, lambda o: np.zeros(1), gamma=0.9)
    with pytest.raises(ValueError, match="dataset must be an OfflineDataset"):
        G.relabel({"observations": 1}, fn, gamma=0.9)
    with pytest.raises(ValueError, match="vary"):
        G.normalize_advantages(np.zeros(5))
    with pytest.raises(ValueError, match="normalize"):
        G.normalize_advantages(np.arange(5.0), "zscore")


# ----------------------------------------------------------------------------- the stitching toy

def test_crossing_toy_rtg_is_poisoned_and_ae_is_not():
    from cgm_lite.exercises.gae_relabelling import crossing_toy, toy_advantages
    toy = crossing_toy()
    d = toy.dataset
    rtg = G.returns_to_go(d.rewards, d.terminals, d.timeouts)
    t_right = [toy.label(t) for t in range(len(d))].index("S -> X")
    t_up = [toy.label(t) for t in range(len(d))].index("S -> Y1")
    assert rtg[t_right] == -11 and rtg[t_up] == 6  # return-to-go prefers the detour
    ae = toy_advantages(toy, lam=0.0, sigma=0.99)
    assert ae[t_right] > ae[t_up]  # the advantage prefers the short way (the stitch)
    assert toy_advantages(toy, lam=1.0)[t_right] < toy_advantages(toy, lam=1.0)[t_up]
    # relabel with the toy's exact value function gives the same labels
    d_ae = G.relabel(d, toy.value_fn(0.99), GAEConfig(lam=0.0, normalize="none"), gamma=0.99)
    np.testing.assert_allclose(d_ae.advantages, ae, rtol=1e-6)


def test_stitching_lambda_checker():
    from cgm_lite.exercises import gae_relabelling as E
    lam = E.stitching_lambda()
    toy = E.crossing_toy()
    right = [toy.label(t) for t in range(len(toy.state))].index("S -> X")
    up = [toy.label(t) for t in range(len(toy.state))].index("S -> Y1")
    below, above = E.toy_advantages(toy, lam - 1e-4), E.toy_advantages(toy, lam + 1e-4)
    assert below[right] > below[up] and above[right] < above[up]
    E.check_stitching_lambda.strict(lam + 5e-4)
    with pytest.raises(AssertionError, match="not quite"):
        E.check_stitching_lambda.strict(lam + 0.01)
