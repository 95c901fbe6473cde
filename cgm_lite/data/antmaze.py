"""AntMaze datasets, regenerated here the way D4RL made its antmaze data (Fu et al. 2020).

D4RL drove a pretrained goal-reaching ant through the maze with waypoints; ours is the same recipe with
the ant trained here (``scripts/behaviour/train_ant_goal.py``, snapshot :data:`POLICY`, its card in the
``.json`` beside it):

    plan     breadth-first search over the maze's free cells (``mazes.bfs_distances`` / ``next_cell``,
             the PointMaze planner): the centres of the cells on a shortest path from the ant's cell to
             the commanded goal's cell, then the goal; the ant walks to each in turn (:func:`plan`)
    act      the goal-reaching ant policy, fed the waypoint in its heading frame (:func:`ant_goal_obs`),
             actions sampled from its tanh-Gaussian (the data's noise)
    episodes ``EPISODE_STEPS`` = 1000 steps (D4RL's), each from a reset; the ant flipping over ends an
             episode early (a timeout: nothing in the task terminates)
    goals    ``fixed``   every episode from the test start to the test goal (D4RL's "umaze")
             ``diverse`` random start cell, random goal cells, a new one on reaching (D4RL's "diverse")
             ``play``    starts and goals from hand-picked lists of cells (:data:`PLAY_STARTS`,
                         :data:`PLAY_GOALS`, D4RL's "play"); no start is the test start or goal, the
                         test goal is one of the goals (else no step of the data is rewarded)
    reward   sparse, for the maze's one test goal: 1 while the ant's torso is within 0.5 m of it

The test start and goal are those of the PointMaze datasets (``mazes.test_cells``: the two free cells
farthest apart by shortest path; in the U-maze the two ends of the U, in the medium maze two far corners).
Observations are the ant's qpos (15, xy first) and qvel (14): D4RL's 29 numbers. The test
(:class:`AntMazeTestEnv`) is D4RL's: start at the test start, the episode ends with reward 1 on reaching
the test goal, so the return is the success (0 or 1) and the normalised score 100 x the success rate.
"""
from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np

from cgm_lite.data import mazes
from cgm_lite.data.policies import load_policy

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / "data" / "policies" / "ant-goal" / "step_0550000.npz"   # waypoint chains 1.0 on its card
MAZE_ENVS = {"umaze": "AntMaze_UMaze-v5", "medium": "AntMaze_Medium-v5"}
DATASETS = {"umaze": ("umaze", "fixed"), "umaze-diverse": ("umaze", "diverse"),
            "medium-play": ("medium", "play"), "medium-diverse": ("medium", "diverse")}
DEFAULT_SIZES = {"umaze": 100_000, "umaze-diverse": 100_000, "medium-play": 150_000, "medium-diverse": 150_000}
# (D4RL: 1M each; ~3 ms an env step here, mostly mj_step, so 100k take about 5 minutes on one core)
EPISODE_STEPS = 1000                        # D4RL's antmaze episodes
TEST_STEPS = {"umaze": 700, "medium": 1000}  # D4RL's evaluation limits
GOAL_RADIUS = 0.5                           # D4RL: reward (and success) within 0.5 m of the goal
GOAL_NOISE = 0.25                           # random goals: cell centre +- 0.25 cell (1 m)
# D4RL "play": hand-picked cells of the medium maze (row, col). Starts: never the test start (1, 1) nor its
# goal (6, 5); goals: the test goal is one of them, or no stored step would ever be rewarded
PLAY_STARTS = {"medium": [(1, 5), (2, 4), (3, 2), (4, 1), (4, 5), (5, 3), (6, 2), (2, 6)]}
PLAY_GOALS = {"medium": [(1, 5), (2, 4), (3, 2), (4, 1), (4, 5), (5, 3), (6, 2), (2, 6), (6, 5)]}
OBS_DIM = 29                                # qpos (15) + qvel (14)
LEVEL_OF = {env_id: level for level, env_id in MAZE_ENVS.items()}


# ------------------------------------------------------------------------------------- the ant's input
def heading(qpos: np.ndarray) -> float:
    """Yaw of the torso's x-axis projected on the floor (qpos[3:7] is the torso quaternion w, x, y, z)."""
    w, x, y, z = qpos[3:7]
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def torso_up_z(qpos: np.ndarray) -> float:
    """World-z component of the torso's z-axis: 1 upright, < 0 upside down."""
    _, x, y, _ = qpos[3:7]
    return 1.0 - 2.0 * (x * x + y * y)


def ant_goal_obs(qpos: np.ndarray, qvel: np.ndarray, goal_xy) -> np.ndarray:
    """The goal-reaching policy's 29 inputs: qpos[2:15], qvel (AntMaze's ``obs['observation'][:27]``),
    then goal - ant xy rotated into the ant's heading frame (x ahead, y to the left)."""
    dx, dy = np.asarray(goal_xy, dtype=np.float64) - qpos[:2]
    yaw = heading(qpos)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.concatenate([qpos[2:], qvel, (c * dx + s * dy, -s * dx + c * dy)]).astype(np.float32)


def state_obs(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The datasets' (and the test's) observation: qpos then qvel, D4RL's 29 numbers (xy first)."""
    return np.concatenate([qpos, qvel]).astype(np.float32)


# --------------------------------------------------------------------------------------------- the data
def parse(name: str) -> tuple[str, str]:
    """'umaze-diverse' -> ('umaze', 'diverse')."""
    if name not in DATASETS:
        raise ValueError(f"unknown AntMaze dataset {name!r}; valid: {', '.join(DATASETS)}")
    return DATASETS[name]


def _maze_env(level: str):
    mazes.register()
    return gym.make(MAZE_ENVS[level], continuing_task=True, reset_target=False).unwrapped


def plan(maze, xy, goal_cell, goal_xy) -> list[np.ndarray]:
    """The planner's waypoints from an ant at ``xy`` to a goal: the centres of the cells on a shortest
    path (``mazes.next_cell`` down the BFS table of the goal cell), then the goal itself. The ant is fed
    the first one until it is within 0.5 m of it (:func:`next_waypoint`), like the chains of cell centres
    its card was evaluated on."""
    dist = mazes.bfs_distances(maze.maze_map, tuple(goal_cell))
    cell = tuple(int(v) for v in maze.cell_xy_to_rowcol(np.asarray(xy)))
    points = []
    if 0 <= cell[0] < dist.shape[0] and 0 <= cell[1] < dist.shape[1] and np.isfinite(dist[cell]):
        while dist[cell] > 0:
            cell = mazes.next_cell(dist, cell)
            points.append(maze.cell_rowcol_to_xy(np.array(cell)))
        points = points[:-1]  # the goal's own cell: the goal instead of its centre
    return points + [np.asarray(goal_xy, dtype=np.float64)]


def next_waypoint(waypoints: list, xy) -> np.ndarray:
    """Drop the waypoints the ant has reached (within 0.5 m), never the last one; return the current."""
    while len(waypoints) > 1 and np.linalg.norm(waypoints[0] - xy) <= GOAL_RADIUS:
        waypoints.pop(0)
    return waypoints[0]


def generate_antmaze(name: str, size: int, seed: int = 0, n_envs: int = 8, policy_path=POLICY,
                     progress=None) -> dict[str, np.ndarray]:
    """``size`` transitions of the waypoint-following ant in ``name``'s maze (see the module)."""
    level, goals = parse(name)
    policy = load_policy(policy_path)
    rng = np.random.default_rng(seed)
    envs = [_maze_env(level) for _ in range(max(1, min(n_envs, size)))]
    maze = envs[0].maze
    start_cell, goal_cell = mazes.test_cells(maze.maze_map)
    test_goal = maze.cell_rowcol_to_xy(np.array(goal_cell))
    cells = mazes.free_cells(maze.maze_map)
    starts = PLAY_STARTS[level] if goals == "play" else cells
    targets = PLAY_GOALS[level] if goals == "play" else cells
    quota = [size // len(envs) + (i < size % len(envs)) for i in range(len(envs))]
    keys = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")
    buf = [{k: [] for k in keys} for _ in envs]
    state = [dict() for _ in envs]

    def new_goal(i, exclude=None):
        if goals == "fixed":
            cell, xy = goal_cell, test_goal.copy()
        else:
            options = [c for c in targets if c != exclude] or targets
            cell = options[rng.integers(len(options))]
            xy = maze.cell_rowcol_to_xy(np.array(cell)) + rng.uniform(-GOAL_NOISE, GOAL_NOISE, 2) * maze.maze_size_scaling
        state[i].update(goal_cell=cell, goal=xy, plan=plan(maze, envs[i].ant_env.data.qpos[:2], cell, xy))
        envs[i].goal = xy.copy()
        envs[i].update_target_site_pos()

    def reset(i):
        if goals == "fixed":
            cell = start_cell
        else:
            cell = starts[rng.integers(len(starts))]
        envs[i].reset(seed=int(rng.integers(2**31)), options={"reset_cell": np.array(cell), "goal_cell": np.array(cell)})
        state[i].update(t=0, hit=False)
        new_goal(i, exclude=cell)

    for i in range(len(envs)):
        reset(i)
    goals_reached = flips = episodes = hits = 0
    while True:
        idx = [i for i in range(len(envs)) if len(buf[i]["rewards"]) < quota[i]]
        if not idx:
            break
        inputs = []
        for i in idx:
            d = envs[i].ant_env.data
            st = state[i]
            inputs.append(ant_goal_obs(d.qpos, d.qvel, next_waypoint(st["plan"], d.qpos[:2])))
        acts = policy.act(np.stack(inputs), rng).astype(np.float32)
        for j, i in enumerate(idx):
            env, st, b = envs[i], state[i], buf[i]
            d = env.ant_env.data
            s = state_obs(d.qpos, d.qvel)
            env.step(acts[j])
            s2 = state_obs(d.qpos, d.qvel)
            st["t"] += 1
            r = float(np.linalg.norm(s2[:2] - test_goal) <= GOAL_RADIUS)
            flipped = torso_up_z(d.qpos) < 0.0
            end = st["t"] >= EPISODE_STEPS or flipped or len(b["rewards"]) + 1 >= quota[i]
            for k, v in zip(keys, (s, acts[j], r, s2, False, end)):
                b[k].append(v)
            st["hit"] = st["hit"] or r > 0
            if goals != "fixed" and np.linalg.norm(s2[:2] - st["goal"]) <= GOAL_RADIUS:
                goals_reached += 1
                new_goal(i, exclude=st["goal_cell"])
            flips += bool(flipped)
            if end:
                episodes += 1
                hits += st["hit"]
                reset(i)
        if progress is not None:
            progress.update(len(idx))
    for env in envs:
        env.close()
    out = {k: np.concatenate([np.asarray(b[k]) for b in buf]) for k in keys}
    out = {k: v.astype(bool if k in ("terminals", "timeouts") else np.float32) for k, v in out.items()}
    out |= {"goals_reached": np.int64(goals_reached), "flips": np.int64(flips),
            "episodes": np.int64(episodes), "episodes_at_test_goal": np.int64(hits)}
    return out


# --------------------------------------------------------------------------------------------- the test
class AntMazeTestEnv(gym.Wrapper):
    """The test of an AntMaze dataset (D4RL's): every episode starts in the test start cell (AntMaze's own
    position noise) and ends with reward 1 when the ant's torso comes within 0.5 m of the test goal (the
    centre of the test goal cell), else after ``TEST_STEPS`` steps with 0. Observations: :func:`state_obs`
    (29). ``info["success"]``: the goal was reached."""

    def __init__(self, env_id: str):
        if env_id not in LEVEL_OF:
            raise ValueError(f"unknown AntMaze env {env_id!r}; valid: {', '.join(LEVEL_OF)}")
        mazes.register()
        env = gym.make(env_id, continuing_task=True, reset_target=False,
                       max_episode_steps=TEST_STEPS[LEVEL_OF[env_id]])
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        maze = env.unwrapped.maze
        self.start_cell, self.goal_cell = mazes.test_cells(maze.maze_map)
        self.goal_xy = maze.cell_rowcol_to_xy(np.array(self.goal_cell))

    @property
    def data(self):
        return self.env.unwrapped.ant_env.data

    def _obs(self):
        return state_obs(self.data.qpos, self.data.qvel)

    def reset(self, *, seed=None, options=None):
        _, info = self.env.reset(seed=seed, options={"goal_cell": np.array(self.goal_cell),
                                                     "reset_cell": np.array(self.start_cell)})
        self.env.unwrapped.goal = self.goal_xy.copy()
        self.env.unwrapped.update_target_site_pos()
        return self._obs(), info

    def step(self, action):
        _, _, _, truncated, info = self.env.step(action)
        success = bool(np.linalg.norm(self.data.qpos[:2] - self.goal_xy) <= GOAL_RADIUS)
        info = dict(info, success=success)
        return self._obs(), float(success), success, truncated and not success, info


def planner_episode(env: AntMazeTestEnv, policy, rng, seed: int) -> tuple[bool, list[np.ndarray]]:
    """One test episode (reset seed ``seed``) done by the data's planner + ant: (success, qpos per step)."""
    env.reset(seed=seed)
    waypoints = plan(env.unwrapped.maze, env.data.qpos[:2], env.goal_cell, env.goal_xy)
    qpos, done, r = [env.data.qpos.copy()], False, 0.0
    while not done:
        wp = next_waypoint(waypoints, env.data.qpos[:2])
        a = policy.act(ant_goal_obs(env.data.qpos, env.data.qvel, wp)[None], rng)[0]
        _, r, term, trunc, _ = env.step(a)
        qpos.append(env.data.qpos.copy())
        done = term or trunc
    return r > 0, qpos


def planner_success(env_id: str, episodes: int = 10, seed: int = 0, policy_path=POLICY) -> dict:
    """How well the data's own planner + ant does the test (the 'expert' of the card): success rate and
    mean steps to the goal over ``episodes`` test episodes (reset seeds ``seed``, ``seed + 1``, ...)."""
    policy = load_policy(policy_path)
    rng = np.random.default_rng(seed)
    env = AntMazeTestEnv(env_id)
    runs = [planner_episode(env, policy, rng, seed + k) for k in range(episodes)]
    env.close()
    return {"episodes": episodes, "seed": seed, "success_rate": float(np.mean([w for w, _ in runs])),
            "mean_steps": float(np.mean([len(q) - 1 for _, q in runs]))}
