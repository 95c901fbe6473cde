"""The one registry of algorithms: what each ``--algo`` trains, on which conditioning, and with which model.

    cgm       advantages AE_t from the advantage module (Eq. 2-7), model CGM (Eq. 8-16)
    cgm-noae  returns-to-go instead of AE (the paper's ablation I), model CGM
    dt        returns-to-go, Decision Transformer
    bc        no conditioning, an MLP (context 1)

``build_model(algo, cfg)`` makes the model; :func:`model_config` turns a preset's MDIConfig into the
algorithm's (conditioning, scale, context). Training and evaluation read everything else from here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from torch import nn

from cgm_lite.agents.bc import BCPolicy
from cgm_lite.agents.dt import DecisionTransformer
from cgm_lite.config import MDIConfig
from cgm_lite.mdi.cgm import CGM
from cgm_lite.utils import check_arg

RTG_SCALE = 1000.0  # DT divides returns-to-go by ~1000 before embedding them


@dataclass(frozen=True)
class Algo:
    """One entry of the registry."""
    model: Callable[[MDIConfig], nn.Module]   # the network class
    conditioning: str                         # "advantage" | "rtg" | "none" (MDIConfig.conditioning)
    overrides: dict                           # MDIConfig fields this algorithm always sets
    description: str


ALGOS: dict[str, Algo] = {
    "cgm": Algo(CGM, "advantage", {}, "CGM: advantage-conditioned MDI model (the paper)"),
    "cgm-noae": Algo(CGM, "rtg", {"cond_scale": RTG_SCALE}, "CGM conditioned on return-to-go (ablation I)"),
    "dt": Algo(DecisionTransformer, "rtg", {"cond_scale": RTG_SCALE}, "Decision Transformer"),
    "bc": Algo(BCPolicy, "none", {"context": 1}, "behaviour cloning (MLP)"),
}


def algo_spec(name: str) -> Algo:
    """The registry entry of ``name``; an unknown name lists the valid ones."""
    check_arg("algo", name, choices=tuple(ALGOS))
    return ALGOS[name]


def model_config(algo: str, cfg: MDIConfig, obs_dim: int, act_dim: int) -> MDIConfig:
    """``cfg`` (a preset's model settings) sized for the data and set up for ``algo``."""
    spec = algo_spec(algo)
    return cfg.sized(obs_dim, act_dim, conditioning=spec.conditioning, **spec.overrides)


def build_model(algo: str, cfg: MDIConfig) -> nn.Module:
    """The network of ``algo`` for a sized config."""
    return algo_spec(algo).model(cfg)
