import numpy as np
import pytest

from cgm_lite.data.policies import KEYS, load_policy, save_policy


def params(obs=4, act=2, h=8, seed=0):
    rng = np.random.default_rng(seed)
    shapes = {"w0": (obs, h), "b0": (h,), "w1": (h, h), "b1": (h,), "w_mu": (h, act), "b_mu": (act,),
              "w_logstd": (h, act), "b_logstd": (act,)}
    return {k: rng.normal(size=s).astype(np.float32) for k, s in shapes.items()}


def test_roundtrip_and_forward(tmp_path):
    p = params()
    save_policy(tmp_path / "pi.npz", p, {"env": "test"})
    pol = load_policy(tmp_path / "pi.npz")
    assert pol.card == {"env": "test"} and (pol.obs_dim, pol.act_dim) == (4, 2)
    obs = np.ones((3, 4), np.float32)
    h = np.maximum(np.maximum(obs @ p["w0"] + p["b0"], 0) @ p["w1"] + p["b1"], 0)
    np.testing.assert_allclose(pol.act(obs), np.tanh(h @ p["w_mu"] + p["b_mu"]), rtol=1e-5)
    a1 = pol.act(obs, np.random.default_rng(1))
    a2 = pol.act(obs, np.random.default_rng(1))
    assert np.array_equal(a1, a2) and np.all(np.abs(a1) <= 1) and not np.allclose(a1, pol.act(obs))


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="miss"):
        save_policy(tmp_path / "x.npz", {k: v for k, v in params().items() if k != "w1"}, {})
    save_policy(tmp_path / "pi.npz", params(), {})
    with pytest.raises(ValueError, match="observation has size 5, this policy takes 4"):
        load_policy(tmp_path / "pi.npz").act(np.zeros((1, 5)))
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "none.npz")
    assert set(KEYS) == set(params())
