import numpy as np
import pytest
import torch

from cgm_lite.advantage.gae import returns_to_go
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.mdi.windows import WindowBatch, WindowSampler, episode_starts


def rtg(d, gamma=1.0):
    """The return-to-go column of a dataset (what DT's windows are conditioned on)."""
    return returns_to_go(d.rewards, d.terminals, d.timeouts, gamma)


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
    np.testing.assert_allclose(rtg(d), [3, 2, 1, 5, 4, 3, 2, 1, 2, 1])
    np.testing.assert_allclose(rtg(d, gamma=0.5)[:3], [1.75, 1.5, 1.0])
    with pytest.raises(ValueError, match="gamma"):
        rtg(d, gamma=1.5)


def test_episode_starts():
    assert episode_starts(toy_dataset()).tolist() == [0, 0, 0, 3, 3, 3, 3, 3, 8, 8]


def test_windows_are_left_padded_and_stay_in_one_episode():
    d = toy_dataset()
    cond = np.arange(10, dtype=np.float32) * 2
    s = WindowSampler(d, cond, context=4, normalizer=ObsNormalizer.identity(2))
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
    cond = rtg(d)
    s = WindowSampler(d, cond, context=3, seed=5)
    obs = d.observations.astype(np.float64)
    np.testing.assert_allclose(s.normalizer.mean.numpy(), obs.mean(0), rtol=1e-6)
    np.testing.assert_allclose(s.normalizer.scale.numpy(), obs.std(0) + 1e-3, rtol=1e-6)
    b = s.windows([5])
    by_hand = (obs[3:6] - obs.mean(0)) / (obs.std(0) + 1e-3)  # the dataset's z-scores
    np.testing.assert_allclose(b.states[0].numpy(), by_hand, atol=1e-5)
    # a given normaliser is the one used (e.g. the statistics V and c(s) were fitted with)
    norm = ObsNormalizer(np.array([1.0, 2.0]), np.array([2.0, 4.0]), eps=0.0)
    given = WindowSampler(d, cond, context=3, normalizer=norm)
    assert given.normalizer is norm
    np.testing.assert_allclose(given.windows([5]).states[0].numpy(), (obs[3:6] - [1, 2]) / [2, 4], atol=1e-6)
    first = WindowSampler(d, cond, context=3, seed=5).sample(16)
    again = WindowSampler(d, cond, context=3, seed=5).sample(16)
    other = WindowSampler(d, cond, context=3, seed=6).sample(16)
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
    with pytest.raises(ValueError, match="the normaliser takes 3 features, the dataset has 2"):
        WindowSampler(d, np.zeros(10), normalizer=ObsNormalizer.identity(3))
