"""The whole method in one place: dataset -> value fit -> GAE relabel -> predictor -> train -> evaluate.

    python -m cgm_lite pipeline --dataset hopper-medium-replay --preset lesson

Each algorithm of :mod:`cgm_lite.agents.registry` differs only in its conditioning column, its batches
and its model. The checkpoint written by :func:`train_agent` holds the model *and* what the test-time
loop needs (the observation normaliser, the predictor c(s) or the return target), so ``evaluate`` needs
nothing else; with ``eval_every`` it also holds the learning curve.
"""
from __future__ import annotations

import hashlib
import io
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from cgm_lite.advantage.gae import AEDataset, relabel, returns_to_go
from cgm_lite.advantage.predictor import Predictor, fit_predictor
from cgm_lite.advantage.value import fit_value, reward_scale_for
from cgm_lite.agents.registry import algo_spec, build_model
from cgm_lite.agents.rvs import average_rewards_to_go, target_omega
from cgm_lite.config import DEFAULT_PRESET, RunConfig, preset
from cgm_lite.data import antmaze
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.data.scores import maze_references
from cgm_lite.data.transitions import TransitionSampler
from cgm_lite.experiments.rollout import Agent, evaluate
from cgm_lite.experiments.train import TrainResult, load_checkpoint, train
from cgm_lite.mdi.windows import WindowSampler
from cgm_lite.utils import atomic_write_bytes, check_arg

# DT's usual evaluation targets for D4RL's -v2 data (the DT paper); the CGM paper's Table 5 values are
# not in our copy of the text.
TARGET_RETURN = {"Hopper-v5": 3600.0, "HalfCheetah-v5": 12000.0, "Walker2d-v5": 5000.0}
# PointMaze tests: the return of the data's planner from the test start (data/mazes.json)
TARGET_RETURN |= {env_id: planner for env_id, (_, planner) in maze_references().items()}
# AntMaze tests end with reward 1 at the goal (D4RL's): the return is the success, the target 1
TARGET_RETURN |= {env_id: 1.0 for env_id in antmaze.LEVEL_OF}
EVAL_SEED = 100  # evaluation episodes use reset seeds 100, 101, ... (training seeds never reach them)
EVAL_EPISODES = 10  # episodes of an evaluation (the paper's and ACT's 10)


def advantage_stage(dataset, cfg: RunConfig, seed: int = 0, normalizer: ObsNormalizer | None = None,
                    progress: bool = True) -> tuple[AEDataset, Predictor]:
    """Eq. 4-7: fit V, relabel the dataset with GAE, fit the predictor c(s). Returns (D^AE, c)."""
    vfit = fit_value(dataset, cfg.value, seed, normalizer, progress)
    ae = relabel(dataset, vfit.model, cfg.gae)
    pfit = fit_predictor(ae, cfg.predictor, seed, normalizer, progress)
    return ae, pfit.model


ADVANTAGE_FILE = "advantage_stage.pt"  # in the run folder: the labels and c(s) of a finished advantage stage


def cached_advantage_stage(dataset, cfg: RunConfig, seed: int, normalizer: ObsNormalizer, progress: bool,
                           out_dir, fingerprint: str, arrays: str) -> tuple[np.ndarray, float, Predictor]:
    """:func:`advantage_stage` once per run folder: (AE labels (N,), adv_factor, c(s)).

    A finished stage is kept in ``out_dir/advantage_stage.pt`` (atomic, ``weights_only``), so a rerun
    after an interruption goes straight to training with the same labels (the stage is deterministic under
    the seed: the same numbers as recomputing them). A stage file made with other settings, data (recipe
    ``fingerprint`` or ``arrays``, see :func:`dataset_arrays_hash`) or seed is refused, like a checkpoint; a
    file from before the arrays were recorded is checked on the rest.
    """
    key = {"value": asdict(cfg.value), "gae": asdict(cfg.gae), "predictor": asdict(cfg.predictor),
           "seed": int(seed), "dataset_fingerprint": fingerprint, "dataset_arrays": arrays}
    path = Path(out_dir) / ADVANTAGE_FILE if out_dir is not None else None
    if path is not None and path.exists():
        state = torch.load(path, map_location="cpu", weights_only=True)
        saved = dict(state.get("key") or {})
        saved.setdefault("dataset_arrays", arrays)  # older files did not record the arrays
        if saved != key:
            diffs = [k for k in key if saved.get(k) != key[k]]
            raise ValueError(f"{path} was made with other settings ({', '.join(diffs)} differ): resume with "
                             "the same ones or choose another out_dir (nothing is overwritten)")
        return state["advantages"].numpy(), float(state["adv_factor"]), Predictor.from_blob(state["predictor"], str(path))
    ae, predictor = advantage_stage(dataset, cfg, seed, normalizer, progress)
    if path is not None:
        buf = io.BytesIO()
        torch.save({"key": key, "advantages": torch.from_numpy(np.asarray(ae.advantages, np.float32)),
                    "adv_factor": float(ae.adv_factor), "predictor": predictor.to_blob()}, buf)
        atomic_write_bytes(path, buf.getvalue())
    return np.asarray(ae.advantages, np.float32), float(ae.adv_factor), predictor


def dataset_arrays_hash(dataset) -> str:
    """12 hex digits of SHA-256 over the observations, actions and rewards: what the data *is*.

    A regenerated dataset's recipe fingerprint names how it was made; the arrays it gives can still differ
    between kinds of processor (the behaviour policy's float32 matmuls and tanh take other SIMD paths, and
    the MuJoCo rollouts amplify the last-bit differences: walker2d-medium has 272 episodes in its card, made
    on the first sessions' CPUs, and 281 on an AMD EPYC). Results and checkpoints record both."""
    h = hashlib.sha256()
    for a in (dataset.observations, dataset.actions, dataset.rewards):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:12]


def dataset_fingerprint(dataset) -> str:
    """The recipe fingerprint of a regenerated dataset, else :func:`dataset_arrays_hash`."""
    return dataset.meta.get("fingerprint") or dataset_arrays_hash(dataset)


def made_on_other_data(out_dir, dataset) -> str | None:
    """Why the run in ``out_dir`` was trained on other data than ``dataset`` (the same recipe can give
    other arrays on another kind of processor), or None: no run there, or one on these arrays.

    The checkpoint's and the advantage stage's ``dataset_arrays`` (:func:`dataset_arrays_hash`) where they
    record it; an older checkpoint that does not record them is checked on its observation
    statistics, which the same arrays reproduce exactly."""
    out_dir = Path(out_dir)
    here, fingerprint, reasons = dataset_arrays_hash(dataset), dataset_fingerprint(dataset), []
    if (out_dir / "checkpoint.pt").exists():
        extra = torch.load(out_dir / "checkpoint.pt", map_location="cpu", weights_only=True).get("extra") or {}
        if extra.get("dataset_fingerprint", fingerprint) != fingerprint:
            reasons.append(f"its checkpoint was trained on another dataset (fingerprint "
                           f"{extra['dataset_fingerprint']}, this one {fingerprint})")
        elif "dataset_arrays" in extra and extra["dataset_arrays"] != here:
            reasons.append(f"its checkpoint was trained on arrays {extra['dataset_arrays']}, these are {here}: "
                           "the same recipe, another kind of processor")
        elif "dataset_arrays" not in extra and "normalizer" in extra:
            now = ObsNormalizer.from_dataset(dataset).state_dict()
            if any(not torch.allclose(extra["normalizer"][k], now[k], rtol=1e-6, atol=1e-7) for k in now):
                reasons.append("its checkpoint (no array hash recorded) has other observation statistics than "
                               "these arrays")
    if (out_dir / ADVANTAGE_FILE).exists():
        key = torch.load(out_dir / ADVANTAGE_FILE, map_location="cpu", weights_only=True).get("key") or {}
        if key.get("dataset_arrays", here) != here:
            reasons.append(f"its advantage stage was made on arrays {key['dataset_arrays']}, these are {here}")
    return "; ".join(reasons) or None


def train_agent(dataset, algo: str, cfg: RunConfig | None = None, seed: int = 0,
                out_dir: str | Path = "runs/agent", progress: bool = True, stop_after: int | None = None,
                eval_every: int = 0, eval_episodes: int = EVAL_EPISODES) -> TrainResult:
    """Train ``algo`` on ``dataset`` with ``cfg`` (default: the lesson preset with ``algo``'s recipe);
    ``out_dir/checkpoint.pt`` holds an agent :func:`load_agent` reads.

    ``eval_every`` > 0: every that many updates (and at the end) the agent plays ``eval_episodes``
    episodes (reset seeds from :data:`EVAL_SEED`) and the normalised score joins the learning curve
    (``TrainResult.curve``, also in the checkpoint). Re-running with the same ``out_dir`` resumes the
    training (the advantage stage is recomputed with the same seed, hence the same labels).
    """
    cfg = preset(DEFAULT_PRESET, algo) if cfg is None else cfg
    spec = algo_spec(algo)
    check_arg("eval_every", eval_every, integer=True, lo=0, what="0: no learning curve")
    check_arg("eval_episodes", eval_episodes, integer=True, lo=1)
    if spec.conditioning == "rtg" and dataset.env_id not in TARGET_RETURN:
        raise ValueError(f"dataset env {dataset.env_id!r} has no target return; known: {sorted(TARGET_RETURN)}")
    if out_dir is not None and (why := made_on_other_data(out_dir, dataset)):
        raise ValueError(f"{out_dir} holds a run on other data than {dataset.name} gives here ({why}): resume it "
                         "on its own data or choose another out_dir (nothing is overwritten)")
    normalizer = ObsNormalizer.from_dataset(dataset)  # one set of statistics for V, c(s) and the policy
    extra = {"algo": algo, "env_id": dataset.env_id, "dataset": dataset.name,
             "dataset_fingerprint": dataset_fingerprint(dataset), "dataset_arrays": dataset_arrays_hash(dataset),
             "preset": cfg.preset,
             "run_config": cfg.to_dict(), "obs_dim": dataset.obs_dim, "act_dim": dataset.act_dim,
             "normalizer": normalizer.state_dict()}
    if eval_every:  # a resumed run must evaluate the same way, or its curve would mix two kinds of points
        extra["evaluation"] = {"every": eval_every, "episodes": eval_episodes, "seed": EVAL_SEED}
    predictor, target = None, None
    if spec.conditioning == "advantage":
        cond, adv_factor, predictor = cached_advantage_stage(dataset, cfg, seed, normalizer, progress, out_dir,
                                                             extra["dataset_fingerprint"], extra["dataset_arrays"])
        extra |= {"predictor": predictor.to_blob(), "adv_factor": adv_factor}
    elif spec.conditioning == "rtg":
        cond, target = returns_to_go(dataset.rewards, dataset.terminals, dataset.timeouts), \
            TARGET_RETURN[dataset.env_id]
    elif spec.conditioning == "avg-rtg":
        cond, target = average_rewards_to_go(dataset), target_omega(dataset)
    else:
        cond = np.zeros(len(dataset), np.float32)
    if target is not None:
        extra["target_return"] = float(target)
    if spec.batches == "windows":
        sampler = WindowSampler(dataset, cond=cond, context=cfg.model.context, seed=seed, normalizer=normalizer)
    else:
        scale = getattr(getattr(cfg, spec.section), "reward_scale", 1.0) if spec.section else 1.0
        sampler = TransitionSampler(dataset, seed, normalizer, reward_scale_for(scale, dataset), cond)
    torch.manual_seed(seed)
    model = build_model(algo, cfg, dataset.obs_dim, dataset.act_dim)
    if spec.conditioning == "avg-rtg":  # RvS: omega enters the MLP divided by its spread in the data
        model.cond_scale.fill_(float(np.std(cond)) or 1.0)
    context = cfg.model.context if spec.batches == "windows" else 1

    def score(model, step):
        agent = Agent(algo, model, normalizer, context, dataset.env_id, predictor=predictor, target_return=target)
        s = evaluate(agent, episodes=eval_episodes, seed=EVAL_SEED).summary()
        keys = ("normalized_mean", "normalized_std", "return_mean", "length_mean", "success_rate")
        return {k: round(s[k], 3) for k in keys if k in s}  # success_rate: the maze tests only

    return train(model, sampler, cfg.train, seed=seed, out_dir=out_dir, progress=progress, extra=extra,
                 stop_after=stop_after, evaluate=score if eval_every else None, eval_every=eval_every)


def load_agent(path: str | Path, env_id: str | None = None) -> Agent:
    """Rebuild the agent of a checkpoint; ``env_id`` given: refuse a checkpoint made for another env."""
    state = load_checkpoint(path)
    extra = state["extra"]
    if "algo" not in extra:
        raise ValueError(f"{path} is a training checkpoint without an agent (not made by train_agent)")
    if env_id is not None and extra["env_id"] != env_id:
        raise ValueError(f"{path} was trained for {extra['env_id']}, not {env_id}")
    cfg = RunConfig.from_dict(extra["run_config"])
    model = build_model(extra["algo"], cfg, extra["obs_dim"], extra["act_dim"])
    model.load_state_dict(state["model"])
    model.eval()
    normalizer = ObsNormalizer.identity(extra["obs_dim"])
    normalizer.load_state_dict(extra["normalizer"])
    predictor = Predictor.from_blob(extra["predictor"], str(path)) if "predictor" in extra else None
    context = cfg.model.context if algo_spec(extra["algo"]).batches == "windows" else 1
    return Agent(extra["algo"], model, normalizer, context, extra["env_id"], predictor=predictor,
                 target_return=extra.get("target_return"),
                 info={k: extra[k] for k in ("dataset", "dataset_fingerprint", "dataset_arrays", "preset") if k in extra}
                 | {"steps": state["step"]})
