import numpy as np
import pytest

from cgm_lite.data.dataset import OfflineDataset, episode_ends


def make(n=10, terminals=(2,), timeouts=(5,), **kw):
    rng = np.random.default_rng(0)
    t = np.zeros(n, bool)
    t[list(terminals)] = True
    to = np.zeros(n, bool)
    to[list(timeouts)] = True
    args = dict(observations=rng.normal(size=(n, 3)), actions=rng.uniform(-1, 1, (n, 2)),
                rewards=np.ones(n), next_observations=rng.normal(size=(n, 3)), terminals=t, timeouts=to)
    args.update(kw)
    return OfflineDataset(**args)


def test_episode_structure():
    ds = make()
    assert [(s.start, s.stop) for s in ds.episode_slices()] == [(0, 3), (3, 6), (6, 10)]
    assert ds.episode_ids().tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 2]
    assert ds.episode_returns().tolist() == [3, 3, 4]
    assert ds.episode_lengths().tolist() == [3, 3, 4]
    assert ds.episode_ends[-1] and not ds.terminals[-1]  # the dataset's end closes the last episode


def test_summary_normalises_with_env():
    s = make(env_id="Hopper-v5").summary()
    assert s["episodes"] == 3 and s["transitions"] == 10
    assert s["normalized_mean"] == pytest.approx(100 * (10 / 3 + 20.272305) / (3234.3 + 20.272305))


def test_nan_is_reported_with_field_and_index():
    obs = np.zeros((10, 3))
    obs[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"observations holds a non-finite value \(nan\) at index \(4, 1\)"):
        make(observations=obs)
    r = np.ones(10)
    r[7] = np.inf
    with pytest.raises(ValueError, match=r"rewards .* index \(7,\)"):
        make(rewards=r)


def test_mismatched_lengths_and_double_marks_rejected():
    with pytest.raises(ValueError, match="actions has 9 rows"):
        make(actions=np.zeros((9, 2)))
    with pytest.raises(ValueError, match="both terminal and timeout"):
        make(terminals=(3,), timeouts=(3,))


def test_save_load_roundtrip_and_truncated_file(tmp_path):
    ds = make(env_id="Hopper-v5", qpos=np.zeros((10, 6)), qvel=np.zeros((10, 6)))
    p = ds.save(tmp_path / "d.npz")
    back = OfflineDataset.load(p)
    for k in ("observations", "actions", "rewards", "terminals", "timeouts", "qpos"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ds, k))
    assert back.env_id == "Hopper-v5"
    p.write_bytes(p.read_bytes()[:200])
    with pytest.raises(ValueError, match="not a readable dataset file"):
        OfflineDataset.load(p)


def test_subset_keeps_optional_fields():
    ds = make(qpos=np.arange(10.0)[:, None])
    sub = ds.subset(slice(3, 6))
    assert len(sub) == 3 and sub.qpos[:, 0].tolist() == [3, 4, 5]


def test_episode_ends_function():
    # a terminal, a timeout, and the last transition always closes the last episode
    assert episode_ends([0, 1, 0, 0, 0], [0, 0, 0, 1, 0]).tolist() == [False, True, False, True, True]
    assert episode_ends(np.zeros(0, bool), np.zeros(0, bool)).tolist() == []
    term = np.array([True, False])
    episode_ends(term, np.zeros(2, bool))
    assert term.tolist() == [True, False]  # the inputs are not modified
    with pytest.raises(ValueError, match="transition 1 is marked both terminal and timeout"):
        episode_ends([0, 1], [0, 1])
