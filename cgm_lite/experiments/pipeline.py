"""The whole method in one place: dataset -> value fit -> GAE relabel -> predictor -> train -> evaluate.

    python -m cgm_lite pipeline --dataset hopper-medium-replay --preset lesson

Each algorithm of :mod:`cgm_lite.agents.registry` differs only in its conditioning column and model. The
checkpoint written by :func:`train_agent` holds the model *and* what the test-time loop needs (the
observation normaliser, the predictor c(s) or the return target), so ``evaluate`` needs nothing else.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch

from cgm_lite.advantage.gae import AEDataset, relabel, returns_to_go
from cgm_lite.advantage.predictor import Predictor, fit_predictor
from cgm_lite.advantage.value import fit_value
from cgm_lite.agents.registry import algo_spec, build_model, model_config
from cgm_lite.config import MDIConfig, RunConfig, preset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.experiments.rollout import Agent
from cgm_lite.experiments.train import TrainResult, load_checkpoint, train
from cgm_lite.mdi.windows import WindowSampler

# DT's usual evaluation targets for D4RL's -v2 data (the DT paper); the CGM paper's Table 5 values are
# not in our copy of the text.
TARGET_RETURN = {"Hopper-v5": 3600.0, "HalfCheetah-v5": 12000.0, "Walker2d-v5": 5000.0}


def advantage_stage(dataset, cfg: RunConfig, seed: int = 0, normalizer: ObsNormalizer | None = None,
                    progress: bool = True) -> tuple[AEDataset, Predictor]:
    """Eq. 4-7: fit V, relabel the dataset with GAE, fit the predictor c(s). Returns (D^AE, c)."""
    vfit = fit_value(dataset, cfg.value, seed, normalizer, progress)
    ae = relabel(dataset, vfit.model, cfg.gae)
    pfit = fit_predictor(ae, cfg.predictor, seed, normalizer, progress)
    return ae, pfit.model


def dataset_fingerprint(dataset) -> str:
    fp = dataset.meta.get("fingerprint")
    if fp:
        return fp
    h = hashlib.sha256()
    for a in (dataset.observations, dataset.actions, dataset.rewards):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:12]


def train_agent(dataset, algo: str, cfg: RunConfig | None = None, seed: int = 0,
                out_dir: str | Path = "runs/agent", progress: bool = True,
                stop_after: int | None = None) -> TrainResult:
    """Train ``algo`` on ``dataset`` with ``cfg`` (default: the lesson preset); ``out_dir/checkpoint.pt``
    holds an agent :func:`load_agent` reads.

    Re-running with the same ``out_dir`` resumes the training (the advantage stage is recomputed with
    the same seed, hence the same labels).
    """
    cfg = preset("lesson") if cfg is None else cfg
    spec = algo_spec(algo)
    if spec.conditioning == "rtg" and dataset.env_id not in TARGET_RETURN:
        raise ValueError(f"dataset env {dataset.env_id!r} has no target return; known: {sorted(TARGET_RETURN)}")
    mcfg = model_config(algo, cfg.model, dataset.obs_dim, dataset.act_dim)
    normalizer = ObsNormalizer.from_dataset(dataset)  # one set of statistics for V, c(s) and the policy
    extra = {"algo": algo, "env_id": dataset.env_id, "dataset": dataset.name,
             "dataset_fingerprint": dataset_fingerprint(dataset), "preset": cfg.preset,
             "run_config": cfg.to_dict(), "normalizer": normalizer.state_dict()}
    if spec.conditioning == "advantage":
        ae, pred = advantage_stage(dataset, cfg, seed, normalizer, progress)
        cond = ae.advantages
        extra |= {"predictor": pred.to_blob(), "adv_factor": float(ae.adv_factor)}
    elif spec.conditioning == "rtg":
        cond = returns_to_go(dataset.rewards, dataset.terminals, dataset.timeouts)
        extra["target_return"] = TARGET_RETURN[dataset.env_id]
    else:
        cond = np.zeros(len(dataset), np.float32)
    sampler = WindowSampler(dataset, cond=cond, context=mcfg.context, seed=seed, normalizer=normalizer)
    torch.manual_seed(seed)
    model = build_model(algo, mcfg)
    return train(model, sampler, cfg.train, seed=seed, out_dir=out_dir, progress=progress, extra=extra,
                 stop_after=stop_after)


def load_agent(path: str | Path, env_id: str | None = None) -> Agent:
    """Rebuild the agent of a checkpoint; ``env_id`` given: refuse a checkpoint made for another env."""
    state = load_checkpoint(path)
    extra = state["extra"]
    if "algo" not in extra:
        raise ValueError(f"{path} is a training checkpoint without an agent (not made by train_agent)")
    if env_id is not None and extra["env_id"] != env_id:
        raise ValueError(f"{path} was trained for {extra['env_id']}, not {env_id}")
    cfg = MDIConfig(**state["model_config"])
    model = build_model(extra["algo"], cfg)
    model.load_state_dict(state["model"])
    model.eval()
    normalizer = ObsNormalizer.identity(cfg.obs_dim)
    normalizer.load_state_dict(extra["normalizer"])
    predictor = Predictor.from_blob(extra["predictor"], str(path)) if "predictor" in extra else None
    return Agent(extra["algo"], model, normalizer, cfg.context, extra["env_id"], predictor=predictor,
                 target_return=extra.get("target_return"),
                 info={k: extra[k] for k in ("dataset", "dataset_fingerprint", "preset") if k in extra}
                 | {"steps": state["step"]})
