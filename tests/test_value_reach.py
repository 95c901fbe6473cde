"""scripts/value_reach.py: an earlier call's runs are kept only when they were made on the same data."""
import json

import pytest

from tests import scripts


def test_previous_runs_are_kept_for_the_same_data_and_refused_for_other_arrays(tmp_path):
    mod = scripts.load_script("value_reach")
    out = tmp_path / "reach.json"
    assert mod.previous_runs(out, "pointmaze-medium", "f1", "a1") == []  # no file yet
    out.write_text(json.dumps({"dataset": "pointmaze-medium", "dataset_fingerprint": "f1", "runs": [{"s": 1}]}))
    assert mod.previous_runs(out, "pointmaze-medium", "f1", "a1") == [{"s": 1}]  # older file: arrays unknown
    out.write_text(json.dumps({"dataset": "pointmaze-medium", "dataset_fingerprint": "f1", "dataset_arrays": "a1",
                               "runs": [{"s": 2}]}))
    assert mod.previous_runs(out, "pointmaze-medium", "f1", "a1") == [{"s": 2}]
    with pytest.raises(SystemExit, match=r"arrays a1\), not on pointmaze-medium \(f1, arrays a2\)"):
        mod.previous_runs(out, "pointmaze-medium", "f1", "a2")
    with pytest.raises(SystemExit, match="not on pointmaze-umaze"):
        mod.previous_runs(out, "pointmaze-umaze", "f1", "a1")
