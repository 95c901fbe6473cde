"""PointMaze datasets (cgm_lite/data/mazes.py): the planner, the controller, the stream and its rewards."""
import numpy as np
import pytest

from cgm_lite.data import load_dataset, mazes
from tests import scripts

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
    assert "normalized_mean" in ds.summary()  # on our references (data/mazes.json)
    again = load_dataset("pointmaze-umaze", size=1200, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(again.observations, ds.observations)
    dense = load_dataset("pointmaze-umaze-dense", size=1200, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(dense.observations, ds.observations)
    assert dense.rewards.min() > 0


def test_the_references_are_what_the_planner_and_random_actions_score():
    """data/mazes.json (scripts/maze_references.py) against a fresh measurement with the same seeds."""
    from cgm_lite.data.scores import maze_references, normalized_score
    refs = maze_references()
    assert set(refs) == set(mazes.MAZE_ENVS.values())
    fresh = mazes.planner_returns("PointMaze_UMaze-v3", episodes=10, seed=0)
    assert refs["PointMaze_UMaze-v3"] == (fresh["random"], fresh["planner"])
    assert fresh["planner"] > 100 and fresh["random"] < fresh["planner"] / 10  # the planner reaches the goal
    assert normalized_score("PointMaze_UMaze-v3", fresh["planner"]) == pytest.approx(100.0)


def test_the_maze_test_env_starts_and_ends_where_the_card_says():
    env = mazes.MazeTestEnv("PointMaze_UMaze-v3")
    s, _ = env.reset(seed=0)
    maze = env.unwrapped.maze
    assert s.shape == (4,) and tuple(int(v) for v in maze.cell_xy_to_rowcol(s[:2])) == (1, 1)
    np.testing.assert_allclose(env.unwrapped.goal, maze.cell_rowcol_to_xy(np.array((3, 1))))
    steps = 0
    done = False
    while not done:
        s, r, term, trunc, _ = env.step(np.zeros(2, np.float32))
        steps, done = steps + 1, term or trunc
    assert steps == 300 and r == 0.0  # standing still: never at the goal, the episode ends at its limit
    with pytest.raises(ValueError, match="unknown PointMaze env 'Hopper-v5'"):
        mazes.MazeTestEnv("Hopper-v5")


def test_an_agent_is_evaluated_in_the_maze_test(tmp_path):
    """bc trained a few updates on a small maze dataset: evaluate() runs the maze test (normalised on our
    references)."""
    from cgm_lite.config import preset
    from cgm_lite.experiments.pipeline import load_agent, train_agent
    from cgm_lite.experiments.rollout import evaluate
    ds = load_dataset("pointmaze-umaze", size=1200, cache_dir=tmp_path, progress=False)
    train_agent(ds, "bc", preset("lesson", "bc").override({"train": {"steps": 5}}), out_dir=tmp_path / "bc",
                progress=False)
    res = evaluate(load_agent(tmp_path / "bc" / "checkpoint.pt"), episodes=2, seed=0)
    from cgm_lite.data.scores import maze_references
    lo, hi = maze_references()["PointMaze_UMaze-v3"]
    assert res.lengths.tolist() == [300, 300]
    np.testing.assert_allclose(res.normalized, 100 * (res.returns - lo) / (hi - lo))
    # success: at the goal at some step, which is exactly a positive return of the sparse reward
    assert res.success.tolist() == (res.returns > 0).tolist()
    assert res.summary()["success_rate"] == float((res.returns > 0).mean())


class UMazeGeometry:  # gymnasium-robotics' 5 x 5 U-maze of PointMaze (1 m cells, centred)
    maze_map, maze_size_scaling, x_map_center, y_map_center = UMAZE, 1.0, 2.5, 2.5

    @staticmethod
    def cell_rowcol_to_xy(rc):
        return np.array([(rc[1] + 0.5) - 2.5, 2.5 - (rc[0] + 0.5)])


def test_cells_of_inverts_the_cell_centres():
    mazes.register()
    import gymnasium as gym
    maze = gym.make("PointMaze_Medium-v3").unwrapped.maze
    cells = np.array(mazes.free_cells(maze.maze_map))
    xy = np.stack([maze.cell_rowcol_to_xy(c) for c in cells]) + 0.3  # off-centre, still inside
    np.testing.assert_array_equal(mazes.cells_of(maze, xy), cells)
    pts = np.random.default_rng(0).uniform(-4, 4, (200, 2))  # anywhere, walls too: gymnasium-robotics' own
    np.testing.assert_array_equal(mazes.cells_of(maze, pts), [maze.cell_xy_to_rowcol(p) for p in pts])


def test_distances_to_goal_by_hand():
    """Positions on the U-maze (cells 1 m, centred on the origin): the BFS distance of their cells to the
    goal (3, 1), inf in a wall and outside the map."""
    class Maze:  # what distances_to_goal reads of a gymnasium-robotics maze
        maze_map, maze_size_scaling, x_map_center, y_map_center = UMAZE, 1.0, 2.5, 2.5
    xy = np.array([[-1.0, 1.0],    # cell (1, 1): the start, 6 cells round the U
                   [1.2, 0.1],     # (2, 3): between the two bends, 3
                   [-0.9, -1.2],   # (3, 1): the goal
                   [0.0, 0.0],     # (2, 2): a wall
                   [9.0, 9.0]])    # outside the map
    np.testing.assert_array_equal(mazes.distances_to_goal(Maze, xy, (3, 1)), [6, 3, 0, np.inf, np.inf])

    class Cut(Maze):  # an open cell (1, 1) that no path joins to the goal (1, 3)
        maze_map, x_map_center, y_map_center = [[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [1, 1, 1, 1, 1]], 2.5, 1.5
    np.testing.assert_array_equal(mazes.distances_to_goal(Cut, np.array([[-1.0, 0.0], [1.0, 0.0]]), (1, 3)),
                                  [np.inf, 0])


def test_start_to_goal_episodes_by_hand():
    from cgm_lite.data.dataset import OfflineDataset
    start, goal = (1, 1), UMazeGeometry.cell_rowcol_to_xy((3, 1))
    s = UMazeGeometry.cell_rowcol_to_xy
    # episode 0: start -> goal; episode 1: goal first, then start (wrong order); episode 2: never at the start
    xy = np.array([s((1, 1)), s((1, 2)), goal, goal, s((1, 1)), s((1, 3)), s((3, 3)), goal], np.float32)
    nxt = np.concatenate([xy[1:], xy[-1:]])
    ds = OfflineDataset(observations=np.c_[xy, np.zeros((8, 2))].astype(np.float32), actions=np.zeros((8, 2), np.float32),
                        rewards=np.zeros(8, np.float32), next_observations=np.c_[nxt, np.zeros((8, 2))].astype(np.float32),
                        terminals=np.zeros(8, bool), timeouts=np.array([0, 0, 1, 0, 1, 0, 0, 1], bool))
    nxt_ep1 = ds.next_observations[4, :2].copy()
    ds.next_observations[4, :2] = s((1, 2))  # episode 1 ends by leaving the start cell, not at the goal
    assert mazes.start_to_goal_episodes(ds, UMazeGeometry, start, goal) == [0]
    ds.next_observations[4, :2] = nxt_ep1
    assert mazes.start_to_goal_episodes(ds, UMazeGeometry, start, goal, radius=0.1) == [0]


def test_draw_maze_draws_every_wall():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from cgm_lite.view.mazes import draw_labels, draw_maze, draw_paths
    fig, ax = plt.subplots()
    draw_maze(ax, UMazeGeometry, start_cell=(1, 1), goal_xy=UMazeGeometry.cell_rowcol_to_xy((3, 1)), radius=0.45)
    walls = sum(v == 1 for row in UMAZE for v in row)
    assert len(ax.patches) == walls + 2  # the walls, the start cell's outline, the goal's disc
    assert ax.get_xlim() == (-2.5, 2.5) and ax.get_ylim() == (-2.5, 2.5)
    draw_paths(ax, [np.zeros((3, 2)), np.ones((4, 2))])
    assert len(ax.lines) == 2
    sc = draw_labels(ax, np.zeros((5, 2)), np.arange(5.0), "labels")
    assert sc.get_array().tolist() == [0, 1, 2, 3, 4] and ax.get_title() == "labels"
    plt.close(fig)


def test_a_finished_maze_trial_is_shipped_with_its_card(tmp_path):
    """scripts/ship_checkpoint.py: a trial's final checkpoint and card into data/checkpoints/<ds>/<algo>/,
    refused while the result is missing, for another step, or over an existing one."""
    import json

    from cgm_lite.config import preset
    from cgm_lite.experiments import grid as G
    from cgm_lite.experiments.pipeline import load_agent, train_agent
    spec_path = tmp_path / "m.toml"
    spec_path.write_text('datasets = ["pointmaze-umaze"]\nalgos = ["bc"]\nseeds = [0]\nupdates = 5\n')
    tid = "pointmaze-umaze__bc__seed0"
    ds = load_dataset("pointmaze-umaze", size=1200, cache_dir=tmp_path / "data", progress=False)
    train_agent(ds, "bc", preset("lesson", "bc").override({"train": {"steps": 5}}),
                out_dir=tmp_path / "cache" / "m" / tid, progress=False)
    ship = scripts.load_script("ship_checkpoint")
    kw = dict(cache_root=tmp_path / "cache", results_root=tmp_path / "results", out_root=tmp_path / "ck")
    with pytest.raises(SystemExit, match="has no finished result"):
        ship.ship(spec_path, tid, **kw)
    (tmp_path / "results" / "m").mkdir(parents=True)
    curve = [{"step": 5, "normalized_mean": 1.5, "normalized_std": 0.5, "return_mean": 2.7, "length_mean": 300.0,
              "success_rate": 0.5}]
    result = {"format": G.RESULT_FORMAT, "trial": {"dataset": "pointmaze-umaze", "algo": "bc", "variant": "full",
                                                   "seed": 0}, "id": tid, "spec": {"preset": "lesson", "eval_episodes": 2},
              "dataset_fingerprint": "abc", "updates": 6, "curve": curve, "eval_seed": 100,
              "score": {"normalized_mean": 1.5}, "times": {"train_cpu_seconds": 3.0}, "machine": "m", "versions": {}}
    (tmp_path / "results" / "m" / f"{tid}.json").write_text(json.dumps(result))
    with pytest.raises(SystemExit, match="at step 5, the result at 6: not the same run"):
        ship.ship(spec_path, tid, **kw)
    result["updates"] = 5
    (tmp_path / "results" / "m" / f"{tid}.json").write_text(json.dumps(result))
    dest = ship.ship(spec_path, tid, **kw)
    card = json.loads((dest / "card.json").read_text())
    assert card["evaluation"] == {"episodes": 2, "seed": 100, "normalized_mean": 1.5, "normalized_std": 0.5,
                                  "return_mean": 2.7, "length_mean": 300.0, "success_rate": 0.5}
    assert card["updates"] == 5 and card["learning_curve"] == curve and card["training_cpu_seconds"] == 3.0
    assert load_agent(dest / "checkpoint.pt").algo == "bc"
    with pytest.raises(SystemExit, match="exists; pass --force"):
        ship.ship(spec_path, tid, **kw)
    ship.ship(spec_path, tid, force=True, **kw)


def test_waypoint_cosine_by_hand():
    goal = UMazeGeometry.cell_rowcol_to_xy((3, 1))  # (-1, -1)
    xy = np.array([[-1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-0.8, -1.0]])  # start cell twice, (3, 3), goal cell
    # from (1, 1) the next cell is (1, 2) at (0, 1): +x is towards, -x away, +y at right angles;
    # from (3, 3) the next is (3, 2) at (0, -1): -x towards; in the goal cell the goal itself: -x towards
    actions = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [-0.5, 0.0]])
    cos = mazes.waypoint_cosine(UMazeGeometry, xy, actions, (3, 1), goal)
    np.testing.assert_allclose(cos, [1.0, 0.0, 1.0, 1.0], atol=1e-6)
    assert mazes.waypoint_cosine(UMazeGeometry, xy[:1], -actions[:1], (3, 1), goal)[0] == pytest.approx(-1.0)
