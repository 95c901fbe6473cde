"""scripts/iql_diagnosis.py: its variants, the comparison with table3's trial, the store and bad input."""
import json
from types import SimpleNamespace

import pytest

from cgm_lite.config import preset
from tests import scripts


@pytest.fixture
def mod():
    return scripts.load_script("iql_diagnosis")


def test_each_variant_changes_one_setting_of_the_recipe(mod):
    recipe = preset("lesson", "iql").to_dict()
    for name, changes in mod.VARIANTS.items():
        cfg = preset("lesson", "iql").override(changes).to_dict()
        changed = [(sec, k) for sec in recipe if isinstance(recipe[sec], dict)
                   for k in recipe[sec] if recipe[sec][k] != cfg[sec][k]]
        assert len(changed) == (0 if name == "recipe" else 1), (name, changed)
    assert mod.slug("cosine actor lr") == "cosine-actor-lr"


def test_same_as_table3_compares_the_curve_where_a_trial_on_these_arrays_exists(mod, tmp_path):
    curve = [{"step": 2500, "normalized_mean": 42.1, "normalized_std": 3.0}, {"step": 5000, "normalized_mean": 44.6}]
    (tmp_path / f"{mod.DATASET}__iql__seed0.json").write_text(json.dumps(
        {"dataset_arrays": "abc", "curve": [{"step": 2500, "normalized_mean": 42.1}, {"step": 5000, "normalized_mean": 44.6}]}))
    assert mod.same_as_table3(curve, 0, "abc", tmp_path) is True  # other keys of a point do not matter
    assert mod.same_as_table3(curve[:1] + [{"step": 5000, "normalized_mean": 44.7}], 0, "abc", tmp_path) is False
    assert mod.same_as_table3(curve, 0, "other arrays", tmp_path) is None
    assert mod.same_as_table3(curve, 1, "abc", tmp_path) is None  # no seed-1 trial


def test_main_writes_each_run_once_and_skips_what_the_store_holds(mod, tmp_path, monkeypatch):
    trained = []

    def fake_train(ds, algo, cfg, seed, out_dir, progress, eval_every, eval_episodes):
        trained.append((cfg.iql.beta, seed, out_dir.name))
        assert (algo, eval_every, eval_episodes) == ("iql", 2500, 10)
        return SimpleNamespace(curve=[{"step": 2500, "normalized_mean": 40.0 + seed},
                                      {"step": 5000, "normalized_mean": 10.0 * cfg.iql.beta}])
    monkeypatch.setattr(mod, "load_dataset", lambda name, progress: SimpleNamespace(name=name))
    monkeypatch.setattr(mod, "dataset_arrays_hash", lambda ds: "arrays")
    monkeypatch.setattr(mod, "train_agent", fake_train)
    monkeypatch.setattr(mod, "load_agent", lambda path: SimpleNamespace(path=path))
    monkeypatch.setattr(mod, "weight_summary", lambda agent, ds: {"from": agent.path.parent.name, "top_1pct_share": 0.5})
    out = tmp_path / "d.json"
    args = ["--seeds", "0", "1", "--variants", "beta 1", "recipe", "--updates", "5000", "--out", str(out),
            "--cache", str(tmp_path / "cache")]
    assert mod.main(args) == 0
    assert trained == [(1.0, 0, "beta-1__seed0"), (1.0, 1, "beta-1__seed1"), (3.0, 0, "recipe__seed0"),
                       (3.0, 1, "recipe__seed1")]
    runs = json.loads(out.read_text())["runs"]
    assert [(r["variant"], r["seed"], r["peak"], r["last"]) for r in runs] == \
        [("beta 1", 0, 40.0, 10.0), ("beta 1", 1, 41.0, 10.0), ("recipe", 0, 40.0, 30.0), ("recipe", 1, 41.0, 30.0)]
    assert runs[0]["changes"] == {"iql": {"beta": 1.0}} and runs[0]["same_as_table3"] is None
    assert runs[3]["weights"]["from"] == "recipe__seed1"  # the run's own final network
    assert mod.main(args) == 0 and len(trained) == 4  # all in the store: nothing trained again
    assert mod.main(args[:-4] + ["--updates", "7500", "--out", str(out), "--cache", str(tmp_path / "cache")]) == 0
    assert len(trained) == 8  # another length is another run (the same folder: train_agent resumes it)


def test_bad_input_is_refused_before_anything_runs(mod, tmp_path, capsys):
    out = tmp_path / "d.json"
    for argv, said in [(["--variants", "beta 2"], "unknown variant(s) ['beta 2']; valid: 'recipe'"),
                       (["--updates", "100"], "--updates must be >= 2500"),
                       (["--seeds", "-1"], "--seeds must be >= 0")]:
        with pytest.raises(SystemExit):
            mod.main(argv + ["--out", str(out)])
        assert said in capsys.readouterr().err
    assert not out.exists()


def test_weight_summary_by_hand(mod):
    """200 transitions, the expert half the second 100: advantages 0 on the medium half (weight 1), ln 2 on
    the expert half (weight 2) but for two at ln 10, clipped to max_weight 3."""
    import numpy as np
    import torch

    from cgm_lite.config import IQLConfig
    from cgm_lite.data.normalizer import ObsNormalizer
    from tests.toys import toy_dataset
    ds = toy_dataset(200)
    ds.name, ds.meta = "halfcheetah-medium-expert", {"segments": [["m.npz", 100], ["e.npz", 100]]}
    adv = torch.zeros(200)
    adv[100:], adv[150:152] = float(np.log(2.0)), float(np.log(10.0))
    seen = []

    def value_loss(batch):
        seen.append(len(batch.states))
        return None, adv
    agent = SimpleNamespace(model=SimpleNamespace(iql=IQLConfig(beta=1.0, max_weight=3.0, reward_scale=1.0),
                                                  value_loss=value_loss),
                            normalizer=ObsNormalizer.identity(ds.obs_dim))
    got = mod.weight_summary(agent, ds)
    total = 100 * 1 + 98 * 2 + 2 * 3
    assert seen == [200]  # the whole dataset in one batch
    assert got == {"expert_share": round(202 / total, 3), "top_1pct_share": round(6 / total, 3), "at_clip": 0.01}
