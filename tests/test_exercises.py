"""The checkers of notebooks 00, 01, 02, 03, 04 and 07 recognise the likely mistakes and say which one."""
import numpy as np
import pytest
import torch

import cgm_lite  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)
from cgm_lite.agents.registry import build_model
from cgm_lite.config import preset
from cgm_lite.data.dataset import OfflineDataset
from cgm_lite.data.normalizer import ObsNormalizer
from cgm_lite.exercises import convformer as ex04
from cgm_lite.exercises import gae_relabelling as ex03
from cgm_lite.exercises import offline_data as ex01
from cgm_lite.exercises import rollouts as ex07
from cgm_lite.exercises import value_fitting as ex02
from cgm_lite.exercises import welcome as ex00
from cgm_lite.experiments.rollout import Agent


# ----------------------------------------------------------------------------- 00


def test_welcome_checker_names_each_mistake(capsys):
    m = ex00.random_survival()
    ex00.check_random_survival.strict(round(m, 2))  # the notebook prints two decimals
    assert "Correct" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="one step off"):
        ex00.check_random_survival.strict(m + 1)
    with pytest.raises(AssertionError, match="total over the 20 episodes"):
        ex00.check_random_survival.strict(m * 20)
    with pytest.raises(AssertionError, match="seeding"):
        ex00.check_random_survival.strict(m + 3.7)


# ----------------------------------------------------------------------------- 01


def _episodes_dataset(ends=None):
    """15 transitions in 5 episodes; ``ends`` maps an episode's last index to "t" (fall) or "o" (cut);
    the last episode ends with the dataset (neither flag). Default: fall, cut, cut, fall."""
    ends = {2: "t", 5: "o", 9: "o", 12: "t"} if ends is None else ends
    n = 15
    term = np.array([ends.get(i) == "t" for i in range(n)])
    tout = np.array([ends.get(i) == "o" for i in range(n)])
    z = np.zeros((n, 2), np.float32)
    return OfflineDataset(observations=z, actions=np.zeros((n, 1)), rewards=np.zeros(n), next_observations=z,
                          terminals=term, timeouts=tout)


def test_offline_data_checker_accepts_the_printed_precision_and_names_mistakes(capsys):
    ds = _episodes_dataset()
    share = ex01.timeout_share(ds)
    assert share == pytest.approx(2 / 5)  # by hand: 2 cut episodes out of 5
    ex01.check_timeout_share.strict(ds, float(f"{share:.4f}"))
    assert "Correct" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="number of transitions"):
        ex01.check_timeout_share.strict(ds, 2 / 15)
    with pytest.raises(AssertionError, match="last row"):
        ex01.check_timeout_share.strict(ds, 2 / 4)
    with pytest.raises(AssertionError, match="count episode ends"):
        ex01.check_timeout_share.strict(ds, 0.7)
    falls = _episodes_dataset({2: "t", 5: "o", 9: "t", 12: "t"})  # 3 falls, 1 cut: the shares differ
    with pytest.raises(AssertionError, match="share of falls"):
        ex01.check_timeout_share.strict(falls, 3 / 5)


# ----------------------------------------------------------------------------- 02


def test_value_fitting_checker_names_each_mistake(capsys):
    k = ex02.polyak_steps()
    assert k == 460  # (1 - 0.005)^k <= 0.1 first at k = 460
    ex02.check_polyak_steps.strict(k)
    assert "Correct" in capsys.readouterr().out
    for answer, what in ((k + 1, "one update off"), (k - 1, "one update off"),
                         (ex02.polyak_steps(5e-3, 0.1), "covers 10%"), (ex02.polyak_steps(0.05), "0.05"),
                         (200, "averaging window"), (1234, "count the calls")):
        with pytest.raises(AssertionError, match=what):
            ex02.check_polyak_steps.strict(answer)


# ----------------------------------------------------------------------------- 03


def test_gae_checker_names_each_mistake(capsys):
    lam = ex03.stitching_lambda()
    ex03.check_stitching_lambda.strict(round(lam, 3))
    assert "Correct" in capsys.readouterr().out
    with pytest.raises(AssertionError, match="an end of"):
        ex03.check_stitching_lambda.strict(0.0)
    with pytest.raises(AssertionError, match="bisect"):
        ex03.check_stitching_lambda.strict(lam + 0.2 if lam < 0.7 else lam - 0.2)


# ----------------------------------------------------------------------------- 04


def test_convformer_checker_names_each_mistake(capsys):
    ex04.check_receptive_field.strict(lambda L, n: 2 * n * (L - 1) + 1)
    assert "Correct" in capsys.readouterr().out
    for fn, what in ((lambda L, n: 2 * n * (L - 1), "current step"),
                     (lambda L, n: n * (L - 1) + 1, "TWO causal convolutions"),
                     (lambda L, n: 2 * n * L + 1, "L - 1 steps back"),
                     (lambda L, n: 7, "stack the convolutions")):
        with pytest.raises(AssertionError, match=what):
            ex04.check_receptive_field.strict(fn)
