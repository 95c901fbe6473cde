"""AntMaze datasets (cgm_lite/data/antmaze.py): the ant's input, the planner's waypoints, the data, the test."""
import math

import numpy as np
import pytest

from cgm_lite.data import antmaze, load_dataset, mazes
from cgm_lite.data.scores import env_family, normalized_score

UMAZE = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]


def quat_z(angle):
    """qpos for a torso at (1, 2, 0.6) turned ``angle`` about the vertical (w, x, y, z = cos, 0, 0, sin)."""
    q = np.zeros(15)
    q[:3] = (1.0, 2.0, 0.6)
    q[3:7] = (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))
    return q


def test_heading_and_uprightness_by_hand():
    assert antmaze.heading(quat_z(0.0)) == pytest.approx(0.0)
    assert antmaze.heading(quat_z(math.pi / 2)) == pytest.approx(math.pi / 2)
    assert antmaze.torso_up_z(quat_z(1.0)) == pytest.approx(1.0)
    flipped = quat_z(0.0)
    flipped[3:7] = (0.0, 1.0, 0.0, 0.0)  # 180 degrees about x: upside down
    assert antmaze.torso_up_z(flipped) == pytest.approx(-1.0)


def test_the_goal_is_given_in_the_ants_heading_frame():
    qvel = np.arange(14.0)
    # facing +y (90 degrees); a goal 3 m further along +y is 3 m ahead, one 1 m along -x is 1 m to its left
    o = antmaze.ant_goal_obs(quat_z(math.pi / 2), qvel, (1.0, 5.0))
    np.testing.assert_allclose(o[27:], [3.0, 0.0], atol=1e-6)
    o = antmaze.ant_goal_obs(quat_z(math.pi / 2), qvel, (0.0, 2.0))
    np.testing.assert_allclose(o[27:], [0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(o[:13], quat_z(math.pi / 2)[2:])  # qpos without xy, then qvel
    np.testing.assert_allclose(o[13:27], qvel)
    s = antmaze.state_obs(quat_z(0.0), qvel)
    assert s.shape == (antmaze.OBS_DIM,) and s[0] == 1.0 and s[15] == 0.0  # xy first, D4RL's layout


@pytest.fixture(scope="module")
def umaze():
    mazes.register()
    import gymnasium as gym
    env = gym.make("AntMaze_UMaze-v5").unwrapped
    yield env.maze
    env.close()


def test_the_plan_is_the_cell_centres_around_the_u_then_the_goal(umaze):
    # gymnasium-robotics: x = (col + 0.5) * 4 - 10, y = 10 - (row + 0.5) * 4 for the 5 x 5 U-maze
    centre = {(1, 2): (0, 4), (1, 3): (4, 4), (2, 3): (4, 0), (3, 3): (4, -4), (3, 2): (0, -4)}
    goal = np.array([-4.3, -3.8])
    way = antmaze.plan(umaze, np.array([-4.0, 4.2]), (3, 1), goal)
    np.testing.assert_allclose(np.array(way), np.array(list(centre.values()) + [goal.tolist()]))
    # from inside the goal's own cell: the goal only
    np.testing.assert_allclose(antmaze.plan(umaze, np.array([-3.0, -4.0]), (3, 1), goal), [goal])


def test_next_waypoint_drops_reached_points_but_never_the_last():
    way = [np.array([0.0, 0.0]), np.array([4.0, 0.0]), np.array([4.0, 4.0])]
    assert antmaze.next_waypoint(way, np.array([0.3, 0.3])).tolist() == [4.0, 0.0] and len(way) == 2
    assert antmaze.next_waypoint(way, np.array([1.0, 0.0])).tolist() == [4.0, 0.0]  # 3 m away: kept
    way = [np.array([4.0, 4.0])]
    assert antmaze.next_waypoint(way, np.array([4.0, 4.0])).tolist() == [4.0, 4.0] and len(way) == 1


@pytest.fixture(scope="module")
def data():
    return antmaze.generate_antmaze("umaze-diverse", 600, seed=3, n_envs=2)


def test_the_data_has_d4rls_layout_and_episode_ends(data):
    assert data["observations"].shape == (600, 29) and data["actions"].shape == (600, 8)
    assert not data["terminals"].any() and np.abs(data["actions"]).max() <= 1.0
    ends = np.flatnonzero(data["timeouts"])
    assert ends[-1] == 599 and 299 in ends  # each env's share ends in a timeout
    assert data["episodes"] == len(ends)
    # within an episode the next observation of step t is the observation of step t + 1
    inside = np.setdiff1d(np.arange(599), ends)
    np.testing.assert_array_equal(data["next_observations"][inside], data["observations"][inside + 1])


def test_the_rewards_are_for_the_test_goal(data, umaze):
    goal = umaze.cell_rowcol_to_xy(np.array((3, 1)))
    d = np.linalg.norm(data["next_observations"][:, :2] - goal, axis=1)
    np.testing.assert_array_equal(data["rewards"], (d <= 0.5).astype(np.float32))


def test_unknown_antmaze_dataset():
    with pytest.raises(ValueError, match="unknown AntMaze dataset 'large'; valid: umaze, umaze-diverse"):
        antmaze.generate_antmaze("large", 10)
    with pytest.raises(ValueError, match="unknown dataset 'antmaze-larg'"):
        load_dataset("antmaze-larg")


def test_the_test_env_starts_at_the_start_and_ends_with_1_at_the_goal():
    env = antmaze.AntMazeTestEnv("AntMaze_UMaze-v5")
    s, _ = env.reset(seed=0)
    maze = env.unwrapped.maze
    assert s.shape == (29,) and tuple(int(v) for v in maze.cell_xy_to_rowcol(s[:2])) == (1, 1)
    assert env.spec.max_episode_steps == 700
    _, r, term, trunc, info = env.step(np.zeros(8, np.float32))
    assert (r, term, info["success"]) == (0.0, False, False)
    data = env.unwrapped.ant_env.data
    data.qpos[:2] = env.goal_xy + (0.2, 0.1)  # put the ant next to the goal
    _, r, term, trunc, info = env.step(np.zeros(8, np.float32))
    assert (r, term, trunc, info["success"]) == (1.0, True, False, True)
    env.close()
    with pytest.raises(ValueError, match="unknown AntMaze env 'Hopper-v5'"):
        antmaze.AntMazeTestEnv("Hopper-v5")


def test_the_score_is_100_times_the_success():
    assert env_family("AntMaze_Medium-v5") == "antmaze" == env_family("antmaze-medium-play")
    np.testing.assert_allclose(normalized_score("AntMaze_UMaze-v5", np.array([0.0, 1.0])), [0.0, 100.0])


def test_load_dataset_caches_an_antmaze_dataset_with_its_card(tmp_path):
    ds = load_dataset("antmaze-umaze", size=400, cache_dir=tmp_path, progress=False)
    assert (len(ds), ds.obs_dim, ds.act_dim, ds.env_id) == (400, 29, 8, "AntMaze_UMaze-v5")
    assert ds.meta["goals"] == "fixed" and ds.meta["test_goal_cell"] == [3, 1]
    assert ds.meta["segments"] == [["step_0550000.npz", 400]]
    s = ds.summary()
    assert "normalized_mean" not in s and s["success_rate"] == float((ds.episode_returns() > 0).mean())
    again = load_dataset("antmaze-umaze", size=400, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(again.observations, ds.observations)


def test_the_planner_and_ant_reach_the_umaze_goal():
    """The data's own planner + ant does the test: the 'expert' of the cards (4 seeded episodes; over 20 it
    reaches the goal in 80-90 % of them, README)."""
    out = antmaze.planner_success("AntMaze_UMaze-v5", episodes=4, seed=1)
    assert out["success_rate"] >= 0.5 and out["mean_steps"] < 700


def test_play_starts_avoid_the_test_cells_and_its_goals_hold_the_test_goal():
    mazes.register()
    import gymnasium as gym
    env = gym.make("AntMaze_Medium-v5").unwrapped
    start, goal = mazes.test_cells(env.maze.maze_map)
    env.close()
    free = set(mazes.free_cells(env.maze.maze_map))
    assert set(antmaze.PLAY_STARTS["medium"]) <= free and set(antmaze.PLAY_GOALS["medium"]) <= free
    assert start not in antmaze.PLAY_STARTS["medium"] and goal not in antmaze.PLAY_STARTS["medium"]
    assert goal in antmaze.PLAY_GOALS["medium"]


def test_only_a_play_recipe_holds_the_play_lists(monkeypatch):
    from cgm_lite.data import regenerated
    before = {n: regenerated.recipe(f"antmaze-{n}")["fingerprint"] for n in antmaze.DATASETS}
    monkeypatch.setitem(antmaze.PLAY_GOALS, "medium", antmaze.PLAY_GOALS["medium"][:-1])
    after = {n: regenerated.recipe(f"antmaze-{n}")["fingerprint"] for n in antmaze.DATASETS}
    assert [n for n in before if before[n] != after[n]] == ["medium-play"]
