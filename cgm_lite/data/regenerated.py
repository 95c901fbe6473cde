"""Offline datasets: D4RL-style levels regenerated from our behaviour policies, cached and validated.

D4RL cannot be downloaded on our machines, so each dataset is a *recipe*: which behaviour-policy
snapshots (``data/policies/<env>/``), how many transitions, sampled stochastically, with a seed.
``load_dataset(name)`` generates a dataset on first use (progress bar), stores it atomically in a cache
folder that git ignores, and validates it on every load. Same name, size and seed -> same arrays on the
same kind of processor (another kind can give other arrays of one recipe: README, "One recipe, other
processors"; ``cgm_lite.experiments.pipeline.dataset_arrays_hash`` tells them apart).

Levels follow D4RL (Fu et al. 2020, "D4RL: datasets for deep data-driven RL"):
    random         the untrained actor (step 0 snapshot)
    medium         the snapshot chosen as "medium" (about 1/3 of expert return)
    expert         the best snapshot
    medium-replay  the training history up to medium: uniform-random warm-up, then each snapshot in turn
                   for the env steps it was in charge of (a re-enactment of the SAC replay buffer)
    medium-expert  medium + expert, concatenated
The snapshot chosen for each level is recorded in ``data/policies/<env>/levels.json`` with its card.
"""
from __future__ import annotations

import difflib
import hashlib
import json
import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

from cgm_lite.data import antmaze, mazes
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.policies import BehaviourPolicy, load_policy
from cgm_lite.glbackend import check_mujoco_importable
from cgm_lite.utils import progress_bar

ROOT = Path(__file__).resolve().parents[2]  # the repository (cgm_lite/data/regenerated.py)
POLICY_DIR = ROOT / "data" / "policies"
ENVS = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}
LEVELS = ("random", "medium", "medium-replay", "expert", "medium-expert")
LOCOMOTION_NAMES = tuple(f"{e}-{lv}" for e in ENVS for lv in LEVELS)
# PointMaze (cgm_lite/data/mazes.py): a planner + controller stream, sparse or dense reward for the test goal
MAZE_NAMES = tuple(f"pointmaze-{m}{r}" for m in mazes.MAZE_ENVS for r in ("", "-dense"))
# AntMaze (cgm_lite/data/antmaze.py): the goal-reaching ant trained here, steered by the same planner
ANTMAZE_NAMES = tuple(f"antmaze-{n}" for n in antmaze.DATASETS)
NAMES = LOCOMOTION_NAMES + MAZE_NAMES + ANTMAZE_NAMES
MAZE_RECIPE = [mazes.P_GAIN, mazes.D_GAIN, mazes.ACTION_NOISE, mazes.GOAL_RADIUS, mazes.EPISODE_STEPS]
ANTMAZE_RECIPE = [antmaze.EPISODE_STEPS, antmaze.GOAL_RADIUS, antmaze.GOAL_NOISE]  # + the play lists (play)
DEFAULT_SIZE = 200_000
MAX_SIZE = 1_000_000
FORMAT_VERSION = 1


def default_cache_dir() -> Path:
    """``$CGM_LITE_CACHE``, else ``cache/datasets`` in the repository (git-ignored)."""
    env = os.environ.get("CGM_LITE_CACHE")
    return Path(env) if env else ROOT / "cache" / "datasets"


def parse_name(name: str) -> tuple[str, str]:
    """'hopper-medium-replay' -> ('hopper', 'medium-replay'); unknown names list the valid ones."""
    if not isinstance(name, str) or name not in NAMES:
        close = difflib.get_close_matches(str(name), NAMES, n=1, cutoff=0.5)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown dataset {name!r}.{hint} Valid names: {', '.join(NAMES)}")
    env, level = name.split("-", 1)
    return env, level


def levels(env: str) -> dict:
    """The level -> snapshot table of ``data/policies/<env>/levels.json``."""
    path = POLICY_DIR / env / "levels.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: behaviour policies for {env} were not trained yet "
                                "(scripts/behaviour/train_sac.py, then scripts/behaviour/choose_levels.py)")
    return json.loads(path.read_text())


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def recipe(name: str, size: int | None = None, seed: int = 0) -> dict:
    """Everything that determines the arrays of ``name``: segments of (policy file, transitions)."""
    env, level = parse_name(name)
    if size is not None and (not isinstance(size, (int, np.integer)) or isinstance(size, bool)):
        raise ValueError(f"size must be a positive integer, got {size!r}")
    if size is not None and not 0 < size <= MAX_SIZE:
        raise ValueError(f"size must be in 1..{MAX_SIZE:,}, got {size}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if env == "pointmaze":
        maze = level.removesuffix("-dense")
        n = int(size or mazes.DEFAULT_SIZES[maze])
        return {"name": name, "env_id": mazes.MAZE_ENVS[maze], "seed": int(seed), "segments": [("pointmaze", n)],
                "maze": maze, "reward": "dense" if level.endswith("-dense") else "sparse",
                "fingerprint": hashlib.sha256(json.dumps([FORMAT_VERSION, name, seed, n, MAZE_RECIPE]).encode())
                .hexdigest()[:12]}
    if env == "antmaze":
        n = int(size or antmaze.DEFAULT_SIZES[level])
        policy, (maze, goals) = antmaze.POLICY, antmaze.parse(level)
        plays = [antmaze.PLAY_STARTS[maze], antmaze.PLAY_GOALS[maze]] if goals == "play" else []
        return {"name": name, "env_id": antmaze.MAZE_ENVS[maze], "seed": int(seed),
                "segments": [(str(policy), n)], "antmaze": level,
                "fingerprint": hashlib.sha256(json.dumps([FORMAT_VERSION, name, seed, n, ANTMAZE_RECIPE + plays,
                                                          _file_hash(policy)]).encode()).hexdigest()[:12]}
    table = levels(env)
    snap = lambda key: POLICY_DIR / env / table[key]  # noqa: E731
    if level in ("random", "medium", "expert"):
        segments = [(str(snap(level)), int(size or DEFAULT_SIZE))]
    elif level == "medium-expert":
        n = int(size or DEFAULT_SIZE)
        segments = [(str(snap("medium")), n - n // 2), (str(snap("expert")), n // 2)]
    else:  # medium-replay: the history of the training run up to the medium snapshot
        history = table["history"]  # [[file, env_step], ...] in training order, up to medium
        warmup = int(table.get("learning_starts", 10_000))
        steps = [h[1] for h in history]
        parts = [("uniform", warmup)] + [(str(POLICY_DIR / env / f), b - max(a, warmup))
                                         for (f, a), b in zip(history[:-1], steps[1:]) if b > warmup]
        total = sum(n for _, n in parts)
        scale = 1.0 if size is None else size / total
        segments = [(p, max(1, round(n * scale))) for p, n in parts]
        segments[-1] = (segments[-1][0], segments[-1][1] + (int(size or total) - sum(n for _, n in segments)))
    hashed = [(Path(p).name if p != "uniform" else p, n,
               _file_hash(Path(p)) if p != "uniform" else "") for p, n in segments]
    return {"name": name, "env_id": ENVS[env], "seed": int(seed), "segments": segments,
            "fingerprint": hashlib.sha256(json.dumps([FORMAT_VERSION, name, seed, hashed]).encode())
            .hexdigest()[:12]}


def expert_start(ds: OfflineDataset) -> int:
    """Where the expert part of a medium-expert dataset begins: its recipe puts the medium policy's
    transitions first (``meta["segments"]``), each part's episodes inside it. Refused for another level."""
    level = parse_name(ds.name)[1]
    if level != "medium-expert":
        raise ValueError(f"{ds.name} is a {level} dataset: only a medium-expert one has a medium and an expert part")
    (_, n_medium), _ = ds.meta["segments"]
    return int(n_medium)


def collect(env_id: str, policy: BehaviourPolicy | None, n: int, seed: int, n_envs: int = 8,
            progress=None) -> dict[str, np.ndarray]:
    """``n`` transitions of ``policy`` (stochastic; ``None`` = uniform random actions) in ``n_envs`` envs.

    Each env's transitions are stored contiguously, so episodes stay contiguous. Episodes that the
    collection cuts short are marked as timeouts (they were truncated, not terminated).
    """
    check_mujoco_importable()

    n_envs = max(1, min(n_envs, n))
    quota = [n // n_envs + (i < n % n_envs) for i in range(n_envs)]
    envs = [gym.make(env_id) for _ in range(n_envs)]
    rng = np.random.default_rng(seed)
    if policy is not None and policy.obs_dim != envs[0].observation_space.shape[0]:
        raise ValueError(f"policy takes observations of size {policy.obs_dim}, {env_id} gives "
                         f"{envs[0].observation_space.shape[0]}")
    buf = [{k: [] for k in ("observations", "actions", "rewards", "next_observations", "terminals",
                            "timeouts", "qpos", "qvel")} for _ in envs]
    obs = np.stack([e.reset(seed=seed * 1000 + i)[0] for i, e in enumerate(envs)])
    active = [q > 0 for q in quota]
    while any(active):
        idx = [i for i, a in enumerate(active) if a]
        if policy is None:
            act = rng.uniform(-1, 1, size=(len(idx), envs[0].action_space.shape[0])).astype(np.float32)
        else:
            act = policy.act(obs[idx], rng).astype(np.float32)
        for j, i in enumerate(idx):
            e, b = envs[i], buf[i]
            b["qpos"].append(e.unwrapped.data.qpos.copy())
            b["qvel"].append(e.unwrapped.data.qvel.copy())
            nxt, r, term, trunc, _ = e.step(act[j])
            done_quota = len(b["rewards"]) + 1 >= quota[i]
            for k, v in zip(("observations", "actions", "rewards", "next_observations", "terminals"),
                            (obs[i].copy(), act[j], r, nxt, term)):
                b[k].append(v)
            b["timeouts"].append(bool((trunc or done_quota) and not term))
            if done_quota:
                active[i] = False
            obs[i] = e.reset()[0] if (term or trunc) else nxt
        if progress is not None:
            progress.update(len(idx))
    for e in envs:
        e.close()
    out = {k: np.concatenate([np.asarray(b[k]) for b in buf]) for k in buf[0]}
    return out


def generate(name: str, size: int | None = None, seed: int = 0, progress: bool = True) -> OfflineDataset:
    """Build the dataset of ``recipe(name, size, seed)`` from the behaviour policies (no cache)."""
    rec = recipe(name, size, seed)
    total = sum(n for _, n in rec["segments"])
    if "maze" in rec:
        return _generate_maze(rec, total, seed, progress)
    if "antmaze" in rec:
        return _generate_antmaze(rec, total, seed, progress)
    parts = []
    bar = progress_bar(total, desc=f"generating {name}", disable=not progress)  # lines in a log file
    try:
        for k, (path, n) in enumerate(rec["segments"]):
            policy = None if path == "uniform" else load_policy(path)
            parts.append(collect(rec["env_id"], policy, n, seed=seed * 100_003 + k, progress=bar))
    finally:
        bar.close()
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    meta = {"fingerprint": rec["fingerprint"], "seed": seed, "format": FORMAT_VERSION,
            "segments": [[Path(p).name if p != "uniform" else p, n] for p, n in rec["segments"]]}
    return OfflineDataset(**arrays, name=name, env_id=rec["env_id"], meta=meta)


def _generate_maze(rec: dict, total: int, seed: int, progress: bool) -> OfflineDataset:
    bar = progress_bar(total, desc=f"generating {rec['name']}", disable=not progress)
    try:
        arrays = mazes.generate_pointmaze(rec["maze"], total, seed, rec["reward"], progress=bar)
    finally:
        bar.close()
    reached = int(arrays.pop("goals_reached"))
    mazes.register()
    env = gym.make(rec["env_id"]).unwrapped
    start, goal = mazes.test_cells(env.maze.maze_map)
    env.close()
    meta = {"fingerprint": rec["fingerprint"], "seed": seed, "format": FORMAT_VERSION, "segments": [["pointmaze", total]],
            "controller_goals_reached": reached, "test_start_cell": list(start), "test_goal_cell": list(goal),
            "reward": rec["reward"]}
    return OfflineDataset(**arrays, name=rec["name"], env_id=rec["env_id"], meta=meta)


def _generate_antmaze(rec: dict, total: int, seed: int, progress: bool) -> OfflineDataset:
    check_mujoco_importable()
    bar = progress_bar(total, desc=f"generating {rec['name']}", disable=not progress)
    try:
        arrays = antmaze.generate_antmaze(rec["antmaze"], total, seed, progress=bar)
    finally:
        bar.close()
    stats = {k: int(arrays.pop(k)) for k in ("goals_reached", "flips", "episodes", "episodes_at_test_goal")}
    level, goals = antmaze.parse(rec["antmaze"])
    env = antmaze.AntMazeTestEnv(rec["env_id"])
    start, goal = env.start_cell, env.goal_cell
    env.close()
    meta = {"fingerprint": rec["fingerprint"], "seed": seed, "format": FORMAT_VERSION,
            "segments": [[Path(rec["segments"][0][0]).name, total]], "goals": goals, "reward": "sparse",
            "test_start_cell": list(start), "test_goal_cell": list(goal)} | stats
    return OfflineDataset(**arrays, name=rec["name"], env_id=rec["env_id"], meta=meta)


def cache_path(name: str, size: int | None = None, seed: int = 0, cache_dir=None) -> Path:
    rec = recipe(name, size, seed)
    total = sum(n for _, n in rec["segments"])
    return Path(cache_dir or default_cache_dir()) / f"{name}-{total}-seed{seed}-{rec['fingerprint']}.npz"


def load_dataset(name: str, size: int | None = None, cache_dir=None, seed: int = 0,
                 progress: bool = True) -> OfflineDataset:
    """Load ``name`` from the cache, generating (and caching) it on first use.

    ``size``: transitions (default 200k for random/medium/expert/medium-expert, the training history's
    length for medium-replay; at most 1M). A cached file that is corrupt, truncated, or does not match
    its recipe is reported, regenerated and replaced: never silently used.
    """
    path = cache_path(name, size, seed, cache_dir)
    rec = recipe(name, size, seed)
    if path.exists():
        try:
            ds = OfflineDataset.load(path)
            expected = sum(n for _, n in rec["segments"])
            if ds.meta.get("fingerprint") != rec["fingerprint"] or len(ds) != expected:
                raise ValueError(f"it does not match its recipe ({len(ds)} transitions, expected {expected})")
            check_env_shapes(ds)
            return ds
        except ValueError as e:
            warnings.warn(f"cached dataset {path} is unusable ({e}); regenerating it", stacklevel=2)
    ds = generate(name, size, seed, progress=progress)
    ds.save(path)
    return ds


def check_env_shapes(ds: OfflineDataset) -> None:
    """Observation/action sizes must match the env the dataset claims to come from."""
    if ds.env_id is None:
        return
    check_mujoco_importable()
    if ds.env_id.startswith(("PointMaze", "AntMaze")):
        mazes.register()
    env = antmaze.AntMazeTestEnv(ds.env_id) if ds.env_id in antmaze.LEVEL_OF else gym.make(ds.env_id)
    space = env.observation_space
    o = (space["observation"] if isinstance(space, gym.spaces.Dict) else space).shape[0]
    a = env.action_space.shape[0]
    env.close()
    if ds.obs_dim != o or ds.act_dim != a:
        raise ValueError(f"dataset {ds.name!r} has observations of size {ds.obs_dim} and actions of size "
                         f"{ds.act_dim}, but {ds.env_id} has {o} and {a}")
