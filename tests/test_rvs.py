"""RvS-R: the average reward to go omega, the test-time target, and the policy pi(s, omega / scale)."""
import numpy as np
import pytest
import torch

from cgm_lite.agents.rvs import TARGET_QUANTILE, RvSPolicy, average_rewards_to_go, target_omega
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.transitions import TransitionSampler
from tests.toys import ACT, OBS, mlp_cfg, run_updates, state_dicts_equal, toy_dataset, transition_batch

pytestmark = pytest.mark.usefixtures("one_thread")


def three_episodes() -> OfflineDataset:
    """Rewards 1 2 3 | 4 5 | 6 0: a fall (terminal) at 2, a timeout at 4, the dataset's end at 6."""
    n = 7
    term = np.zeros(n, bool)
    term[2] = True
    tout = np.zeros(n, bool)
    tout[4] = True
    obs = np.arange(n * 2, dtype=np.float32).reshape(n, 2)
    return OfflineDataset(obs, np.zeros((n, 1)), [1, 2, 3, 4, 5, 6, 0], obs + 1, term, tout)


def test_average_rewards_to_go_by_hand():
    omega = average_rewards_to_go(three_episodes(), horizon=4)
    # (reward still to come in the episode) / (horizon - step within the episode)
    want = [(1 + 2 + 3) / 4, (2 + 3) / 3, 3 / 2, (4 + 5) / 4, 5 / 3, (6 + 0) / 4, 0 / 3]
    assert omega.dtype == np.float32 and omega.shape == (7,)
    np.testing.assert_allclose(omega, want, rtol=1e-6)
    # the MuJoCo horizon by default; a step at or past the horizon divides by 1
    np.testing.assert_allclose(average_rewards_to_go(three_episodes())[0], 6 / 1000, rtol=1e-6)
    np.testing.assert_allclose(average_rewards_to_go(three_episodes(), horizon=2)[2], 3 / 1, rtol=1e-6)


def test_average_rewards_to_go_one_long_episode():
    """An episode of constant reward c as long as the horizon: omega is c at every step (unlike a
    return-to-go)."""
    n = 10
    ds = OfflineDataset(np.zeros((n, 1)), np.zeros((n, 1)), np.full(n, 2.5), np.zeros((n, 1)),
                        np.zeros(n, bool), np.zeros(n, bool))
    np.testing.assert_allclose(average_rewards_to_go(ds, horizon=n), np.full(n, 2.5), rtol=1e-6)


def test_target_omega_is_a_quantile_of_the_episode_starts():
    ds = three_episodes()
    starts = np.array([6 / 4, 9 / 4, 6 / 4])  # omega at steps 0, 3, 5 with horizon 4
    assert target_omega(ds, 0.5, horizon=4) == pytest.approx(1.5)
    assert target_omega(ds, 1.0, horizon=4) == pytest.approx(2.25)
    # numpy's linear interpolation: sorted (1.5, 1.5, 2.25), position 0.9 * 2 = 1.8 -> 1.5 + 0.8 * 0.75
    assert TARGET_QUANTILE == 0.9
    assert target_omega(ds, horizon=4) == pytest.approx(1.5 + 0.8 * 0.75) == pytest.approx(np.quantile(starts, 0.9))


def test_policy_shapes_and_cond_scale():
    torch.manual_seed(0)
    pol = RvSPolicy(mlp_cfg(), cond_scale=4.0)
    first = [m for m in pol.net if isinstance(m, torch.nn.Linear)][0]
    assert first.in_features == OBS + 1  # the state and omega
    s, c = torch.randn(6, OBS), torch.randn(6)
    out = pol(s, c)
    assert out.shape == (6, ACT) and (out.abs() < 1).all()
    assert torch.equal(pol.act(s, c), out)
    # omega enters divided by cond_scale: the same weights with scale 1 and omega / 4 give the same actions
    plain = RvSPolicy(mlp_cfg(), cond_scale=1.0)
    plain.net.load_state_dict(pol.net.state_dict())
    torch.testing.assert_close(plain(s, c / 4.0), out, rtol=1e-6, atol=1e-7)
    assert not torch.allclose(plain(s, c), out)  # and omega matters
    # the scale is a buffer: saved with the weights
    assert "cond_scale" in pol.state_dict() and pol.state_dict()["cond_scale"].item() == 4.0
    plain.load_state_dict(pol.state_dict())
    assert plain.cond_scale.item() == 4.0 and torch.equal(plain(s, c), out)


def test_policy_input_by_hand():
    """One hidden layer: tanh(W2 relu(W1 [s, omega / scale] + b1) + b2) with numpy."""
    torch.manual_seed(1)
    pol = RvSPolicy(mlp_cfg(hidden=5, n_layers=1), cond_scale=2.0)
    s, c = torch.randn(3, OBS), torch.tensor([1.0, -2.0, 4.0])
    W1, b1 = pol.net[0].weight.detach().double().numpy(), pol.net[0].bias.detach().double().numpy()
    W2, b2 = pol.net[2].weight.detach().double().numpy(), pol.net[2].bias.detach().double().numpy()
    x = np.concatenate([s.double().numpy(), c.double().numpy()[:, None] / 2.0], axis=1)
    want = np.tanh(np.maximum(x @ W1.T + b1, 0) @ W2.T + b2)
    np.testing.assert_allclose(pol(s, c).detach().numpy(), want, rtol=1e-5, atol=1e-6)


def test_loss_by_hand_and_bad_input():
    torch.manual_seed(2)
    pol = RvSPolicy(mlp_cfg())
    batch = transition_batch(6, dtype=torch.float32)
    pred = pol(batch.states, batch.cond).detach().numpy()
    assert pol.loss(batch).item() == pytest.approx(np.mean((pred - batch.actions.numpy()) ** 2), rel=1e-6)
    with pytest.raises(ValueError, match="states must be a tensor"):
        pol(torch.zeros(2, OBS + 1), torch.zeros(2))
    with pytest.raises(ValueError, match="cfg must be an MLPConfig"):
        RvSPolicy({"obs_dim": OBS})


def _run(seed, ds, steps=5):
    torch.manual_seed(seed)
    pol = RvSPolicy(mlp_cfg(), cond_scale=2.0)
    return run_updates(pol, TransitionSampler(ds, seed=seed, cond=average_rewards_to_go(ds)), steps)


def test_deterministic_under_a_seed():
    ds = toy_dataset(200)
    assert state_dicts_equal(_run(0, ds), _run(0, ds))
    assert not state_dicts_equal(_run(0, ds), _run(1, ds))


def test_updates_lower_the_loss_on_a_fixed_batch():
    torch.manual_seed(3)
    pol = RvSPolicy(mlp_cfg(hidden=32))
    batch = transition_batch(16, dtype=torch.float32)
    first = pol.loss(batch).item()
    run_updates(pol, batch, 60, lr=3e-3, weight_decay=0.0)
    assert pol.loss(batch).item() < 0.3 * first
