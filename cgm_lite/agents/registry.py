"""The one registry of algorithms: what each ``--algo`` trains, on which conditioning and batches, with
which model. Training (:mod:`cgm_lite.experiments.pipeline`) and evaluation read everything from here.

    algo      conditioning   batches       model
    cgm       advantage      windows       CGM (Eq. 8-16), AE labels from the advantage module (Eq. 2-7)
    cgm-noae  rtg            windows       CGM on returns-to-go (the paper's ablation I)
    dt        rtg            windows       Decision Transformer (Chen et al. 2021)
    act       advantage      windows       DT's network on the AE labels and c(s): ACT's transformer actor
    bc        none           transitions   MLP s -> a
    rvs       avg-rtg        transitions   RvS-R: MLP (s, average reward to go) -> a
    iql       none           transitions   Implicit Q-Learning
    cql       none           transitions   Conservative Q-Learning

The settings each one trains with are the preset's, with the algorithm's recipe applied
(:data:`cgm_lite.config.RECIPES`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import nn

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.cql import CQL
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.agents.iql import IQL
from cgm_lite.agents.rvs import RvSPolicy
from cgm_lite.config import RunConfig
from cgm_lite.data.transitions import TransitionBatch
from cgm_lite.mdi.cgm import CGM
from cgm_lite.mdi.windows import WindowBatch
from cgm_lite.utils import check_arg

RTG_SCALE = 1000.0  # DT divides returns-to-go by ~1000 before embedding them


@dataclass(frozen=True)
class Algo:
    """One entry of the registry."""
    build: Callable[[RunConfig, int, int], nn.Module]  # (config, obs_dim, act_dim) -> the network
    conditioning: str      # "advantage" (c(s) at test time) | "rtg" (R_1 = target, R_t+1 = R_t - r_t)
                           # | "avg-rtg" (a constant target) | "none"
    batches: str           # "windows" (K steps, cgm_lite.mdi.windows) | "transitions" (cgm_lite.data.transitions)
    section: str | None    # the RunConfig section of its own settings (reward_scale there), if any
    description: str


def _seq(model_cls, conditioning: str, cond_scale: float = 1.0):
    return lambda cfg, o, a: model_cls(cfg.model.sized(o, a, conditioning=conditioning, cond_scale=cond_scale))


ALGOS: dict[str, Algo] = {
    "cgm": Algo(_seq(CGM, "advantage"), "advantage", "windows", None,
                "CGM: advantage-conditioned MDI model (the paper)"),
    "cgm-noae": Algo(_seq(CGM, "rtg", RTG_SCALE), "rtg", "windows", None,
                     "CGM conditioned on return-to-go (ablation I)"),
    "dt": Algo(_seq(DecisionTransformer, "rtg", RTG_SCALE), "rtg", "windows", None, "Decision Transformer"),
    "act": Algo(_seq(DecisionTransformer, "advantage"), "advantage", "windows", None,
                "ACT-style: DT's network conditioned on advantages and c(s)"),
    "bc": Algo(lambda cfg, o, a: BCPolicy(cfg.mlp.sized(o, a)), "none", "transitions", None,
               "behaviour cloning (MLP)"),
    "rvs": Algo(lambda cfg, o, a: RvSPolicy(cfg.mlp.sized(o, a)), "avg-rtg", "transitions", None,
                "RvS-R: MLP conditioned on the average reward to go"),
    "iql": Algo(lambda cfg, o, a: IQL(cfg.mlp.sized(o, a), cfg.iql), "none", "transitions", "iql",
                "Implicit Q-Learning"),
    "cql": Algo(lambda cfg, o, a: CQL(cfg.mlp.sized(o, a), cfg.cql), "none", "transitions", "cql",
                "Conservative Q-Learning"),
}


def algo_spec(name: str) -> Algo:
    """The registry entry of ``name``; an unknown name lists the valid ones."""
    check_arg("algo", name, choices=tuple(ALGOS))
    return ALGOS[name]


def build_model(algo: str, cfg: RunConfig, obs_dim: int, act_dim: int) -> nn.Module:
    """The network of ``algo`` for data with ``obs_dim`` observations and ``act_dim`` actions."""
    return algo_spec(algo).build(cfg, obs_dim, act_dim)


def probe_batch(batches: str, batch_size: int, context: int, obs_dim: int, act_dim: int, seed: int = 0):
    """A batch of random numbers with the shapes of a real one, for timing an update (the benchmarks, the
    pipeline's time estimate): ``batches`` "windows" (``batch_size`` windows of ``context`` steps, a quarter
    of them left-padded as an episode's first steps are) or "transitions"."""
    check_arg("batches", batches, choices=("windows", "transitions"))
    g = torch.Generator().manual_seed(seed)
    B, K = batch_size, context
    if batches == "transitions":
        return TransitionBatch(states=torch.randn(B, obs_dim, generator=g),
                               actions=torch.rand(B, act_dim, generator=g) * 2 - 1,
                               rewards=torch.rand(B, generator=g), next_states=torch.randn(B, obs_dim, generator=g),
                               terminals=(torch.rand(B, generator=g) < 0.01).float(),
                               cond=torch.randn(B, generator=g))
    mask = torch.ones(B, K, dtype=torch.bool)
    for b in range(B // 4):                      # a quarter of the windows start mid-window
        mask[b, : int(torch.randint(1, K, (1,), generator=g))] = False
    starts = (~mask).sum(1, keepdim=True)
    timesteps = (torch.arange(K) - starts).clamp(min=0) + 100 * (starts == 0)
    m = mask.unsqueeze(-1)
    return WindowBatch(states=torch.randn(B, K, obs_dim, generator=g) * m,
                       actions=(torch.rand(B, K, act_dim, generator=g) * 2 - 1) * m,
                       cond=torch.randn(B, K, generator=g) * mask, mask=mask, timesteps=timesteps,
                       index=torch.zeros(B, K, dtype=torch.long))
