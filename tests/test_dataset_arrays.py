"""scripts/dataset_arrays.py: what one recipe gives on this kind of processor."""
import json

import pytest

from tests import scripts


def load_script():
    return scripts.load_script("dataset_arrays")


def rec(episodes, terminals, score, arrays, fingerprint="f1"):
    return {"transitions": 100, "episodes": episodes, "terminals": terminals, "return_mean": 1.0,
            "normalized_mean": score, "fingerprint": fingerprint, "arrays": arrays}


def test_the_comparison_by_hand():
    mod = load_script()
    store = {"CPU B": {"hopper-medium": rec(400, 374, 50.59, "bbb")},
             "CPU A": {"hopper-medium": rec(388, 361, 52.17, "aaa"), "toy": rec(3, 0, 1.0, "ttt", "f9")}}
    cards = {"hopper-medium": {"episodes": 388, "terminals": 361, "normalized_mean": 52.16, "fingerprint": "f1"}}
    assert mod.comparison_markdown(store, cards).splitlines()[2:] == [
        "| hopper-medium | the card (`data/datasets.json`) | 388 | 361 | 52.2 | not recorded |",
        "| hopper-medium | CPU A | 388 | 361 | 52.2 | `aaa` |",
        "| hopper-medium | CPU B | 400 | 374 | 50.6 | `bbb` |",
        "| toy | CPU A | 3 | 0 | 1.0 | `ttt` |"]
    cards["hopper-medium"]["fingerprint"] = "f0"  # a card of an older recipe is named as such
    assert "| CPU A (another recipe than the card) | 388 |" in mod.comparison_markdown(store, cards)


def test_main_keeps_the_other_cpus_entries(tmp_path, monkeypatch, capsys):
    mod = load_script()
    out = tmp_path / "arrays.json"
    out.write_text(json.dumps({"another CPU": {"hopper-medium": rec(388, 361, 52.2, "aaa")}}))
    monkeypatch.setattr(mod, "record", lambda name, cache_dir: rec(7, 1, 3.0, f"hash-of-{name}"))
    monkeypatch.setattr(mod, "machine_kind", lambda: "this CPU")
    assert mod.main(["hopper-medium", "--out", str(out)]) == 0
    store = json.loads(out.read_text())
    assert store == {"another CPU": {"hopper-medium": rec(388, 361, 52.2, "aaa")},
                     "this CPU": {"hopper-medium": rec(7, 1, 3.0, "hash-of-hopper-medium")}}
    # the real card of hopper-medium has another fingerprint than the made-up "f1"
    assert "| hopper-medium | this CPU (another recipe than the card) | 7 | 1 | 3.0 | `hash-of-hopper-medium` |" \
        in capsys.readouterr().out


def test_a_small_dataset_is_recorded_with_its_hash(monkeypatch):
    """record() on real (small) data: the summary load_dataset gives and the pipeline's hash of its arrays."""
    from cgm_lite.data import regenerated
    from cgm_lite.experiments.pipeline import dataset_arrays_hash
    mod = load_script()
    small = regenerated.load_dataset("hopper-medium-replay", size=3000, progress=False)
    monkeypatch.setattr(mod, "load_dataset", lambda name, cache_dir, progress: small)
    r = mod.record("hopper-medium-replay")
    assert r["arrays"] == dataset_arrays_hash(small) and r["transitions"] == 3000 and r["fresh"] is False
    assert r["episodes"] == small.summary()["episodes"] and r["fingerprint"] == small.meta["fingerprint"]


def test_a_bad_name_is_refused(tmp_path):
    mod = load_script()
    with pytest.raises((ValueError, KeyError), match="hopper-medium"):
        mod.main(["hopper-mediun", "--out", str(tmp_path / "a.json")])
    assert not (tmp_path / "a.json").exists()
