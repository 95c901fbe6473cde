"""GL backend choice, rendering, video encoding, and the doctor command."""
import os
import subprocess
import sys

import numpy as np
import pytest

import cgm_lite  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)
from cgm_lite import glbackend
from cgm_lite.view import render


def test_choose_respects_user_value():
    st = glbackend.choose({"MUJOCO_GL": "osmesa"}, available=lambda b: True)
    assert (st.backend, st.chosen_by, st.problem) == ("osmesa", "user", None)


def test_choose_prefers_egl_then_osmesa_then_none():
    assert glbackend.choose({}, available=lambda b: True).backend == "egl"
    assert glbackend.choose({}, available=lambda b: b == "osmesa").backend == "osmesa"
    st = glbackend.choose({}, available=lambda b: False)
    assert st.backend is None and "apt-get install libegl1" in st.problem


def test_choose_invalid_value_explains_allowed_values():
    st = glbackend.choose({"MUJOCO_GL": "foo"}, available=lambda b: True)
    assert "MUJOCO_GL='foo'" in st.problem and "egl" in st.problem and "osmesa" in st.problem


def test_choose_user_backend_whose_library_is_missing():
    st = glbackend.choose({"MUJOCO_GL": "egl"}, available=lambda b: False)
    assert "do not load" in st.problem and "libosmesa6" in st.problem


def _run(args, **env):
    e = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    e.update(env)
    return subprocess.run([sys.executable, "-m", "cgm_lite", *args], capture_output=True, text=True,
                          env=e, timeout=120)


def test_doctor_invalid_mujoco_gl_is_a_clear_error_not_a_traceback():
    p = _run(["doctor"], MUJOCO_GL="foo")
    assert p.returncode == 1
    assert "MUJOCO_GL='foo' is not a value MuJoCo accepts" in p.stdout
    assert "Traceback" not in p.stdout + p.stderr


def test_render_raises_clear_error_when_backend_unusable(monkeypatch):
    monkeypatch.setattr(glbackend, "STATUS", glbackend.GLStatus("foo", "user", "MUJOCO_GL='foo' is bad"))
    with pytest.raises(render.RenderingUnavailable, match="MUJOCO_GL='foo'"):
        render.check()


needs_render = pytest.mark.skipif(not render.available(), reason="off-screen rendering unavailable here")


@needs_render
def test_doctor_passes_here():
    p = _run(["doctor"])
    assert p.returncode == 0, p.stdout + p.stderr
    assert "rendering        works" in p.stdout
    from cgm_lite.utils import cpu_description
    line = next(x for x in p.stdout.splitlines() if x.startswith("CPU "))
    assert cpu_description() in line
    # the precision "auto" picks here, with its reason: fp32 exactly where the CPU has no bf16 units
    chosen = next(x for x in p.stdout.splitlines() if x.startswith("precision "))
    assert ("train in fp32 (auto: this CPU has no bf16 units" in chosen) == ("no bf16 units" in line)
    assert ("train in bf16 autocast (auto: this CPU has bf16 units" in chosen) == ("no bf16 units" not in line)


@needs_render
def test_render_env_frame_is_an_image_of_the_hopper():
    import gymnasium as gym
    env = gym.make("Hopper-v5")
    env.reset(seed=0)
    frame = render.render_env(env, width=64, height=48)
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image


@needs_render
def test_render_states_follows_qpos_and_checks_shape():
    import gymnasium as gym
    env = gym.make("Hopper-v5")
    model = env.unwrapped.model
    qpos = np.tile(env.unwrapped.init_qpos, (3, 1))
    qpos[2, 1] += 0.5  # lift the hopper in the last frame
    frames = render.render_states(model, qpos, width=64, height=48, track_body=None)
    assert frames.shape == (3, 48, 64, 3)
    assert np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[1], frames[2])
    with pytest.raises(ValueError, match="qpos must have shape"):
        render.render_states(model, qpos[:, :2])


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_save_video_writes_every_frame(tmp_path, suffix):
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, size=(17, 33, 45, 3), dtype=np.uint8)  # odd sizes on purpose
    path = render.save_video(frames, tmp_path / f"clip{suffix}", fps=10)
    assert path.exists() and path.stat().st_size > 0
    assert render.count_frames(path) == 17
    assert [p.name for p in tmp_path.iterdir()] == [f"clip{suffix}"]  # no temp file left behind


def test_save_video_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        render.save_video(np.zeros((2, 8, 8, 3), np.float32), tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="shape"):
        render.save_video(np.zeros((8, 8, 3), np.uint8), tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="use .mp4 or .gif"):
        render.save_video(np.zeros((2, 8, 8, 3), np.uint8), tmp_path / "a.avi")
    assert list(tmp_path.iterdir()) == []


def test_mujoco_env_finds_the_simulation_inside_the_maze_envs():
    import gymnasium as gym
    from cgm_lite.experiments.rollout import make_env
    hopper = gym.make("Hopper-v5")
    assert render.mujoco_env(hopper) == (hopper.unwrapped, {})
    point = make_env("PointMaze_UMaze-v3")
    sim, camera = render.mujoco_env(point)
    assert sim is point.unwrapped.point_env and sim.dt == pytest.approx(0.01) and camera == {"track_body": None}
    ant = make_env("AntMaze_UMaze-v5")
    sim, camera = render.mujoco_env(ant)
    assert sim is ant.unwrapped.ant_env and sim.dt == pytest.approx(0.05) and camera["track_body"] == 1
