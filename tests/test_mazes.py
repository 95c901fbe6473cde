"""PointMaze datasets (cgm_lite/data/mazes.py): the planner, the controller, the stream and its rewards."""
import numpy as np
import pytest

from cgm_lite.data import load_dataset, mazes

TOY = [[1, 1, 1, 1],
       [1, 0, 0, 1],
       [1, 1, 0, 1],
       [1, 1, 1, 1]]
UMAZE = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]


def test_bfs_distances_by_hand():
    d = mazes.bfs_distances(TOY, (2, 2))
    assert (d[1, 1], d[1, 2], d[2, 2]) == (2, 1, 0)
    assert np.isinf(d[0, 0]) and np.isinf(d[2, 1])  # walls
    with pytest.raises(ValueError, match=r"goal cell \(0, 0\) is a wall"):
        mazes.bfs_distances(TOY, (0, 0))


def test_next_cell_walks_the_shortest_path():
    d = mazes.bfs_distances(UMAZE, (3, 1))
    path, cell = [(1, 1)], (1, 1)
    while cell != (3, 1):
        cell = mazes.next_cell(d, cell)
        path.append(cell)
    assert path == [(1, 1), (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1)]  # around the U
    assert mazes.next_cell(d, (3, 1)) == (3, 1)
    cut = [[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [1, 1, 1, 1, 1]]
    with pytest.raises(ValueError, match=r"no path from cell \(1, 1\)"):
        mazes.next_cell(mazes.bfs_distances(cut, (1, 3)), (1, 1))


def test_the_test_cells_are_the_farthest_pair():
    assert mazes.test_cells(UMAZE) == ((1, 1), (3, 1))  # the two ends of the U, 6 cells apart
    assert mazes.free_cells(TOY) == [(1, 1), (1, 2), (2, 2)]


def test_pd_action_by_hand():
    a = mazes.pd_action([0.0, 0.0], [0.1, 0.0], [0.05, -1.0])
    # P (w - x) + D v = 10 * (0.05, -1) - 1 * (0.1, 0) = (0.4, -10) -> clipped to (0.4, -1)
    np.testing.assert_allclose(a, [0.4, -1.0], rtol=1e-6)
    np.testing.assert_allclose(mazes.pd_action([0, 0], [0, 0], [0.01, 0.0], noise=np.array([0.2, -0.3])),
                               [0.3, -0.3], rtol=1e-6)


@pytest.fixture(scope="module")
def stream():
    return mazes.generate_pointmaze("umaze", 3000, seed=1)


def test_the_stream_is_cut_into_timeouts_and_reaches_goals(stream):
    assert stream["observations"].shape == (3000, 4) and stream["actions"].shape == (3000, 2)
    assert not stream["terminals"].any()
    assert np.flatnonzero(stream["timeouts"]).tolist() == [299 + 300 * k for k in range(10)]
    assert np.abs(stream["actions"]).max() <= 1.0
    assert stream["goals_reached"] >= 20  # the controller gets to its random goals (about one per 60 steps)
    # consecutive: the next observation of step t is the observation of step t + 1
    np.testing.assert_array_equal(stream["next_observations"][:-1], stream["observations"][1:])


def test_rewards_are_for_the_fixed_test_goal(stream):
    mazes.register()
    import gymnasium as gym
    env = gym.make("PointMaze_UMaze-v3").unwrapped
    goal = env.maze.cell_rowcol_to_xy(np.array((3, 1)))
    d = np.linalg.norm(stream["next_observations"][:, :2] - goal, axis=1)
    np.testing.assert_array_equal(stream["rewards"], (d <= 0.45).astype(np.float32))
    assert 0 < stream["rewards"].sum() < 3000
    dense = mazes.generate_pointmaze("umaze", 500, seed=1, reward="dense")
    np.testing.assert_allclose(dense["rewards"], np.exp(-d[:500]), rtol=1e-5)
    np.testing.assert_array_equal(dense["observations"], stream["observations"][:500])  # the same stream


def test_bad_maze_or_reward():
    with pytest.raises(ValueError, match="unknown maze 'tiny'; valid: umaze, medium, large"):
        mazes.generate_pointmaze("tiny", 10)
    with pytest.raises(ValueError, match="reward must be 'sparse' or 'dense'"):
        mazes.generate_pointmaze("umaze", 10, reward="shaped")


def test_load_dataset_caches_and_validates_a_maze(tmp_path):
    ds = load_dataset("pointmaze-umaze", size=1200, cache_dir=tmp_path, progress=False)
    assert (len(ds), ds.obs_dim, ds.act_dim, ds.env_id) == (1200, 4, 2, "PointMaze_UMaze-v3")
    assert ds.meta["test_start_cell"] == [1, 1] and ds.meta["test_goal_cell"] == [3, 1]
    assert "normalized_mean" not in ds.summary()  # no D4RL reference for our mazes
    again = load_dataset("pointmaze-umaze", size=1200, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(again.observations, ds.observations)
    dense = load_dataset("pointmaze-umaze-dense", size=1200, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(dense.observations, ds.observations)
    assert dense.rewards.min() > 0
