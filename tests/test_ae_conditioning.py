"""scripts/ae_conditioning.py: the probe that asks a trained CGM for other advantages than c(s)."""
import json

import numpy as np
import pytest
import torch

from cgm_lite.config import preset
from cgm_lite.data import load_dataset
from cgm_lite.experiments.pipeline import ADVANTAGE_FILE, load_agent, train_agent

from tests import scripts

pytestmark = pytest.mark.usefixtures("one_thread")


def load_script():
    return scripts.load_script("ae_conditioning")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny CGM run (seed 1, not the default 0) in a grid-like folder, and its data."""
    small = load_dataset("hopper-medium-replay", size=3000, progress=False)
    cfg = preset("lesson", "cgm").override({
        "value": {"steps": 30, "hidden": 16, "batch_size": 64},
        "predictor": {"steps": 30, "hidden": 16, "batch_size": 64},
        "model": {"embed_dim": 16, "context": 4},
        "train": {"steps": 3, "batch_size": 16, "warmup_steps": 0, "bf16": False}})
    folder = tmp_path_factory.mktemp("cache") / "tiny" / "hopper-medium-replay__cgm__seed1"
    train_agent(small, "cgm", cfg, seed=1, out_dir=folder, progress=False)
    return folder, small


def test_a_refit_with_the_runs_own_sigma2_is_the_runs_predictor(run):
    folder, small = run
    mod = load_script()
    labels = torch.load(folder / ADVANTAGE_FILE, weights_only=True)["advantages"].numpy()
    refits, reproduced = mod.refitted_predictors(folder, small, labels, [0.98, 0.5])
    assert reproduced is True
    stored = load_agent(folder / "checkpoint.pt").predictor.predict(small.observations)
    np.testing.assert_allclose(refits[0.98].predict(small.observations), stored, rtol=1e-5, atol=1e-6)
    # a lower expectile asks for less at (almost) every state
    assert np.median(refits[0.5].predict(small.observations)) < np.median(stored)


def test_the_probe_asks_the_labels_quantiles_and_reports_every_ask(run):
    folder, small = run
    mod = load_script()
    r = mod.probe(folder, episodes=1, sigma2s=[0.5], dataset=small)
    labels = torch.load(folder / ADVANTAGE_FILE, weights_only=True)["advantages"].numpy()
    asked = {x["asked"]: x for x in r["results"]}
    assert list(asked) == ["c(s)"] + [f"label q{q:g}" for q in mod.QUANTILES] + ["c(s) sigma2=0.5"]
    for q in mod.QUANTILES:  # a constant ask: that quantile of the labels, at every state
        row = asked[f"label q{q:g}"]
        assert row["constant"] and row["median_ask"] == pytest.approx(np.quantile(labels, q), abs=1e-3)
        assert row["ask_label_quantile"] == pytest.approx(np.mean(labels <= row["median_ask"]), abs=2e-3)
        assert row["ask_label_quantile"] >= q - 1e-3
    stored = load_agent(folder / "checkpoint.pt").predictor.predict(small.observations)
    assert not asked["c(s)"]["constant"] and asked["c(s)"]["median_ask"] == pytest.approx(np.median(stored), abs=1e-3)
    assert r["labels_reproduced"] is True and r["same_as_trial"] is None
    assert r["sigma2_as_trained"] == preset("lesson", "cgm").predictor.sigma2  # what the fixture trained with
    assert all(np.isfinite(x["normalized_mean"]) and x["length_mean"] >= 1 for x in r["results"])
    assert mod.ConstantAdvantage(2.5).predict(np.zeros((3, 11))).tolist() == [2.5, 2.5, 2.5]
    assert r["dataset_arrays"] == load_agent(folder / "checkpoint.pt").info["dataset_arrays"]
    assert 0 < r["times"]["cpu_seconds"] and 0 < r["times"]["seconds"]


def test_the_probe_refuses_other_arrays_than_the_run_trained_on(run):
    """The same recipe, other arrays (as another kind of processor gives): no probe on data it did not see."""
    folder, small = run
    mod = load_script()
    other = load_dataset("hopper-medium-replay", size=3000, progress=False)
    other.rewards[0] = np.nextafter(other.rewards[0], np.float32(np.inf))
    assert other.meta["fingerprint"] == small.meta["fingerprint"]
    with pytest.raises(SystemExit, match="was trained on other data than hopper-medium-replay gives here"):
        mod.probe(folder, episodes=1, sigma2s=[], dataset=other)


def test_bad_input_is_refused_before_anything_runs(tmp_path, capsys):
    mod = load_script()
    with pytest.raises(SystemExit, match="has no checkpoint.pt or advantage_stage.pt"):
        mod.main([str(tmp_path), "--out", str(tmp_path / "o.json")])
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path), "--sigma2", "1.5", "--out", str(tmp_path / "o.json")])
    assert "--sigma2 must lie in (0, 1)" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_a_store_that_named_another_sigma2_in_advance_is_not_rewritten(run, tmp_path):
    """The sigma2 named in advance is a record: a store holding another choice is refused, left as it was."""
    folder, _ = run
    mod = load_script()
    out = tmp_path / "probe.json"
    out.write_text(json.dumps({"named_in_advance": {"sigma2": 0.6, "named_after": []}, "runs": []}))
    before = out.read_text()
    with pytest.raises(SystemExit, match="another sigma2 named in advance"):
        mod.main([str(folder), "--out", str(out), "--episodes", "1"])
    assert out.read_text() == before
