import numpy as np
import pytest
import torch

from cgm_lite.dataset import OfflineDataset
from cgm_lite.windows import WindowBatch, WindowSampler, episode_starts, returns_to_go


def toy_dataset(lengths=(3, 5, 2), obs_dim=2, act_dim=1):
    """Episodes of the given lengths; observation row i = (i, 10 i), action i = i / 100, reward 1."""
    n = sum(lengths)
    obs = np.stack([np.arange(n), 10 * np.arange(n)], 1).astype(np.float32)[:, :obs_dim]
    ends = np.cumsum(lengths) - 1
    terminals = np.zeros(n, bool)
    timeouts = np.zeros(n, bool)
    terminals[ends[0]] = True                 # a fall
    timeouts[ends[1:-1]] = True               # a time limit; the last episode ends with the dataset
    return OfflineDataset(observations=obs, actions=(np.arange(n) / 100).reshape(n, 1).astype(np.float32),
                          rewards=np.ones(n, np.float32), next_observations=obs + 1, terminals=terminals,
                          timeouts=timeouts)


def test_returns_to_go_known_values():
    d = toy_dataset()
    np.testing.assert_allclose(returns_to_go(d), [3, 2, 1, 5, 4, 3, 2, 1, 2, 1])
    np.testing.assert_allclose(returns_to_go(d, gamma=0.5)[:3], [1.75, 1.5, 1.0])
    with pytest.raises(ValueError, match="gamma"):
        returns_to_go(d, gamma=1.5)


def test_episode_starts():
    assert episode_starts(toy_dataset()).tolist() == [0, 0, 0, 3, 3, 3, 3, 3, 8, 8]


def test_windows_are_left_padded_and_stay_in_one_episode():
    d = toy_dataset()
    cond = np.arange(10, dtype=np.float32) * 2
    s = WindowSampler(d, cond, context=4, normalize_states=False)
    b = s.windows([0, 2, 6, 9])
    assert isinstance(b, WindowBatch) and len(b) == 4
    assert b.states.shape == (4, 4, 2) and b.actions.shape == (4, 4, 1)
    assert b.mask.tolist() == [[False, False, False, True], [False, True, True, True],
                               [True, True, True, True], [False, False, True, True]]
    assert b.index.tolist() == [[-1, -1, -1, 0], [-1, 0, 1, 2], [3, 4, 5, 6], [-1, -1, 8, 9]]
    assert b.timesteps.tolist() == [[0, 0, 0, 0], [0, 0, 1, 2], [0, 1, 2, 3], [0, 0, 0, 1]]
    assert b.states[2, :, 0].tolist() == [3, 4, 5, 6]          # observations aligned with the index
    assert b.cond[3].tolist() == [0, 0, 16, 18]                # the conditioning column too
    np.testing.assert_allclose(b.actions[1, :, 0].numpy(), [0, 0, 0.01, 0.02], atol=1e-7)
    assert (b.states[~b.mask] == 0).all() and (b.actions[~b.mask] == 0).all()
    assert b.mask.dtype == torch.bool and b.timesteps.dtype == torch.int64


def test_normalisation_and_sampling_are_seeded():
    d = toy_dataset()
    rtg = returns_to_go(d)
    s = WindowSampler(d, rtg, context=3, seed=5)
    obs = d.observations
    np.testing.assert_allclose(s.state_mean, obs.mean(0))
    np.testing.assert_allclose(s.state_std, obs.std(0) + 1e-3)
    b = s.windows([5])
    np.testing.assert_allclose(b.states[0].numpy(), s.normalize(obs[3:6]), atol=1e-6)
    first = WindowSampler(d, rtg, context=3, seed=5).sample(16)
    again = WindowSampler(d, rtg, context=3, seed=5).sample(16)
    other = WindowSampler(d, rtg, context=3, seed=6).sample(16)
    assert torch.equal(first.index, again.index) and torch.equal(first.states, again.states)
    assert not torch.equal(first.index, other.index)
    ends = first.index[:, -1]
    assert (ends >= 0).all()                                   # the last step of a window is real
    assert first.to("cpu").states.shape == (16, 3, 2)


def test_sampling_covers_every_transition():
    d = toy_dataset()
    s = WindowSampler(d, np.zeros(10), context=2, seed=0)
    assert set(s.sample(500).index[:, -1].tolist()) == set(range(10))


def test_bad_input():
    d = toy_dataset()
    with pytest.raises(ValueError, match="cond"):
        WindowSampler(d, np.zeros(9))
    with pytest.raises(ValueError, match="non-finite"):
        WindowSampler(d, np.array([0.0] * 9 + [np.nan]))
    with pytest.raises(ValueError, match="context"):
        WindowSampler(d, np.zeros(10), context=0)
    with pytest.raises(ValueError, match="dataset"):
        WindowSampler({"observations": 1}, np.zeros(10))
    s = WindowSampler(d, np.zeros(10))
    with pytest.raises(ValueError, match="ends"):
        s.windows([10])
    with pytest.raises(ValueError, match="batch_size"):
        s.sample(0)
    with pytest.raises(ValueError, match="state_mean"):
        WindowSampler(d, np.zeros(10), state_mean=np.zeros(3), state_std=np.ones(3))
