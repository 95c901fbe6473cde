"""Checker for the exercise of notebook 07: the test-time loop of Algorithm 1 (one whole episode).

The loop's checker compares the student's episode with the library's ``evaluate`` (same agent, same reset
seed: the agents are deterministic), for an advantage-conditioned agent (CGM: c(s_t) asks) and a
return-conditioned one (DT: R_1 = the target, R_{t+1} = R_t - r_t), and names the likely mistakes by
replaying them: c(s) asked one step late, the return-to-go never updated or the reward added, an episode
that stops only at a fall (not at the time limit).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from cgm_lite.experiments.rollout import Agent, act, evaluate
from cgm_lite.exercises.answers import call, checker


# ----------------------------------------------------------------------------- the test-time loop


def episode_with(agent: Agent, seed: int, ask: str = "now", rtg: str = "subtract", clip: bool = True,
                 stop: str = "both", max_steps: int | None = None) -> tuple[float, int]:
    """One episode of the test-time loop from ``env.reset(seed=seed)``: (return, length). The defaults are
    the loop done right (what ``evaluate`` does); the other settings are the likely mistakes: ``ask="late"``
    (AE_t = c(s_{t-1})), ``rtg="frozen"`` / ``"add"``, ``clip=False``, ``stop="terminal"``."""
    env = gym.make(agent.env_id)
    obs, _ = env.reset(seed=seed)
    T = max_steps or env.spec.max_episode_steps
    S = np.zeros((1, T + 2, len(obs)), np.float32)
    A = np.zeros((1, T + 2, env.action_space.shape[0]), np.float32)
    C = np.zeros((1, T + 2), np.float32)
    S[0, 0] = obs
    if agent.conditioning in ("rtg", "avg-rtg"):
        C[0, 0] = agent.target_return
    ret, t = 0.0, 0
    while t < T:
        if agent.conditioning == "advantage":
            C[0, t] = agent.predictor.predict(S[:, t if ask == "now" else max(t - 1, 0)])[0]
        a_t = act(agent, S, A, C, t)[0]
        a_t = np.clip(a_t, -1.0, 1.0) if clip else a_t
        obs, r, term, trunc, _ = env.step(a_t)
        A[0, t], S[0, t + 1] = a_t, obs
        if agent.conditioning == "rtg":
            C[0, t + 1] = {"subtract": C[0, t] - r, "frozen": C[0, t], "add": C[0, t] + r}[rtg]
        elif agent.conditioning == "avg-rtg":
            C[0, t + 1] = C[0, t]
        ret, t = ret + r, t + 1
        if term or (trunc and stop == "both"):
            break
    env.close()
    return float(ret), t


LOOP_MISTAKES = [({"ask": "late"}, "ask the predictor at the state you act in: AE_t = c(s_t), before choosing a_t"),
                 ({"rtg": "frozen"}, "the return-to-go must follow the rewards: R_{t+1} = R_t - r_t"),
                 ({"rtg": "add"}, "subtract the reward received: R_{t+1} = R_t - r_t (the model is asked for what "
                                  "is still to come)"),
                 ({"stop": "terminal"}, "an episode also ends when the time limit cuts it (truncated), not only "
                                        "at a fall (terminated)")]


@checker
def check_episode_loop(fn, agents: dict, seeds=(0,)) -> None:
    """Exercise 07.1: ``fn(agent, seed)`` -> (return, length) of one episode of the test-time loop from
    ``env.reset(seed=seed)``. ``agents``: the notebook's agents; the checker uses an advantage-conditioned
    one (cgm) and a return-conditioned one (dt)."""
    for name in [a for a in ("cgm", "dt") if a in agents]:
        agent = agents[name]
        for seed in seeds:
            got = call(fn, agent, seed, what="run_episode")
            if not (isinstance(got, (tuple, list)) and len(got) == 2):
                raise AssertionError("return the pair (episode return, episode length)")
            ret, length = float(got[0]), int(got[1])
            ev = evaluate(agent, episodes=1, seed=seed, batched=False)
            want = (float(ev.returns[0]), int(ev.lengths[0]))
            if np.isclose(ret, want[0], rtol=1e-6, atol=1e-6) and length == want[1]:
                continue
            case = f"the {name} agent from reset seed {seed}"
            for change, hint in LOOP_MISTAKES:
                if ("rtg" in change and agent.conditioning != "rtg") or \
                        ("ask" in change and agent.conditioning != "advantage"):
                    continue
                if "stop" in change and want[1] < gym.make(agent.env_id).spec.max_episode_steps:
                    continue  # the episode fell before the limit: both stops agree
                bad = episode_with(agent, seed, **change)
                if np.isclose(ret, bad[0], rtol=1e-6, atol=1e-6) and length == bad[1]:
                    raise AssertionError(f"for {case}: {hint}")
            raise AssertionError(f"for {case} evaluate gives return {want[0]:.2f} over {want[1]} steps, your loop "
                                 f"{ret:.2f} over {length}")
    print("Correct: c(s_t) asks (or R_t counts down), the model acts on the last K steps, the action is "
          "clipped, and the episode ends at a fall or at the time limit: exactly what evaluate does.")
