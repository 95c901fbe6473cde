"""Train the low-level goal-reaching Ant policy (D4RL's antmaze recipe), resumably, with SBX SAC.

    python scripts/behaviour/train_ant_goal.py --total-steps 3000000

(on the 2-core box: pin it to one core, ``taskset -c 1`` with OMP/MKL threads = 1; the same command resumes).
D4RL's AntMaze datasets were made by a pretrained goal-reaching ant that follows BFS waypoints (the next
maze-cell centre) through the maze. D4RL cannot be downloaded here, so this script trains that ant; a later
script rolls it out in gymnasium-robotics' AntMaze to regenerate "play"/"diverse"-style datasets.

Every ``--snapshot-every`` env steps (and at step 0, the untrained actor) it writes, atomically:
  <out>/step_<N>.npz + .json   the actor (numpy, the ``cgm_lite.policies`` format: sample it without JAX)
                               and a card: env steps, seed, held-out evaluation (success rate, distance at
                               the end), measured env steps/s, library versions, the obs/reward definition
  <out>/resume/state.msgpack   actor, critics, targets, optimiser states, entropy coefficient, RNG keys
                               (flax msgpack, no pickle) + resume/counters.json
``<out>`` defaults to data/policies/ant-goal of this checkout. After an interruption the same command
resumes from resume/: the replay buffer is not stored, so it is refilled with ``--refill`` steps of the
current policy before updates continue.

Design
------
* Simulator: gymnasium-robotics' own ``AntMazeEnv`` (v5: Gymnasium's Ant-v5 model ``assets/ant.xml``
  inside the maze MJCF, maze_size_scaling 4 m, frame_skip 5 -> dt 0.05 s, reset_noise_scale 0) on an open
  arena (``ARENA``: 8 x 8 free cells, 32 m x 32 m, walls only at the border), so the policy is trained on
  exactly the ant and observation code that AntMaze_*-v5 (and -v4, same first 27 entries) use.
* Policy observation (29 floats): ``ant_goal_obs``
    [0:27]  AntMaze's ``obs["observation"][:27]`` = qpos[2:15] (torso z, torso quaternion w x y z, 8 joint
            angles) and qvel[0:14]; the 78 contact-force entries that v5 appends are left out (v4 has none)
    [27:29] goal - ant xy (metres), rotated into the ant's heading frame (yaw of the torso x-axis
            projected on the floor): x = ahead, y = to the left. Heading-frame goals make "walk towards
            it" the same skill whichever way the ant faces.
* Goals (training): uniform direction, distance uniform in [1, 6] m from the ant (AntMaze waypoints are
  neighbouring cell centres, 4 m apart; up to ~5.7 m diagonally from an off-centre ant), kept 0.6 m
  inside the walls. A goal counts as reached within ``REACH`` = 0.5 m (AntMaze's success radius is 0.45 m);
  it is then resampled from the ant's position, so one episode visits several goals, like a waypoint run.
* Reward per step: progress towards the goal in m/s, (d_prev - d_now) / dt, minus 0.25 * sum(a^2), plus
  10 on reaching the goal, minus 10 on termination. Dense and potential-like: it does not reward idling.
* Termination: the ant is unhealthy when its torso is upside down (torso z-axis pointing below the
  horizon) or the torso height leaves Ant-v5's healthy range [0.2, 1.0] m. Episodes are otherwise
  truncated (not terminated) after 1000 steps, the length of D4RL's antmaze episodes.
* SAC (sbx-rl): the repo's behaviour-policy settings: MLP 256-256 (actor and critics), lr 3e-4, batch 256,
  gamma 0.99, tau 0.005, automatic entropy, 1M replay buffer, 10k random steps first, 1 update per step.
* Held-out evaluation (on every card, stochastic actions as datasets will use, eval seeds disjoint from
  training): ``waypoint`` - 10 episodes, each a chain of 5 waypoints on cell centres 4 m apart with random
  turns, 1000 steps; success = all 5 reached; ``single`` - 10 episodes, one goal 3-6 m away, 300 steps.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402
from gymnasium_robotics.envs.maze.ant_maze_v5 import AntMazeEnv  # noqa: E402
from sbx import SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from cgm_lite.data.antmaze import ant_goal_obs, torso_up_z  # noqa: E402  (the policy's input, shared with the datasets)
from cgm_lite.data.policies import load_policy, save_policy  # noqa: E402
from cgm_lite.utils import atomic_write_json  # noqa: E402
from sac_common import actor_numpy, add_sac_args, check_sac_args, load_resume, refill, save_resume, versions  # noqa: E402  (this folder)

ROOT = Path(__file__).resolve().parents[2]

# Open arena: 8 x 8 free cells inside a border wall (1 = wall, 0 = free), 4 m cells.
ARENA = [[1] * 10] + [[1] + [0] * 8 + [1] for _ in range(8)] + [[1] * 10]
EPISODE_STEPS = 1000
REACH = 0.5                      # m: goal reached
GOAL_DIST = (1.0, 6.0)           # m: training goal distance from the ant
WALL_MARGIN = 0.6                # m: training goals stay this far inside the free area
CTRL_COST, REACH_BONUS, FALL_PENALTY = 0.25, 10.0, 10.0
PROPRIO = 27                     # qpos[2:15] + qvel[0:14]

OBS_DEFINITION = (
    "29 floats: AntMaze(-v5 or -v4) obs['observation'][:27] = qpos[2:15] (torso z, quaternion wxyz, 8 joint "
    "angles) + qvel[0:14]; then (goal - ant_xy) in metres rotated into the ant's heading frame "
    "(x ahead, y left; heading = yaw of the torso x-axis projected on the floor). Use ant_goal_obs().")
REWARD_DEFINITION = (
    f"(d_prev - d_now)/dt [m/s towards the goal] - {CTRL_COST}*sum(a^2) + {REACH_BONUS} on reaching "
    f"(<= {REACH} m, then a new goal {GOAL_DIST[0]}-{GOAL_DIST[1]} m away) - {FALL_PENALTY} on termination; "
    "terminated when the torso is upside down or its height leaves [0.2, 1.0] m; truncated after "
    f"{EPISODE_STEPS} steps.")


# ---------------------------------------------------------------------------------------------- the env
class AntGoalEnv(gym.Env):
    """gymnasium-robotics' AntMaze (v5) ant in an open arena, with a goal the policy must walk to.

    ``auto_goals=True`` (training): goals are sampled as the module docstring says, a new one on reaching.
    ``auto_goals=False`` (evaluation): the caller sets goals with :meth:`set_goal`; the env only reports.
    """

    metadata = {"render_modes": []}

    def __init__(self, auto_goals: bool = True):
        self.maze_env = AntMazeEnv(maze_map=ARENA, continuing_task=True, reset_target=False)
        self.maze = self.maze_env.maze
        self.sim = self.maze_env.ant_env
        self.dt = float(self.sim.dt)
        self.auto_goals = auto_goals
        self.action_space = self.maze_env.action_space
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(PROPRIO + 2,), dtype=np.float32)
        self.free_cells = [(r, c) for r, row in enumerate(ARENA) for c, v in enumerate(row) if v == 0]
        half_x = self.maze.map_width * self.maze.maze_size_scaling / 2 - self.maze.maze_size_scaling
        half_y = self.maze.map_length * self.maze.maze_size_scaling / 2 - self.maze.maze_size_scaling
        self.goal_box = np.array([half_x - WALL_MARGIN, half_y - WALL_MARGIN])  # |x|, |y| of free goals
        self.goal = np.zeros(2)
        self._maze_obs = None
        self._t = 0
        self._seeded = False

    # -- goals
    def cell_xy(self, cell) -> np.ndarray:
        return self.maze.cell_rowcol_to_xy(np.asarray(cell))

    def set_goal(self, goal_xy) -> None:
        self.goal = np.asarray(goal_xy, dtype=np.float64).copy()
        self.maze_env.goal = self.goal.copy()   # also moves AntMaze's target marker (for rendering)
        self.maze_env.update_target_site_pos()
        self._dist = self.distance()

    def sample_goal(self) -> np.ndarray:
        xy = self.ant_xy()
        for _ in range(100):
            ang = self.np_random.uniform(-np.pi, np.pi)
            d = self.np_random.uniform(*GOAL_DIST)
            g = xy + d * np.array([np.cos(ang), np.sin(ang)])
            if np.all(np.abs(g) <= self.goal_box):
                return g
        return np.clip(xy + self.np_random.uniform(-3, 3, 2), -self.goal_box, self.goal_box)

    # -- state
    def ant_xy(self) -> np.ndarray:
        return self.sim.data.qpos[:2].copy()

    def distance(self) -> float:
        return float(np.linalg.norm(self.goal - self.sim.data.qpos[:2]))

    def _obs(self) -> np.ndarray:
        return ant_goal_obs(self.sim.data.qpos, self.sim.data.qvel, self.goal)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        cell = options.get("reset_cell")
        if cell is None:
            cell = self.free_cells[self.np_random.integers(len(self.free_cells))]
        inner_seed = None
        if not self._seeded or seed is not None:  # seed AntMaze once (its reset-position noise)
            inner_seed = int(self.np_random.integers(2**31))
            self._seeded = True
        obs, _ = self.maze_env.reset(seed=inner_seed, options={"reset_cell": np.asarray(cell),
                                                                "goal_cell": np.asarray(cell)})
        self._maze_obs = obs["observation"]
        self._t = 0
        self.set_goal(options["goal"] if options.get("goal") is not None else self.sample_goal())
        return self._obs(), {"goal": self.goal.copy(), "distance": self._dist}

    def step(self, action):
        obs, _, _, _, _ = self.maze_env.step(action)
        self._maze_obs = obs["observation"]
        self._t += 1
        qpos = self.sim.data.qpos
        d = self.distance()
        reward = (self._dist - d) / self.dt - CTRL_COST * float(np.sum(np.square(action)))
        reached = d <= REACH
        info = {"distance": d, "reached": bool(reached), "goal": self.goal.copy()}
        if reached and self.auto_goals:
            reward += REACH_BONUS
            self.set_goal(self.sample_goal())
        else:
            self._dist = d
        terminated = bool(torso_up_z(qpos) < 0.0 or not (0.2 <= qpos[2] <= 1.0))
        if terminated:
            reward -= FALL_PENALTY
        truncated = self._t >= EPISODE_STEPS
        return self._obs(), float(reward), terminated, truncated, info

    def close(self):
        self.maze_env.close()


def check_layout(env: AntGoalEnv) -> dict:
    """Design check: AntMaze-v5's and -v4's observation[:27] is qpos[2:] + qvel of the same ant model."""
    import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    q, v = env.sim.data.qpos, env.sim.data.qvel
    assert q.shape == (15,) and v.shape == (14,), (q.shape, v.shape)
    assert np.allclose(env._maze_obs[:PROPRIO], np.concatenate([q[2:], v])), "v5 layout changed"
    out = {"v5_observation_size": int(env._maze_obs.shape[0])}
    for eid in ("AntMaze_UMaze-v5", "AntMaze_UMaze-v4"):
        e = gym.make(eid)
        o, _ = e.reset(seed=0)
        for _ in range(5):
            o, *_ = e.step(e.action_space.sample())
        u = e.unwrapped
        sim = u.ant_env
        assert np.allclose(o["observation"][:PROPRIO], np.concatenate([sim.data.qpos[2:], sim.data.qvel]))
        assert np.allclose(o["achieved_goal"], sim.data.qpos[:2])
        same = (sim.model.nq == env.sim.model.nq and sim.model.nu == env.sim.model.nu
                and np.allclose(sim.model.actuator_gear, env.sim.model.actuator_gear)
                and np.allclose(sim.model.body_mass, env.sim.model.body_mass)
                and sim.frame_skip == env.sim.frame_skip
                and np.isclose(sim.model.opt.timestep, env.sim.model.opt.timestep))
        assert same, f"{eid}'s ant differs from the training ant"
        out[eid] = {"observation_size": int(o["observation"].shape[0]), "same_ant": bool(same)}
        e.close()
    return out


# ----------------------------------------------------------------------------------------- evaluation
def waypoint_chain(rng: np.random.Generator, start, n: int, env: AntGoalEnv) -> list:
    """``n`` cell centres, each a free 4-neighbour of the previous one (no immediate back-tracking)."""
    free = set(env.free_cells)
    cells, prev = [tuple(start)], None
    for _ in range(n):
        r, c = cells[-1]
        nbrs = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if (r + dr, c + dc) in free and (r + dr, c + dc) != prev]
        prev = cells[-1]
        cells.append(nbrs[rng.integers(len(nbrs))])
    return [env.cell_xy(cell) for cell in cells[1:]]


def evaluate(path: Path, episodes: int, seed: int, mode: str, stochastic: bool = True) -> dict:
    """Run the exported numpy policy on held-out goals (lock-step over ``episodes`` envs)."""
    policy = load_policy(path)
    rng = np.random.default_rng(seed)
    envs = [AntGoalEnv(auto_goals=False) for _ in range(episodes)]
    n_way = 5 if mode == "waypoint" else 1
    horizon = EPISODE_STEPS if mode == "waypoint" else 300
    plans, obs = [], []
    for i, env in enumerate(envs):
        start = env.free_cells[rng.integers(len(env.free_cells))]
        if mode == "waypoint":
            plan = waypoint_chain(rng, start, n_way, env)
        else:
            for _ in range(100):
                ang, d = rng.uniform(-np.pi, np.pi), rng.uniform(3.0, 6.0)
                g = env.cell_xy(start) + d * np.array([np.cos(ang), np.sin(ang)])
                if np.all(np.abs(g) <= env.goal_box):
                    break
            plan = [g]
        o, _ = env.reset(seed=seed + i, options={"reset_cell": start, "goal": plan[0]})
        plans.append(plan)
        obs.append(o)
    reached = np.zeros(episodes, int)
    alive = np.ones(episodes, bool)
    final_d = np.zeros(episodes)
    fell = np.zeros(episodes, bool)
    for _ in range(horizon):
        acts = policy.act(np.stack(obs), rng if stochastic else None)
        for i, env in enumerate(envs):
            if not alive[i]:
                continue
            o, _, term, _, info = env.step(acts[i])
            final_d[i] = info["distance"]
            if info["reached"]:
                reached[i] += 1
                if reached[i] == n_way:
                    alive[i] = False
                    continue
                env.set_goal(plans[i][reached[i]])
                o = env._obs()
            if term:
                fell[i], alive[i] = True, False
            obs[i] = o
        if not alive.any():
            break
    for env in envs:
        env.close()
    done = reached == n_way
    return {"mode": mode, "episodes": episodes, "seed": seed, "horizon_steps": horizon,
            "waypoints_per_episode": n_way, "sampling": "stochastic" if stochastic else "deterministic",
            "success_rate": round(float(done.mean()), 3),
            "mean_goals_reached": round(float(reached.mean()), 2),
            "mean_final_distance_m": round(float(final_d.mean()), 2),
            "fell_rate": round(float(fell.mean()), 3)}


# ------------------------------------------------------------------------------------------- training
def write_snapshot(model: SAC, out: Path, args, rate: float | None, layout: dict) -> None:
    n = int(model.num_timesteps)
    path = out / f"step_{n:07d}.npz"
    card = {"env": "ant-goal (gymnasium-robotics AntMazeEnv v5 ant, open 8x8-cell arena)",
            "algorithm": "SAC (sbx-rl)", "env_steps": n, "seed": args.seed,
            "observation": OBS_DEFINITION, "reward": REWARD_DEFINITION,
            "goals": f"training: uniform direction, {GOAL_DIST[0]}-{GOAL_DIST[1]} m away, resampled on "
                     f"reaching (<= {REACH} m); dt {model.get_env().get_attr('dt')[0]} s per step",
            "hyperparameters": {"learning_starts": args.learning_starts, "batch_size": 256,
                                "learning_rate": 3e-4, "gamma": 0.99, "tau": 0.005,
                                "net_arch": [256, 256], "buffer_size": args.buffer_size},
            "train_env_steps_per_s": None if rate is None else round(rate, 1),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, 1 used (taskset), CPU only",
            "versions": versions("gymnasium_robotics"), "layout_check": layout}
    save_policy(path, actor_numpy(model), card)
    t0 = time.time()
    ev_seed = 1_000_000 + n  # training envs use seeds < 1e6
    card["evaluation"] = {
        "waypoint": evaluate(path, args.eval_episodes, ev_seed, "waypoint"),
        "waypoint_deterministic": evaluate(path, args.eval_episodes, ev_seed, "waypoint", stochastic=False),
        "single": evaluate(path, args.eval_episodes, ev_seed + 500, "single")}
    card["success_rate"] = card["evaluation"]["waypoint"]["success_rate"]
    card["mean_final_distance_m"] = card["evaluation"]["waypoint"]["mean_final_distance_m"]
    card["evaluation_seconds"] = round(time.time() - t0, 1)
    atomic_write_json(path.with_suffix(".json"), card)
    ev = card["evaluation"]
    print(f"[ant-goal] snapshot {path.name}: waypoint success {ev['waypoint']['success_rate']:.2f} "
          f"(goals {ev['waypoint']['mean_goals_reached']}/5, final dist "
          f"{ev['waypoint']['mean_final_distance_m']} m, det success "
          f"{ev['waypoint_deterministic']['success_rate']:.2f}), single success "
          f"{ev['single']['success_rate']:.2f}  [eval {card['evaluation_seconds']} s]", flush=True)


class Snapshots(BaseCallback):
    """Writes a snapshot + card and the resume state every ``every`` env steps; logs progress."""

    def __init__(self, out: Path, args, t0_steps: int, layout: dict):
        super().__init__()
        self.out, self.args, self.layout = out, args, layout
        self.t_last, self.steps_last = time.time(), t0_steps
        self.seg_start_t, self.seg_start_steps = time.time(), t0_steps
        self.ep_returns: list[float] = []
        self.goals_reached = 0
        self.ep_goals: list[int] = []
        self.falls: list[bool] = []

    def _on_step(self) -> bool:
        for info, done in zip(self.locals.get("infos", []), self.locals.get("dones", [])):
            self.goals_reached += int(info.get("reached", False))
            if "episode" in info:
                self.ep_returns.append(float(info["episode"]["r"]))
                self.ep_goals.append(self.goals_reached)
                self.falls.append(not info.get("TimeLimit.truncated", False))
                self.goals_reached = 0
        n = self.num_timesteps
        if n % 5000 == 0:
            now = time.time()
            rate = (n - self.steps_last) / max(now - self.t_last, 1e-9)
            self.t_last, self.steps_last = now, n
            last = lambda xs: np.mean(xs[-10:]) if xs else float("nan")  # noqa: E731
            print(f"[ant-goal] step {n:>8d}  {rate:6.1f} steps/s  last-10 episodes: return "
                  f"{last(self.ep_returns):8.1f}  goals {last(self.ep_goals):5.2f}  fell "
                  f"{last(self.falls):4.2f}", flush=True)
        if n % self.args.snapshot_every == 0:
            # seconds spent in snapshots count in the rate: it is the rate a resumed run really gets
            rate = (n - self.seg_start_steps) / max(time.time() - self.seg_start_t, 1e-9)
            write_snapshot(self.model, self.out, self.args, rate=rate, layout=self.layout)
            save_resume(self.model, self.out)
        return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_sac_args(ap, snapshot_every=50_000)
    ap.add_argument("--out", type=Path, default=None, help="default data/policies/ant-goal of this checkout")
    args = ap.parse_args(argv)
    check_sac_args(ap, args)
    if args.snapshot_every % 5000:
        ap.error("--snapshot-every must be a multiple of 5000")
    out = args.out or ROOT / "data" / "policies" / "ant-goal"
    out.mkdir(parents=True, exist_ok=True)

    from stable_baselines3.common.monitor import Monitor
    train_env = AntGoalEnv(auto_goals=True)
    layout = check_layout(AntGoalEnv(auto_goals=True))
    model = SAC("MlpPolicy", Monitor(train_env), seed=args.seed, learning_starts=args.learning_starts,
                buffer_size=args.buffer_size, policy_kwargs={"net_arch": [256, 256]}, verbose=0)
    start = 0
    if (out / "resume" / "counters.json").exists():
        start = load_resume(model, out)
        print(f"[ant-goal] resuming at step {start}; refilling the buffer with {args.refill} policy steps",
              flush=True)
        refill(model, args.refill, seed=args.seed + start)
    else:
        model._setup_learn(total_timesteps=0)
        write_snapshot(model, out, args, rate=None, layout=layout)  # step 0: the untrained actor
    if start >= args.total_steps:
        print(f"[ant-goal] already at {start} >= {args.total_steps} steps; nothing to do")
        return 0
    model.learn(total_timesteps=args.total_steps - start, callback=Snapshots(out, args, start, layout),
                reset_num_timesteps=False, progress_bar=False)
    save_resume(model, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
