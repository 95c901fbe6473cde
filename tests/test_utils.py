import json

import numpy as np
import pytest

from cgm_lite import utils


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    p = tmp_path / "sub" / "f.json"
    utils.atomic_write_json(p, {"a": 1})
    utils.atomic_write_json(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 2}
    assert [x.name for x in p.parent.iterdir()] == ["f.json"]


def test_atomic_write_failure_keeps_old_file(tmp_path):
    p = tmp_path / "f.json"
    utils.atomic_write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        utils.atomic_write_json(p, {"a": object()})  # not serialisable: fails before any write
    assert json.loads(p.read_text()) == {"a": 1}


def test_set_seed_repeats_numbers():
    import torch
    utils.set_seed(3)
    a = (np.random.rand(), torch.rand(1).item())
    utils.set_seed(3)
    assert a == (np.random.rand(), torch.rand(1).item())


def test_write_result_records_how_it_ran(tmp_path):
    out = utils.write_result(tmp_path / "r.json", {"speed": 1.5})
    saved = json.loads((tmp_path / "r.json").read_text())
    assert saved == out and saved["speed"] == 1.5
    assert {"machine", "torch_threads", "load_average_at_end", "command"} <= set(saved)
