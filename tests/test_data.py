"""Regenerated datasets: recipes, determinism, cache validation, bad input (small sizes, hopper)."""
import numpy as np
import pytest

import cgm_lite.data
from cgm_lite.data import regenerated as data
from cgm_lite.data.dataset import OfflineDataset


def test_package_reexports_only_the_loader():
    assert cgm_lite.data.load_dataset is data.load_dataset and cgm_lite.data.NAMES == data.NAMES
    assert set(cgm_lite.data.__all__) == {"load_dataset", "NAMES"}
    assert "hopper-medium-replay" in data.NAMES and len(data.LOCOMOTION_NAMES) == 15
    assert data.MAZE_NAMES == ("pointmaze-umaze", "pointmaze-umaze-dense", "pointmaze-medium",
                               "pointmaze-medium-dense", "pointmaze-large", "pointmaze-large-dense")
    assert data.ANTMAZE_NAMES == ("antmaze-umaze", "antmaze-umaze-diverse", "antmaze-medium-play",
                                  "antmaze-medium-diverse")
    assert data.NAMES == data.LOCOMOTION_NAMES + data.MAZE_NAMES + data.ANTMAZE_NAMES


@pytest.fixture()
def cache(tmp_path):
    return tmp_path / "cache"


def test_unknown_name_lists_valid_names_and_suggests():
    with pytest.raises(ValueError, match=r"Did you mean 'hopper-medium-replay'\?.*Valid names: hopper-random"):
        data.load_dataset("hopper-medium-replya")


@pytest.mark.parametrize("size", [0, -5, 1_000_001, 2.5, True])
def test_bad_size(size, cache):
    with pytest.raises(ValueError, match="size must be"):
        data.load_dataset("hopper-random", size=size, cache_dir=cache)


def test_generation_is_deterministic_and_d4rl_shaped(cache):
    a = data.load_dataset("hopper-random", size=1500, cache_dir=cache, progress=False)
    b = data.generate("hopper-random", size=1500, progress=False)
    c = data.generate("hopper-random", size=1500, seed=1, progress=False)
    assert len(a) == 1500 and a.obs_dim == 11 and a.act_dim == 3 and a.qpos.shape == (1500, 6)
    np.testing.assert_array_equal(a.observations, b.observations)
    np.testing.assert_array_equal(a.actions, b.actions)
    assert not np.array_equal(a.actions, c.actions)
    # within an episode, s' of one transition is s of the next, and qpos replays the observation
    ends = a.episode_ends
    np.testing.assert_allclose(a.next_observations[:-1][~ends[:-1]], a.observations[1:][~ends[:-1]])
    np.testing.assert_allclose(a.qpos[:, 1:], a.observations[:, :5], atol=1e-6)
    assert a.terminals.sum() > 0 and not (a.terminals & a.timeouts).any()


def test_medium_replay_follows_training_history(cache):
    rec = data.recipe("hopper-medium-replay", size=3000)
    assert rec["segments"][0][0] == "uniform" and sum(n for _, n in rec["segments"]) == 3000
    steps = [int(p.split("step_")[1][:7]) for p, _ in rec["segments"][1:]]
    assert steps == sorted(steps)
    me = data.recipe("hopper-medium-expert", size=1001)["segments"]
    assert [n for _, n in me] == [501, 500]


def test_corrupt_cache_is_detected_and_regenerated(cache):
    ds = data.load_dataset("hopper-random", size=800, cache_dir=cache, progress=False)
    path = data.cache_path("hopper-random", 800, cache_dir=cache)
    path.write_bytes(path.read_bytes()[:1000])  # truncate
    with pytest.warns(UserWarning, match="unusable"):
        again = data.load_dataset("hopper-random", size=800, cache_dir=cache, progress=False)
    np.testing.assert_array_equal(again.observations, ds.observations)
    assert OfflineDataset.load(path).observations.shape == (800, 11)  # the file was replaced


def test_cache_file_with_nan_is_not_used(cache):
    ds = data.load_dataset("hopper-random", size=600, cache_dir=cache, progress=False)
    path = data.cache_path("hopper-random", 600, cache_dir=cache)
    ds.rewards[5] = np.nan
    arrays = {k: getattr(ds, k) for k in ("observations", "actions", "rewards", "next_observations",
                                          "terminals", "timeouts")}
    np.savez(path, **arrays)
    with pytest.warns(UserWarning, match=r"rewards holds a non-finite value \(nan\) at index \(5,\)"):
        data.load_dataset("hopper-random", size=600, cache_dir=cache, progress=False)


def test_observation_size_must_match_env():
    rng = np.random.default_rng(0)
    ds = OfflineDataset(rng.normal(size=(5, 7)), np.zeros((5, 3)), np.zeros(5), rng.normal(size=(5, 7)),
                        np.zeros(5, bool), np.zeros(5, bool), env_id="Hopper-v5")
    with pytest.raises(ValueError, match="observations of size 7 .* Hopper-v5 has 11"):
        data.check_env_shapes(ds)


def test_cli_reports_bad_name_without_traceback():
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "cgm_lite", "datasets", "info", "walker-medium"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "error: unknown dataset 'walker-medium'" in p.stderr
    assert "Traceback" not in p.stderr


def test_expert_start_is_where_the_recipe_puts_the_expert_part():
    from tests.toys import toy_dataset
    ds = toy_dataset(100)
    ds.name, ds.meta = "hopper-medium-expert", {"segments": [["m.npz", 60], ["e.npz", 40]]}
    assert data.expert_start(ds) == 60
    ds.name = "hopper-medium-replay"
    with pytest.raises(ValueError, match="hopper-medium-replay is a medium-replay dataset: only a medium-expert"):
        data.expert_start(ds)
