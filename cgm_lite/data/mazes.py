"""PointMaze datasets, regenerated here the way D4RL made its maze2d data (Fu et al. 2020).

A point mass (gymnasium-robotics' PointMaze: observation x, y, vx, vy; action a 2-D force in [-1, 1])
is driven through the maze by a planner and a PD controller, towards one random goal cell after another:

    plan     breadth-first search over the maze's free cells from the goal: the next cell on a shortest
             path from the point's cell (:func:`next_cell`); in the goal's own cell, the goal itself
    control  a = clip(P (waypoint - xy) + D v + noise, -1, 1), P = 10, D = -1, Gaussian noise sigma 0.5
    stream   on reaching the controller's goal (within 0.45 m, PointMaze's success radius) a new random
             goal cell is drawn; the one long stream is cut into episodes of ``EPISODE_STEPS`` (timeouts,
             no terminals), so episodes start and end anywhere
    reward   for the maze's one *test* goal (:func:`test_cells`), not for the controller's goals:
             sparse = 1 while the point is within 0.45 m of it, dense = exp(-distance)

The test start and goal are the two free cells farthest apart by shortest path: no stored episode has
to go from one to the other, so an agent that does must stitch pieces of paths to random goals (the
point of these datasets). Observations hold the point's state only, as D4RL's maze2d. Normalised scores
and success rates at test time belong to the evaluation; this module makes the data.
"""
from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np

MAZE_ENVS = {"umaze": "PointMaze_UMaze-v3", "medium": "PointMaze_Medium-v3", "large": "PointMaze_Large-v3"}
DEFAULT_SIZES = {"umaze": 200_000, "medium": 400_000, "large": 400_000}   # a minute or two each here
EPISODE_STEPS = {"umaze": 300, "medium": 600, "large": 800}                # PointMaze's episode limits
P_GAIN, D_GAIN, ACTION_NOISE, GOAL_RADIUS = 10.0, -1.0, 0.5, 0.45


def register() -> None:
    """Make gymnasium-robotics' envs known to ``gym.make`` (idempotent)."""
    import contextlib
    import io
    with contextlib.redirect_stderr(io.StringIO()):  # its import prints a notice about Adroit envs (not ours)
        import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)


def free_cells(maze_map) -> list[tuple[int, int]]:
    """(row, col) of every cell that is not a wall (0 or a letter in gymnasium-robotics' maps)."""
    return [(r, c) for r, row in enumerate(maze_map) for c, v in enumerate(row) if v != 1]


def bfs_distances(maze_map, goal: tuple[int, int]) -> np.ndarray:
    """Steps from every cell to ``goal`` through free cells (4-neighbour moves); inf for walls and cut-off
    cells. The planner's table: :func:`next_cell` walks down it."""
    rows, cols = len(maze_map), len(maze_map[0])
    dist = np.full((rows, cols), np.inf)
    if maze_map[goal[0]][goal[1]] == 1:
        raise ValueError(f"goal cell {goal} is a wall")
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= nr < rows and 0 <= nc < cols and maze_map[nr][nc] != 1 and dist[nr, nc] == np.inf:
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nr, nc))
    return dist


def next_cell(dist: np.ndarray, cell: tuple[int, int]) -> tuple[int, int]:
    """The neighbour of ``cell`` one step closer to the goal of ``dist`` (the cell itself at the goal)."""
    r, c = cell
    if dist[r, c] == 0:
        return cell
    options = [(dist[nr, nc], (nr, nc)) for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1))
               if 0 <= nr < dist.shape[0] and 0 <= nc < dist.shape[1]]
    best = min(options)
    if best[0] == np.inf:
        raise ValueError(f"no path from cell {cell} to the goal")
    return best[1]


def test_cells(maze_map) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start, goal) of the test: the two free cells farthest apart by shortest path (the first such
    pair in row-major order)."""
    best = (-1.0, None, None)
    for a in free_cells(maze_map):
        dist = bfs_distances(maze_map, a)
        for b in free_cells(maze_map):
            if np.isfinite(dist[b]) and dist[b] > best[0]:
                best = (dist[b], a, b)
    return best[1], best[2]


def pd_action(xy, vel, waypoint, noise=None) -> np.ndarray:
    """The controller: clip(P (waypoint - xy) + D v (+ noise), -1, 1)."""
    a = P_GAIN * (np.asarray(waypoint) - np.asarray(xy)) + D_GAIN * np.asarray(vel)
    if noise is not None:
        a = a + noise
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def generate_pointmaze(level: str, size: int, seed: int = 0, reward: str = "sparse",
                       progress=None) -> dict[str, np.ndarray]:
    """``size`` transitions of the planner + controller stream in ``level``'s maze (see the module)."""
    if level not in MAZE_ENVS:
        raise ValueError(f"unknown maze {level!r}; valid: {', '.join(MAZE_ENVS)}")
    if reward not in ("sparse", "dense"):
        raise ValueError(f"reward must be 'sparse' or 'dense', got {reward!r}")
    register()
    env = gym.make(MAZE_ENVS[level], continuing_task=True, reset_target=False).unwrapped
    maze, rng = env.maze, np.random.default_rng(seed)
    cells = free_cells(maze.maze_map)
    test_goal = maze.cell_rowcol_to_xy(np.array(test_cells(maze.maze_map)[1]))
    obs, _ = env.reset(seed=seed)
    T = EPISODE_STEPS[level]
    out = {k: [] for k in ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")}
    goal_cell, dist, goals_reached = None, None, 0

    def new_goal():
        cell = cells[rng.integers(len(cells))]
        env.goal = maze.cell_rowcol_to_xy(np.array(cell)) + rng.uniform(-0.25, 0.25, 2) * maze.maze_size_scaling
        env.update_target_site_pos()
        return cell, bfs_distances(maze.maze_map, cell)

    goal_cell, dist = new_goal()
    for t in range(size):
        s = obs["observation"].astype(np.float32)
        here = tuple(int(v) for v in maze.cell_xy_to_rowcol(s[:2]))
        step = next_cell(dist, here)
        waypoint = env.goal if step == here else maze.cell_rowcol_to_xy(np.array(step))
        a = pd_action(s[:2], s[2:], waypoint, rng.normal(0.0, ACTION_NOISE, 2))
        obs, _, _, _, _ = env.step(a)
        s2 = obs["observation"].astype(np.float32)
        reached = np.linalg.norm(s2[:2] - env.goal) <= GOAL_RADIUS
        d_test = float(np.linalg.norm(s2[:2] - test_goal))
        r = float(d_test <= GOAL_RADIUS) if reward == "sparse" else float(np.exp(-d_test))
        for k, v in (("observations", s), ("actions", a), ("rewards", r), ("next_observations", s2),
                     ("terminals", False), ("timeouts", (t + 1) % T == 0 or t + 1 == size)):
            out[k].append(v)
        if reached:
            goals_reached += 1
            goal_cell, dist = new_goal()
        if progress is not None and (t + 1) % 1000 == 0:
            progress.update(1000)
    if progress is not None and size % 1000:
        progress.update(size % 1000)
    env.close()
    arrays = {k: np.asarray(v, dtype=np.float32 if k not in ("terminals", "timeouts") else bool)
              for k, v in out.items()}
    arrays["goals_reached"] = np.int64(goals_reached)
    return arrays


LEVEL_OF = {env_id: level for level, env_id in MAZE_ENVS.items()}


class MazeTestEnv(gym.Wrapper):
    """The test of a PointMaze dataset: every episode starts in the test start cell (PointMaze's own
    position noise) and must reach the fixed test goal (the centre of the test goal cell, as the data's
    reward); observations are the point's state (4,), rewards the sparse ones of the data, episodes last
    ``EPISODE_STEPS`` and do not end at the goal (D4RL's maze2d evaluation). ``info["success"]``: within
    0.45 m of the goal."""

    def __init__(self, env_id: str):
        if env_id not in LEVEL_OF:
            raise ValueError(f"unknown PointMaze env {env_id!r}; valid: {', '.join(LEVEL_OF)}")
        register()
        env = gym.make(env_id, continuing_task=True, reset_target=False,
                       max_episode_steps=EPISODE_STEPS[LEVEL_OF[env_id]])
        super().__init__(env)
        self.observation_space = env.observation_space["observation"]
        maze = env.unwrapped.maze
        self.start_cell, self.goal_cell = test_cells(maze.maze_map)
        self.goal_xy = maze.cell_rowcol_to_xy(np.array(self.goal_cell))

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options={"goal_cell": np.array(self.goal_cell),
                                                       "reset_cell": np.array(self.start_cell)})
        self.env.unwrapped.goal = self.goal_xy.copy()  # the cell's centre, without PointMaze's goal noise
        self.env.unwrapped.update_target_site_pos()
        return obs["observation"], info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs["observation"], float(reward), terminated, truncated, info


def planner_returns(env_id: str, episodes: int = 10, seed: int = 0) -> dict[str, float]:
    """Reference returns of a maze's test for normalised scores, measured here (D4RL's definition:
    0 = a random policy, 100 = the expert): uniform random actions, and the planner + controller of the
    data without noise, from the test start (reset seeds ``seed``, ``seed + 1``, ...)."""
    env = MazeTestEnv(env_id)
    maze = env.unwrapped.maze
    dist = bfs_distances(maze.maze_map, env.goal_cell)
    rng, out = np.random.default_rng(seed), {"random": [], "planner": []}
    for kind in out:
        for k in range(episodes):
            s, _ = env.reset(seed=seed + k)
            total, done = 0.0, False
            while not done:
                if kind == "random":
                    a = rng.uniform(-1, 1, 2).astype(np.float32)
                else:
                    here = tuple(int(v) for v in maze.cell_xy_to_rowcol(s[:2]))
                    step = next_cell(dist, here)
                    a = pd_action(s[:2], s[2:], env.goal_xy if step == here else maze.cell_rowcol_to_xy(np.array(step)))
                s, r, term, trunc, _ = env.step(a)
                total, done = total + r, term or trunc
            out[kind].append(total)
    env.close()
    return {k: float(np.mean(v)) for k, v in out.items()}


def cells_of(maze, xy: np.ndarray) -> np.ndarray:
    """(row, col) of every position in ``xy`` (N, 2) in a gymnasium-robotics ``maze`` (N, 2): the inverse
    of ``maze.cell_rowcol_to_xy``, vectorised."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    rows = np.floor((maze.y_map_center - xy[:, 1]) / maze.maze_size_scaling).astype(int)
    cols = np.floor((xy[:, 0] + maze.x_map_center) / maze.maze_size_scaling).astype(int)
    return np.stack([rows, cols], axis=1)


def distances_to_goal(maze, xy: np.ndarray, goal_cell) -> np.ndarray:
    """The BFS distance (cells, :func:`bfs_distances`) to ``goal_cell`` of the cell of every position in
    ``xy`` (N, 2): how far along the maze a path got, e.g. ``d[-1]`` where an episode ended and ``d.min()``
    the closest it came. inf for a position in a wall (the ant's torso can lean over one)."""
    dist = bfs_distances(maze.maze_map, tuple(goal_cell))
    cells = cells_of(maze, xy)
    inside = (cells >= 0).all(axis=1) & (cells < dist.shape).all(axis=1)
    out = np.full(len(cells), np.inf)
    out[inside] = dist[cells[inside, 0], cells[inside, 1]]
    return out


def start_to_goal_episodes(dataset, maze, start_cell, goal_xy, radius: float = GOAL_RADIUS) -> list[int]:
    """The episodes of ``dataset`` that pass through ``start_cell`` and *later* come within ``radius`` of
    ``goal_xy``: stored paths that already do the test (the observation's first two numbers are x, y).
    Stitching matters when there are none: an agent must join pieces of other paths."""
    found = []
    for k, sl in enumerate(dataset.episode_slices()):
        xy = dataset.observations[sl, :2]
        in_start = np.flatnonzero((cells_of(maze, xy) == np.asarray(start_cell)).all(axis=1))
        if len(in_start) == 0:
            continue
        at_goal = np.flatnonzero(np.linalg.norm(dataset.next_observations[sl, :2] - goal_xy, axis=1) <= radius)
        if len(at_goal) and at_goal.max() >= in_start.min():
            found.append(k)
    return found


def waypoint_cosine(maze, xy, actions, goal_cell, goal_xy) -> np.ndarray:
    """For each position ``xy`` (N, 2) and action (N, 2): the cosine between the action and the direction
    to the planner's next waypoint towards ``goal_cell`` (the centre of the next cell on a shortest path, or
    ``goal_xy`` in the goal's own cell). Near 1: a move towards the goal; near -1: away from it."""
    xy, actions = np.asarray(xy, dtype=np.float64), np.asarray(actions, dtype=np.float64)
    cells = cells_of(maze, xy)
    dist = bfs_distances(maze.maze_map, tuple(goal_cell))
    nxt = np.array([next_cell(dist, tuple(c)) for c in cells])
    way = np.where((nxt == cells).all(axis=1)[:, None], np.asarray(goal_xy, dtype=np.float64),
                   np.stack([maze.cell_rowcol_to_xy(c) for c in nxt]))
    w = way - xy
    return (actions * w).sum(1) / (np.linalg.norm(actions, axis=1) * np.linalg.norm(w, axis=1) + 1e-9)
