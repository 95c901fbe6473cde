"""Offline loaders: tests write small files in the D4RL hdf5 and Minari formats themselves."""
import h5py
import numpy as np
import pytest

from cgm_lite.data.loaders import load_d4rl_hdf5, load_minari


def write_d4rl(path, n=12, obs_dim=11, with_next=True, drop=None):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    term = np.zeros(n, bool)
    term[4] = True
    tout = np.zeros(n, bool)
    tout[8] = True
    with h5py.File(path, "w") as f:
        f["observations"] = obs
        f["actions"] = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        f["rewards"] = np.arange(n, dtype=np.float32)
        f["terminals"] = term
        f["timeouts"] = tout
        f["infos/qpos"] = rng.normal(size=(n, 6))
        f["infos/qvel"] = rng.normal(size=(n, 6))
        if with_next:
            f["next_observations"] = rng.normal(size=(n, obs_dim)).astype(np.float32)
        if drop:
            del f[drop]
    return obs


def test_d4rl_file_with_next_observations(tmp_path):
    write_d4rl(tmp_path / "h.hdf5")
    ds = load_d4rl_hdf5(tmp_path / "h.hdf5", env_id="Hopper-v5")
    assert len(ds) == 12 and ds.qpos.shape == (12, 6)
    assert ds.terminals[4] and ds.timeouts[8]
    assert [(s.start, s.stop) for s in ds.episode_slices()] == [(0, 5), (5, 9), (9, 12)]


def test_d4rl_file_without_next_observations_drops_cut_transitions(tmp_path):
    obs = write_d4rl(tmp_path / "h.hdf5", with_next=False)
    ds = load_d4rl_hdf5(tmp_path / "h.hdf5")
    # row 8 (a timeout: its s' is unknown) and row 11 (file end, not terminal) are dropped
    assert len(ds) == 10
    np.testing.assert_array_equal(ds.rewards, [0, 1, 2, 3, 4, 5, 6, 7, 9, 10])
    np.testing.assert_array_equal(ds.next_observations[0], obs[1])
    assert ds.terminals[4] and ds.timeouts[7] and ds.timeouts[9]  # rows 7 and 10 now end their episodes


def test_d4rl_missing_key_is_named(tmp_path):
    write_d4rl(tmp_path / "h.hdf5", drop="rewards")
    with pytest.raises(ValueError, match="missing the key 'rewards'"):
        load_d4rl_hdf5(tmp_path / "h.hdf5")


def test_d4rl_nan_and_wrong_env(tmp_path):
    write_d4rl(tmp_path / "h.hdf5", obs_dim=7)
    with pytest.raises(ValueError, match="observations of size 7 .* Hopper-v5 has 11"):
        load_d4rl_hdf5(tmp_path / "h.hdf5", env_id="Hopper-v5")
    with h5py.File(tmp_path / "h.hdf5", "a") as f:
        a = f["actions"][()]
        a[3, 1] = np.nan
        f["actions"][...] = a
    with pytest.raises(ValueError, match=r"actions holds a non-finite value \(nan\) at index \(3, 1\)"):
        load_d4rl_hdf5(tmp_path / "h.hdf5")


def test_d4rl_not_hdf5(tmp_path):
    (tmp_path / "x.hdf5").write_text("hello")
    with pytest.raises(ValueError, match="not a readable hdf5 file"):
        load_d4rl_hdf5(tmp_path / "x.hdf5")


def test_minari_dataset_roundtrip(tmp_path, monkeypatch):
    """A real Minari dataset, written by minari itself (from episode buffers: no jax needed)."""
    import gymnasium as gym
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = gym.make("Hopper-v5", max_episode_steps=30)
    rng = np.random.default_rng(0)
    episodes = []
    for ep in range(3):
        obs = [env.reset(seed=ep)[0]]
        acts, rews, terms, truncs = [], [], [], []
        done = False
        while not done:
            a = rng.uniform(-1, 1, 3).astype(np.float32)
            o, r, term, trunc, _ = env.step(a)
            obs.append(o), acts.append(a), rews.append(r), terms.append(term), truncs.append(trunc)
            done = term or trunc
        episodes.append(EpisodeBuffer(id=ep, observations=np.array(obs), actions=np.array(acts),
                                      rewards=rews, terminations=terms, truncations=truncs, infos={}))
    minari.create_dataset_from_buffers("test/hopper/tiny-v0", episodes, env=env, algorithm_name="random",
                                       author="cgm_lite tests", author_email="none@example.org",
                                       code_permalink="-", description="test data")
    expected = sum(len(e.rewards) for e in episodes)
    for source in ("test/hopper/tiny-v0", tmp_path / "test" / "hopper" / "tiny-v0"):
        ds = load_minari(source)
        assert len(ds) == expected and ds.obs_dim == 11 and ds.env_id == "Hopper-v5"
        assert ds.episode_returns() == pytest.approx([sum(e.rewards) for e in episodes])
        assert (ds.terminals | ds.timeouts).sum() == 3
        np.testing.assert_allclose(ds.next_observations[0], episodes[0].observations[1], rtol=1e-6)
    with pytest.raises(ValueError, match="cannot open Minari dataset"):
        load_minari("test/hopper/none-v0")
