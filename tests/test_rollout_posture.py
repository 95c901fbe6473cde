"""scripts/rollout_posture.py: the root's distance, pitch and z from qpos, against hand values and the env."""
import json

import gymnasium as gym
import numpy as np
import pytest

from tests import scripts


@pytest.fixture(scope="module")
def mod():
    return scripts.load_script("rollout_posture")


def test_posture_by_hand(mod):
    settle = mod.SETTLE
    # episode 1: x from 1 to 4, root z 0.5 then 0.7 after settling, pitch 0 then 0.2; episode 2 shorter than SETTLE
    q1 = np.zeros((settle + 11, 3))
    q1[:, 0] = np.linspace(1.0, 4.0, len(q1))
    q1[:settle, 1], q1[settle:, 1] = 0.5, 0.7
    q1[settle:, 2] = 0.2
    q2 = np.zeros((5, 3))
    q2[:, 0] = [0.0, 0.0, -1.0, -1.0, -2.0]
    q2[:, 1], q2[:, 2] = 0.3, -0.4
    q1[3, 2] = -0.15  # the opening: q1 leans back to -0.15 at its 4th state, +0.2 only after SETTLE;
    q1[mod.OPENING, 2] = -0.5  # a lean one state after the opening does not count
    got = mod.posture([q1, q2])
    assert got["episodes"] == 2
    assert got["distance_mean"] == pytest.approx((3.0 - 2.0) / 2)
    assert (got["distance_min"], got["distance_max"]) == (-2.0, 3.0)
    assert got["rootz_mean"] == pytest.approx((0.7 + 0.3) / 2)
    assert got["pitch_mean"] == pytest.approx((0.2 - 0.4) / 2)
    assert (got["pitch_min"], got["pitch_max"]) == (-0.4, 0.2)
    assert (got["opening_lean_min"], got["opening_lean_max"]) == (-0.4, -0.15)  # q2's whole 5 states lean -0.4
    assert got["opening_lean_mean"] == pytest.approx((-0.15 - 0.4) / 2)
    assert got["per_episode"] == {"distance": [3.0, -2.0], "pitch": [0.2, -0.4], "opening_lean": [-0.15, -0.4],
                                  "steps": [settle + 11, 5]}
    q1[5, 2] = 0.3  # a forward lean larger than the back lean is the one kept, sign and all
    assert mod.posture([q1])["opening_lean_mean"] == 0.3
    assert got["still"] == 0 and mod.posture([q2[:2], q1])["still"] == 1  # 0 m stood still, 3 m did not
    assert got["on_back"] == 0
    q2[:, 2] = -3.0  # on its back (about -pi), the other way round
    assert mod.posture([q1, q2])["on_back"] == 1
    q2[:, 2] = 6.2  # a full somersault, landed upright again: not on its back
    assert mod.posture([q2])["on_back"] == 0


def test_on_back_folds_the_pitch_into_one_turn(mod):
    # folded into [-pi, pi): 6.2 -> -0.083 (upright), 4.628 -> -1.655 and 3.3 stay past pi/2, -7.0 -> -0.717
    assert mod.on_back([6.2, 4.628, 3.3, -3.0, -7.0, 0.2, 1.5]) == 3
    assert mod.on_back([1.58, -1.58, 2 * np.pi + 1.58]) == 3 and mod.on_back([1.56, -1.56]) == 0


def test_recount_fixes_a_store_from_before_the_fold(mod, tmp_path, capsys):
    def entry(pitch, count):
        return {"on_back": count, "per_episode": {"pitch": pitch}}
    store = {"runs": [entry([3.2, 6.2, 7.0], 3), entry([0.1], 0)],
             "data": {"hopper-medium": entry([0.0, 3.14], 1) | {"parts": {"x": entry([6.3], 1)}}}}
    out = tmp_path / "p.json"
    out.write_text(json.dumps(store))
    assert mod.main(["--recount", "--out", str(out)]) == 0
    assert "2 'on its back' counts changed" in capsys.readouterr().out
    got = json.loads(out.read_text())
    assert [r["on_back"] for r in got["runs"]] == [1, 0]
    assert got["data"]["hopper-medium"]["on_back"] == 1 and got["data"]["hopper-medium"]["parts"]["x"]["on_back"] == 0
    assert mod.recount(got) == 0  # counted by today's rule already


@pytest.mark.parametrize("env_id", ["HalfCheetah-v5", "Hopper-v5", "Walker2d-v5"])
def test_posture_reads_the_env_as_its_observations_do(mod, env_id):
    """What posture takes for x, z and pitch, checked on the real env against its observations (qpos[1:] then
    qvel): the pitch is obs[:, 1] exactly, and the forward velocity obs[:, nq - 1] integrated over time
    (trapezoids of width dt) gives the distance within a few percent of the path (MuJoCo integrates the inner
    steps' velocities; an observation shows the last one)."""
    env = gym.make(env_id)
    nq, dt = env.unwrapped.model.nq, env.unwrapped.dt
    obs, qpos = [env.reset(seed=0)[0]], [env.unwrapped.data.qpos.copy()]
    for t in range(200):
        o, _, term, _, _ = env.step(0.8 * np.sin(0.3 * t + np.arange(env.action_space.shape[0])))
        obs.append(o)
        qpos.append(env.unwrapped.data.qpos.copy())
        if term:
            break
    env.close()
    obs, qpos = np.array(obs), np.array(qpos)
    got = mod.posture([qpos])
    after = obs[mod.SETTLE:] if len(obs) > mod.SETTLE else obs
    assert got["pitch_mean"] == pytest.approx(after[:, 1].mean(), abs=1e-4)
    assert got["rootz_mean"] == pytest.approx(after[:, 0].mean(), abs=1e-4)
    v = obs[:, nq - 1]
    path = np.abs(v[1:]).sum() * dt
    assert abs(got["distance_mean"] - (v[1:] + v[:-1]).sum() / 2 * dt) < 0.05 * path


def test_data_posture_splits_a_medium_expert_dataset_where_its_recipe_does(mod):
    """Three episodes in the first segment (the medium policy's, 6 transitions) and two in the second: the
    parts hold those episodes' postures, the whole all five; a dataset of another level has no parts."""
    from cgm_lite.data.dataset import OfflineDataset
    lengths, n, nq = [2, 1, 3, 4, 2], 12, 6
    qpos = np.zeros((n, nq))
    qpos[:, 0] = np.arange(n, dtype=float)  # x = index: an episode of length L travels L - 1
    qpos[6:, 2] = -0.3  # the expert episodes lean back
    ends = np.cumsum(lengths) - 1
    term = np.zeros(n, bool)
    term[ends] = True
    ds = OfflineDataset(observations=np.zeros((n, 11), np.float32), actions=np.zeros((n, 3), np.float32),
                        rewards=np.zeros(n, np.float32), next_observations=np.zeros((n, 11), np.float32),
                        terminals=term, timeouts=np.zeros(n, bool), qpos=qpos, qvel=np.zeros((n, 6)),
                        name="hopper-medium-expert", env_id="Hopper-v5",
                        meta={"segments": [["m.npz", 6], ["e.npz", 6]]})
    got = mod.data_posture(ds)
    assert got["episodes"] == 5 and set(got["parts"]) == {"medium (m.npz)", "expert (e.npz)"}
    med, exp = got["parts"]["medium (m.npz)"], got["parts"]["expert (e.npz)"]
    assert med["episodes"] == 3 and med["per_episode"]["distance"] == [1.0, 0.0, 2.0] and med["opening_lean_mean"] == 0
    assert exp["episodes"] == 2 and exp["per_episode"]["distance"] == [3.0, 1.0] and exp["opening_lean_mean"] == -0.3
    ds.name = "hopper-medium"
    assert "parts" not in mod.data_posture(ds)
    ds.qpos = None
    with pytest.raises(SystemExit, match="hopper-medium has no stored qpos"):
        mod.data_posture(ds)


def test_bad_input_is_refused_and_nothing_written(mod, tmp_path, capsys):
    with pytest.raises(SystemExit, match="Hopper, HalfCheetah, Walker2d only"):
        mod.check_body("pointmaze-medium")
    mod.check_body("HalfCheetah-v5")  # no error
    out = tmp_path / "p.json"
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path), "--out", str(out)])
    assert "no checkpoint.pt in" in capsys.readouterr().err
    (tmp_path / "checkpoint.pt").write_bytes(b"")
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path), "--episodes", "0", "--out", str(out)])
    assert "--episodes must be >= 1 (got 0)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main(["--out", str(out)])
    assert "pass at least one RUN_DIR" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main(["--recount", "--out", str(out)])
    assert "--recount: no posture store at" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path), "--recount", "--out", str(out)])
    assert "--recount replays nothing" in capsys.readouterr().err
    assert not out.exists()
