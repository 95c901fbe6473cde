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

from torch import nn

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.cql import CQL
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.agents.iql import IQL
from cgm_lite.agents.rvs import RvSPolicy
from cgm_lite.config import RunConfig
from cgm_lite.mdi.cgm import CGM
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
