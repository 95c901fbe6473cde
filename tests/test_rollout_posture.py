"""scripts/rollout_posture.py: the root's distance, height and pitch, from recorded qpos and from observations."""
import gymnasium as gym
import numpy as np
import pytest

from tests import scripts


@pytest.fixture(scope="module")
def mod():
    return scripts.load_script("rollout_posture")


def test_rollout_posture_by_hand(mod):
    settle = mod.SETTLE
    # episode 1: x from 1 to 4, height 0.5 then 0.7 after settling, pitch 0 then 0.2; episode 2 shorter than SETTLE
    q1 = np.zeros((settle + 11, 3))
    q1[:, 0] = np.linspace(1.0, 4.0, len(q1))
    q1[:settle, 1], q1[settle:, 1] = 0.5, 0.7
    q1[settle:, 2] = 0.2
    q2 = np.zeros((5, 3))
    q2[:, 0] = [0.0, 0.0, -1.0, -1.0, -2.0]
    q2[:, 1], q2[:, 2] = 0.3, -0.4
    got = mod.rollout_posture([q1, q2])
    assert got["episodes"] == 2
    assert got["distance_mean"] == pytest.approx((3.0 - 2.0) / 2)
    assert (got["distance_min"], got["distance_max"]) == (-2.0, 3.0)
    assert got["still"] == 0 and mod.rollout_posture([q2[:2], q1])["still"] == 1  # 0 m stood still, 3 m did not
    assert got["height_mean"] == pytest.approx((0.7 + 0.3) / 2)
    assert got["pitch_mean"] == pytest.approx((0.2 - 0.4) / 2)
    assert got["length_mean"] == pytest.approx((settle + 10 + 4) / 2)


@pytest.mark.parametrize("env_id", ["HalfCheetah-v5", "Hopper-v5", "Walker2d-v5"])
def test_observations_give_what_the_recorded_qpos_gives(mod, env_id):
    """The observation layout the data side relies on, checked on the real env: obs[0], obs[1] are qpos[1],
    qpos[2] exactly, and the forward velocity summed times dt is the distance within a few percent of the
    path (MuJoCo integrates the inner steps' velocities; the observation shows the last)."""
    nq, dt = mod.body_of(env_id)
    env = gym.make(env_id)
    obs, qpos = [env.reset(seed=0)[0]], [env.unwrapped.data.qpos.copy()]
    for t in range(200):
        o, _, term, _, _ = env.step(0.8 * np.sin(0.3 * t + np.arange(env.action_space.shape[0])))
        obs.append(o)
        qpos.append(env.unwrapped.data.qpos.copy())
        if term:
            break
    env.close()
    obs, qpos = np.array(obs), np.array(qpos)
    from_data = mod.data_posture(obs[:-1], [slice(0, len(obs) - 1)], nq, dt)  # s_0 .. s_{T-1}, as in a dataset
    from_qpos = mod.rollout_posture([qpos[:-1]])
    assert from_data["height_mean"] == pytest.approx(from_qpos["height_mean"], abs=1e-6)
    assert from_data["pitch_mean"] == pytest.approx(from_qpos["pitch_mean"], abs=1e-6)
    path = np.abs(obs[:, nq - 1]).sum() * dt
    assert abs(from_data["distance_mean"] - (qpos[-1, 0] - qpos[0, 0])) < 0.1 * path


def test_other_bodies_and_missing_folders_are_refused(mod, tmp_path):
    with pytest.raises(SystemExit, match="Hopper, HalfCheetah, Walker2d only"):
        mod.body_of("pointmaze-medium")
    with pytest.raises(SystemExit):
        mod.main([str(tmp_path), "--out", str(tmp_path / "p.json")])
    assert not (tmp_path / "p.json").exists()
