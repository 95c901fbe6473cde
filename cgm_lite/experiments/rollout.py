"""The test-time loop (paper, Algorithm 1, testing phase) and batched evaluation.

At every step t of an episode:
    CGM        c(s_t) -> AE_t (the predictor of Eq. 7); the model reads the last K (AE, s, a) and gives a_t
    CGM No-AE  the conditioning is a return-to-go: R_1 = target, R_{t+1} = R_t - r_t (DT's loop)
    DT         the same decreasing return-to-go loop (ACT: DT's network, fed c(s_t) like CGM)
    RvS        a_t = pi(s_t, omega) with a constant target omega (the average reward still to come)
    BC, IQL, CQL   a_t = pi(s_t)
then the env steps. ``evaluate`` runs E episodes *batched*: E envs advance in lockstep and one model call
serves all that are still running, which is what makes evaluation several times faster than running the
episodes one after the other (``batched=False``).

An :class:`Agent` bundles what the loop needs (model, state statistics, predictor or target return); the
training CLI stores it in the checkpoint and :func:`cgm_lite.experiments.pipeline.load_agent` rebuilds it,
checking the env.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch

from cgm_lite.agents.registry import algo_spec
from cgm_lite.data import antmaze, mazes
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.data.scores import normalized_score
from cgm_lite.glbackend import check_mujoco_importable
from cgm_lite.utils import check_arg


@dataclass
class Agent:
    algo: str                              # a name of cgm_lite.agents.registry.ALGOS
    model: torch.nn.Module
    normalizer: ObsNormalizer              # the training data's statistics (the predictor uses the same)
    context: int
    env_id: str
    predictor: object | None = None        # CGM: anything with .predict(raw_obs (E, obs)) -> (E,)
    target_return: float | None = None     # return-conditioned agents: the return-to-go of step 1 (RvS: omega)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        spec = algo_spec(self.algo)
        self.conditioning, self.batches = spec.conditioning, spec.batches
        if self.conditioning == "advantage" and self.predictor is None:
            raise ValueError(f"a {self.algo} agent needs its predictor c(s) (Eq. 7) to supply advantages")
        if self.conditioning in ("rtg", "avg-rtg") and self.target_return is None:
            raise ValueError(f"a {self.algo} agent needs a target_return for its return-conditioned loop")


@dataclass
class EvalResult:
    returns: np.ndarray       # raw episode returns (E,)
    normalized: np.ndarray    # D4RL-normalised (E,)
    lengths: np.ndarray       # steps per episode (E,)
    qpos: list | None = None  # per episode (T+1, nq) when record_states=True
    success: np.ndarray | None = None  # maze tests: whether each episode reached the goal (info["success"])

    def summary(self) -> dict:
        out = {"episodes": int(len(self.returns)), "return_mean": float(self.returns.mean()),
               "return_std": float(self.returns.std()), "normalized_mean": float(self.normalized.mean()),
               "normalized_std": float(self.normalized.std()), "length_mean": float(self.lengths.mean())}
        if self.success is not None:
            out["success_rate"] = float(self.success.mean())
        return out


def make_env(env_id: str) -> gym.Env:
    """The env an agent is tested in: Gymnasium's MuJoCo env, or the test of a maze dataset: fixed start
    and goal, the point's or the ant's state as observation (:class:`cgm_lite.data.mazes.MazeTestEnv`,
    :class:`cgm_lite.data.antmaze.AntMazeTestEnv`)."""
    if env_id in mazes.LEVEL_OF:
        return mazes.MazeTestEnv(env_id)
    if env_id in antmaze.LEVEL_OF:
        return antmaze.AntMazeTestEnv(env_id)
    return gym.make(env_id)


@torch.inference_mode()
def act(agent: Agent, states, actions, conds, t: int) -> np.ndarray:
    """a_t for a batch of E episodes that are all at step t, from their histories (E, >=t+1, ...)."""
    if agent.batches == "transitions":  # an MLP agent: the current state (and its target) only
        s = torch.from_numpy(agent.normalizer.transform(states[:, t]))
        return agent.model.act(s, torch.from_numpy(np.ascontiguousarray(conds[:, t]))).numpy()
    K = agent.context
    lo = max(0, t + 1 - K)
    n = t + 1 - lo
    E = states.shape[0]
    s = np.zeros((E, K, states.shape[2]), np.float32)
    a = np.zeros((E, K, actions.shape[2]), np.float32)
    c = np.zeros((E, K), np.float32)
    mask = np.zeros((E, K), bool)
    steps = np.zeros((E, K), np.int64)
    s[:, K - n:] = agent.normalizer.transform(states[:, lo:t + 1])
    a[:, K - n:] = actions[:, lo:t + 1]
    a[:, -1] = 0.0  # a_t is what we are about to choose (the models never read it for a_t anyway)
    c[:, K - n:] = conds[:, lo:t + 1]
    mask[:, K - n:] = True
    steps[:, K - n:] = np.arange(lo, t + 1)
    pred = agent.model(torch.from_numpy(s), torch.from_numpy(a), torch.from_numpy(c),
                       torch.from_numpy(mask), torch.from_numpy(steps))
    return pred[:, -1].numpy()


def _run(agent: Agent, seeds: list[int], max_steps: int, record_states: bool):
    """Episodes with the given reset seeds, all advancing in lockstep."""
    check_mujoco_importable()
    envs = [make_env(agent.env_id) for _ in seeds]
    obs_dim, act_dim = envs[0].observation_space.shape[0], envs[0].action_space.shape[0]
    if agent.normalizer.obs_dim != obs_dim:
        raise ValueError(f"the agent takes observations of size {agent.normalizer.obs_dim}, "
                         f"{agent.env_id} gives {obs_dim}")
    limit = min(max_steps, envs[0].spec.max_episode_steps or max_steps)
    E = len(envs)
    states = np.zeros((E, limit + 1, obs_dim), np.float32)
    actions = np.zeros((E, limit + 1, act_dim), np.float32)
    conds = np.zeros((E, limit + 1), np.float32)
    returns, lengths = np.zeros(E), np.zeros(E, np.int64)
    success, reports_success = np.zeros(E, bool), False
    qpos = [[] for _ in envs]
    for i, (env, sd) in enumerate(zip(envs, seeds)):
        states[i, 0] = env.reset(seed=sd)[0]
        if record_states:
            qpos[i].append(env.unwrapped.data.qpos.copy())
    if agent.conditioning in ("rtg", "avg-rtg"):
        conds[:, 0] = agent.target_return
    alive = np.ones(E, bool)
    for t in range(limit):
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        if agent.conditioning == "advantage":
            conds[idx, t] = np.asarray(agent.predictor.predict(states[idx, t]), np.float32).reshape(-1)
        a = np.clip(act(agent, states[idx], actions[idx], conds[idx], t), -1.0, 1.0)
        for j, i in enumerate(idx):
            actions[i, t] = a[j]
            nxt, r, term, trunc, info = envs[i].step(a[j])
            if "success" in info:  # the maze tests: at the goal at this step
                reports_success = True
                success[i] |= bool(info["success"])
            returns[i] += r
            lengths[i] += 1
            states[i, t + 1] = nxt
            # R_{t+1} = R_t - r_t in the RTG loop; RvS's omega stays; c(s) overwrites it for CGM / ACT
            conds[i, t + 1] = conds[i, t] - (r if agent.conditioning == "rtg" else 0.0)
            if record_states:
                qpos[i].append(envs[i].unwrapped.data.qpos.copy())
            if term or trunc:
                alive[i] = False
    for env in envs:
        env.close()
    return (returns, lengths, [np.array(q) for q in qpos] if record_states else None,
            success if reports_success else None)


def evaluate(agent: Agent, episodes: int = 10, seed: int = 0, batched: bool = True,
             max_steps: int = 1000, record_states: bool = False) -> EvalResult:
    """Run ``episodes`` episodes (reset seeds seed, seed+1, ...); raw and D4RL-normalised returns.

    ``batched=False`` runs them one after the other (same seeds, same returns up to float rounding
    of batched matrix products): the baseline of ``benchmarks/bench_evaluate.py``.
    """
    check_arg("episodes", episodes, integer=True, lo=1)
    check_arg("max_steps", max_steps, integer=True, lo=1)
    agent.model.eval()
    seeds = [seed + i for i in range(episodes)]
    if batched:
        returns, lengths, qpos, success = _run(agent, seeds, max_steps, record_states)
    else:
        runs = [_run(agent, [s], max_steps, record_states) for s in seeds]
        returns = np.concatenate([r[0] for r in runs])
        lengths = np.concatenate([r[1] for r in runs])
        qpos = [r[2][0] for r in runs] if record_states else None
        success = None if runs[0][3] is None else np.concatenate([r[3] for r in runs])
    return EvalResult(returns, np.asarray(normalized_score(agent.env_id, returns)).reshape(-1), lengths,
                      qpos, success)
