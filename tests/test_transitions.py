"""Transition batches for the MLP agents: normalised states, scaled rewards, float terminals, the
conditioning column, the seeded generator, bad input."""
import numpy as np
import pytest
import torch

from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.data.transitions import TransitionBatch, TransitionSampler
from tests.toys import toy_dataset


@pytest.fixture(scope="module")
def ds():
    return toy_dataset(120, episode=30)


def test_batch_at_an_index_by_hand(ds):
    norm = ObsNormalizer(np.full(ds.obs_dim, 0.5), np.full(ds.obs_dim, 2.0), eps=0.0)
    cond = np.arange(len(ds), dtype=np.float64) * 0.25
    sp = TransitionSampler(ds, seed=0, normalizer=norm, reward_scale=3.0, cond=cond)
    idx = np.array([0, 29, 29, 57, 119])
    b = sp.batch(idx)
    assert isinstance(b, TransitionBatch) and len(b) == 5
    np.testing.assert_allclose(b.states.numpy(), (ds.observations[idx] - 0.5) / 2.0, rtol=1e-6)
    np.testing.assert_allclose(b.states.numpy(), norm.transform(ds.observations[idx]), rtol=0, atol=0)
    np.testing.assert_allclose(b.next_states.numpy(), norm.transform(ds.next_observations[idx]), rtol=0, atol=0)
    np.testing.assert_array_equal(b.actions.numpy(), ds.actions[idx])
    np.testing.assert_allclose(b.rewards.numpy(), ds.rewards[idx] * 3.0, rtol=1e-6)
    assert b.terminals.dtype == torch.float32 and b.terminals.tolist() == [0.0, 1.0, 1.0, 0.0, 1.0]
    np.testing.assert_allclose(b.cond.numpy(), cond[idx], rtol=1e-6)
    for name in ("states", "actions", "rewards", "next_states", "cond"):
        assert getattr(b, name).dtype == torch.float32, name
    assert b.states.shape == (5, ds.obs_dim) and b.actions.shape == (5, ds.act_dim) and b.rewards.shape == (5,)


def test_defaults_are_the_datasets_statistics_and_no_conditioning(ds):
    sp = TransitionSampler(ds)
    b = sp.batch(np.arange(len(ds)))
    want = ObsNormalizer.from_dataset(ds).transform(ds.observations)
    np.testing.assert_allclose(b.states.numpy(), want, rtol=1e-6, atol=1e-6)
    assert torch.equal(b.cond, torch.zeros(len(ds))) and torch.equal(b.rewards, torch.from_numpy(ds.rewards))
    assert len(sp) == len(ds)


def test_sampling_is_seeded_and_uniform(ds):
    a, b, c = TransitionSampler(ds, seed=3), TransitionSampler(ds, seed=3), TransitionSampler(ds, seed=4)
    xa, xb, xc = a.sample(64), b.sample(64), c.sample(64)
    assert torch.equal(xa.states, xb.states) and torch.equal(xa.rewards, xb.rewards)
    assert not torch.equal(xa.states, xc.states)
    assert not torch.equal(xa.states, a.sample(64).states)  # the generator advances
    # the indices are the generator's: the same draws by hand
    idx = np.random.default_rng(3).integers(0, len(ds), size=64)
    assert torch.equal(xa.actions, torch.from_numpy(ds.actions[idx]))
    # restoring the generator's state replays the batch (what a checkpoint does)
    state = a.rng.bit_generator.state
    x1 = a.sample(8)
    a.rng.bit_generator.state = state
    assert torch.equal(a.sample(8).states, x1.states)
    # every transition is reachable
    big = TransitionSampler(ds, seed=0)
    seen = set()
    for _ in range(20):
        seen |= set(map(tuple, big.sample(64).actions.numpy().round(6).tolist()))
    assert len(seen) == len(ds)


def test_to_moves_every_field(ds):
    b = TransitionSampler(ds).sample(4).to("cpu")
    assert isinstance(b, TransitionBatch) and all(t.device.type == "cpu" for t in vars(b).values())


@pytest.mark.parametrize("kw, match", [
    ({"cond": np.zeros(5)}, r"cond must hold one finite value per transition \(120\)"),
    ({"cond": np.r_[np.zeros(119), np.nan]}, "cond must hold one finite value"),
    ({"cond": np.r_[np.zeros(119), np.inf]}, "cond must hold one finite value"),
    ({"reward_scale": 0.0}, "reward_scale must be a number > 0.0"),
    ({"reward_scale": -1.0}, "reward_scale"),
    ({"normalizer": ObsNormalizer.identity(3)}, "the normaliser takes 3 features, the dataset has 5"),
])
def test_bad_input(ds, kw, match):
    with pytest.raises(ValueError, match=match):
        TransitionSampler(ds, **kw)


def test_bad_dataset_and_batch_size(ds):
    with pytest.raises(ValueError, match="dataset must be an OfflineDataset, got dict"):
        TransitionSampler({"observations": np.zeros((3, 2))})
    sp = TransitionSampler(ds)
    for bad in (0, 2.5, -1):
        with pytest.raises(ValueError, match="batch_size must be a positive integer"):
            sp.sample(bad)
