"""The whole method in one place: dataset -> value fit -> GAE relabel -> predictor -> train -> evaluate.

    python -m cgm_lite pipeline --dataset hopper-medium-replay --preset lesson

Each algorithm differs only in its conditioning column and model:
    cgm       advantages AE_t from the advantage module (Eq. 2-7), model CGM (Eq. 8-16)
    cgm-noae  returns-to-go instead of AE (the paper's ablation I), model CGM
    dt        returns-to-go, Decision Transformer
    bc        no conditioning, an MLP (context 1)
The checkpoint written by :func:`train_agent` holds the model *and* what the test-time loop needs
(state statistics, the predictor c(s) or the return target), so ``evaluate`` needs nothing else.
"""
from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from cgm_lite.baselines import BCPolicy, DecisionTransformer
from cgm_lite.cgm import CGM
from cgm_lite.presets import MDIConfig, make_config
from cgm_lite.rollout import ALGOS, Agent
from cgm_lite.train import TrainResult, check_compatible, load_checkpoint, train, train_preset
from cgm_lite.windows import WindowSampler, returns_to_go

# DT's usual evaluation targets (reference.md §5); the CGM paper's Table 5 values are not in our text.
TARGET_RETURN = {"Hopper-v5": 3600.0, "HalfCheetah-v5": 12000.0, "Walker2d-v5": 5000.0}
RTG_SCALE = 1000.0  # DT divides returns-to-go by ~1000 before embedding them


@dataclass
class AdvantageSettings:
    """The advantage module's knobs (ACT's MuJoCo defaults: gamma 0.99, lambda 0, sigma 0.5 / 0.98)."""
    gamma: float = 0.99
    lam: float = 0.0
    sigma: float = 0.5
    sigma2: float = 0.98
    value_steps: int | None = None      # None: the preset's (lesson 2000, paper 200k)
    predictor_steps: int | None = None  # None: the preset's (lesson 2000, paper 500k)


def build_model(algo: str, cfg: MDIConfig) -> torch.nn.Module:
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    return {"cgm": CGM, "cgm-noae": CGM, "dt": DecisionTransformer, "bc": BCPolicy}[algo](cfg)


def model_config(algo: str, preset: str, obs_dim: int, act_dim: int) -> MDIConfig:
    if algo in ("cgm-noae", "dt"):
        return make_config(preset, obs_dim, act_dim, conditioning="rtg", cond_scale=RTG_SCALE)
    if algo == "bc":
        return make_config(preset, obs_dim, act_dim, context=1)
    return make_config(preset, obs_dim, act_dim)


def advantage_stage(dataset, preset: str = "lesson", settings: AdvantageSettings | None = None,
                    seed: int = 0, progress: bool = True):
    """Eq. 4-7: fit V, relabel the dataset with GAE, fit the predictor c(s). Returns (ae, predictor)."""
    from cgm_lite import predictor as P
    from cgm_lite import value as V
    from cgm_lite.gae import relabel
    s = settings or AdvantageSettings()
    vcfg = {"lesson": V.LESSON, "paper": V.PAPER}[preset]
    pcfg = {"lesson": P.LESSON, "paper": P.PAPER}[preset]
    vkw = asdict(vcfg) | {"sigma": s.sigma, "gamma": s.gamma, "seed": seed}
    pkw = asdict(pcfg) | {"sigma2": s.sigma2, "seed": seed}
    if s.value_steps:
        vkw["steps"] = s.value_steps
    if s.predictor_steps:
        pkw["steps"] = s.predictor_steps
    vfit = V.fit_value(dataset, progress=progress, **vkw)
    ae = relabel(dataset, vfit.model, gamma=s.gamma, lam=s.lam)
    pfit = P.fit_predictor(ae, progress=progress, **pkw)
    return ae, pfit.model


def dataset_fingerprint(dataset) -> str:
    fp = dataset.meta.get("fingerprint")
    if fp:
        return fp
    h = hashlib.sha256()
    for a in (dataset.observations, dataset.actions, dataset.rewards):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:12]


def train_agent(dataset, algo: str, preset: str = "lesson", steps: int | None = None, seed: int = 0,
                out_dir: str | Path = "runs/agent", settings: AdvantageSettings | None = None,
                bf16: bool = False, progress: bool = True, stop_after: int | None = None) -> TrainResult:
    """Train ``algo`` on ``dataset``; ``out_dir/checkpoint.pt`` holds an agent :func:`load_agent` reads.

    Re-running with the same ``out_dir`` resumes the training (the advantage stage is recomputed with
    the same seed, hence the same labels).
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    if dataset.env_id not in TARGET_RETURN:
        raise ValueError(f"dataset env {dataset.env_id!r} is not one of {sorted(TARGET_RETURN)}")
    tcfg = train_preset(preset, seed=seed, bf16=bf16, **({"steps": steps} if steps else {}))
    cfg = model_config(algo, preset, dataset.obs_dim, dataset.act_dim)
    extra = {"algo": algo, "env_id": dataset.env_id, "dataset": dataset.name,
             "dataset_fingerprint": dataset_fingerprint(dataset), "preset": preset}
    if algo == "cgm":
        ae, pred = advantage_stage(dataset, preset, settings, seed, progress)
        cond = ae.advantages
        extra |= {"predictor": pred.state_dict(), "predictor_shape": [pred.normalizer.obs_dim, pred.hidden,
                                                                      pred.n_layers],
                  "advantage": asdict(settings or AdvantageSettings()) | {"adv_factor": float(ae.adv_factor)}}
    elif algo in ("cgm-noae", "dt"):
        cond = returns_to_go(dataset)
        extra["target_return"] = TARGET_RETURN[dataset.env_id]
    else:
        cond = np.zeros(len(dataset), np.float32)
    sampler = WindowSampler(dataset, cond=cond, context=cfg.context, seed=seed)
    extra |= {"state_mean": torch.from_numpy(sampler.state_mean.astype(np.float32)),
              "state_std": torch.from_numpy(sampler.state_std.astype(np.float32))}
    torch.manual_seed(seed)
    model = build_model(algo, cfg)
    return train(model, sampler, tcfg, out_dir=out_dir, progress=progress, extra=extra,
                 stop_after=stop_after)


def load_agent(path: str | Path, env_id: str | None = None) -> Agent:
    """Rebuild the agent of a checkpoint; ``env_id`` given: refuse a checkpoint made for another env."""
    from cgm_lite.predictor import Predictor
    from cgm_lite.value import ObsNormalizer
    state = load_checkpoint(path)
    extra = state["extra"]
    if "algo" not in extra:
        raise ValueError(f"{path} is a training checkpoint without an agent (not made by train_agent)")
    if env_id is not None and extra["env_id"] != env_id:
        raise ValueError(f"{path} was trained for {extra['env_id']}, not {env_id}")
    cfg = MDIConfig(**state["model_config"])
    model = build_model(extra["algo"], cfg)
    check_compatible(state, model)
    model.load_state_dict(state["model"])
    model.eval()
    predictor = None
    if extra["algo"] == "cgm":
        obs_dim, hidden, n_layers = extra["predictor_shape"]
        predictor = Predictor(ObsNormalizer.identity(obs_dim), hidden, n_layers)
        predictor.load_state_dict(extra["predictor"])
        predictor.eval()
    return Agent(extra["algo"], model, extra["state_mean"].numpy(), extra["state_std"].numpy(), cfg.context,
                 extra["env_id"], predictor=predictor, target_return=extra.get("target_return"),
                 info={k: extra[k] for k in ("dataset", "dataset_fingerprint", "preset") if k in extra}
                 | {"steps": state["step"]})
