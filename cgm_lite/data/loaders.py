"""Offline loaders for real datasets a user owns: D4RL hdf5 files and local Minari datasets.

Both give the same :class:`~cgm_lite.data.dataset.OfflineDataset` as our regenerated data, so every lesson
and the pipeline run on them unchanged, and scores become comparable with the published tables.
Nothing is downloaded.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import minari
import numpy as np
from minari.dataset.minari_dataset import MinariDataset

from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.regenerated import check_env_shapes

D4RL_REQUIRED = ("observations", "actions", "rewards", "terminals")


def load_d4rl_hdf5(path: str | Path, env_id: str | None = None) -> OfflineDataset:
    """Read a D4RL ``.hdf5`` file (e.g. ``hopper_medium_replay-v2.hdf5``).

    D4RL stores ``observations, actions, rewards, terminals, timeouts`` (older files lack ``timeouts``
    and ``next_observations``; ``infos/qpos`` and ``infos/qvel`` are optional). ``next_observations`` is
    rebuilt from the next row where missing; the last transition of each episode then has no successor
    row, so, like D4RL's own ``qlearning_dataset``, such transitions are dropped.
    ``env_id`` (e.g. "Hopper-v5") enables normalised scores and the observation-size check.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no D4RL file at {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ValueError(f"{path} is not a readable hdf5 file ({e})") from e
    with f:
        missing = [k for k in D4RL_REQUIRED if k not in f]
        if missing:
            raise ValueError(f"{path} is missing the key {missing[0]!r} (D4RL files hold "
                             f"{', '.join(D4RL_REQUIRED)}, timeouts)")
        d = {k: f[k][()] for k in D4RL_REQUIRED}
        n = len(d["observations"])
        d["timeouts"] = f["timeouts"][()] if "timeouts" in f else np.zeros(n, bool)
        qpos = f["infos/qpos"][()] if "infos/qpos" in f else None
        qvel = f["infos/qvel"][()] if "infos/qvel" in f else None
        nxt = f["next_observations"][()] if "next_observations" in f else None
    terminals = d["terminals"].astype(bool)
    timeouts = d["timeouts"].astype(bool) & ~terminals
    keep = np.ones(n, bool)
    if nxt is None:
        # s' is the next row, except where an episode was cut (a timeout, or the file's last row):
        # there the true s' is unknown, so that transition is dropped (as D4RL's qlearning_dataset
        # does) and the one before it becomes the episode's last, cut by a timeout.
        nxt = np.concatenate([d["observations"][1:], d["observations"][-1:]])
        unknown = timeouts.copy()
        unknown[-1] |= not terminals[-1]
        keep = ~unknown
        before = np.concatenate([unknown[1:], [False]])
        timeouts = (timeouts | before) & keep & ~terminals
    sel = lambda x: None if x is None else x[keep]  # noqa: E731
    ds = OfflineDataset(observations=d["observations"][keep], actions=d["actions"][keep],
                        rewards=d["rewards"][keep], next_observations=nxt[keep], terminals=terminals[keep],
                        timeouts=timeouts[keep], qpos=sel(qpos), qvel=sel(qvel), name=path.stem,
                        env_id=env_id, meta={"source": str(path), "format": "d4rl-hdf5"})
    _check_env(ds)
    return ds


def load_minari(path_or_id: str | Path, env_id: str | None = None) -> OfflineDataset:
    """Read a local Minari dataset: a dataset folder (the one holding ``data/``) or an id such as
    ``"mujoco/hopper/medium-v0"`` looked up in ``$MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).

    Uses the ``minari`` package (hdf5 backend). Observations of episode i are (T+1, obs): row t and t+1
    give s and s'. ``terminations`` -> terminals, ``truncations`` -> timeouts.
    """
    p = Path(path_or_id)
    try:
        if p.exists():
            data = p / "data" if (p / "data").is_dir() else p
            dataset = MinariDataset(data)
        else:
            dataset = minari.load_dataset(str(path_or_id))
    except (FileNotFoundError, ValueError, KeyError, OSError) as e:
        raise ValueError(f"cannot open Minari dataset {str(path_or_id)!r}: {e}. Give the folder that "
                         "holds data/ or the id of a dataset under $MINARI_DATASETS_PATH") from e
    cols = {k: [] for k in ("observations", "actions", "rewards", "next_observations", "terminals",
                            "timeouts")}
    for ep in dataset.iterate_episodes():
        obs = np.asarray(ep.observations)
        if obs.ndim != 2:
            raise ValueError("only flat Box observations are supported (got an observation of shape "
                             f"{obs.shape[1:]})")
        cols["observations"].append(obs[:-1])
        cols["next_observations"].append(obs[1:])
        cols["actions"].append(np.asarray(ep.actions))
        cols["rewards"].append(np.asarray(ep.rewards))
        term = np.asarray(ep.terminations, bool)
        trunc = np.asarray(ep.truncations, bool) & ~term
        trunc[-1] = trunc[-1] or not term[-1]  # an episode that stops without a terminal was cut
        cols["terminals"].append(term)
        cols["timeouts"].append(trunc)
    if not cols["observations"]:
        raise ValueError(f"Minari dataset {str(path_or_id)!r} has no episodes")
    spec = getattr(dataset, "env_spec", None)
    env_id = env_id or (spec.id if spec is not None else None)
    ds = OfflineDataset(**{k: np.concatenate(v) for k, v in cols.items()},
                        name=str(getattr(dataset, "id", path_or_id)), env_id=env_id,
                        meta={"source": str(path_or_id), "format": "minari"})
    _check_env(ds)
    return ds


def _check_env(ds: OfflineDataset) -> None:
    if ds.env_id is not None:
        check_env_shapes(ds)
