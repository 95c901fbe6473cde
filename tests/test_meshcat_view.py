"""meshcat_view: MuJoCo geoms -> meshcat primitives, body kinematics, the exported page (and, where
Debian's chromium is installed, that page rendered headless)."""
import io
import shutil
import subprocess

import numpy as np
import pytest

import cgm_lite  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)
from cgm_lite.view import meshcat_view as mv

mujoco = pytest.importorskip("mujoco")
meshcat = pytest.importorskip("meshcat")
umsgpack = pytest.importorskip("umsgpack")

IDENTITY_Q = [1.0, 0, 0, 0]


def _model(name="Hopper-v5"):
    import gymnasium as gym
    env = gym.make(name)
    return env.unwrapped.model, env.unwrapped.init_qpos.copy()


@pytest.fixture(scope="module")
def hopper():
    return _model()


def _hopper_qpos(q0, T=20):
    q = np.tile(q0, (T, 1))
    q[:, 0] = np.linspace(0.0, 0.4, T)   # root x: moves forward
    q[:, 3] = np.linspace(0.0, -0.5, T)  # thigh joint bends
    return q


# --- geom_primitives: the axis and size conventions -------------------------------------------
def test_capsule_along_z_becomes_y_cylinder_turned_about_x_plus_two_spheres():
    prims = mv.geom_primitives(mv.CAPSULE, [0.05, 0.2, 0], [0, 0, 0], IDENTITY_Q)
    assert [p.kind for p in prims] == ["cylinder", "sphere", "sphere"]
    cyl = prims[0]
    assert cyl.dims == (0.4, 0.05)  # full height, radius
    rot_x_90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_allclose(cyl.transform[:3, :3], rot_x_90, atol=1e-12)
    np.testing.assert_allclose(cyl.transform[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # +Y -> +Z
    np.testing.assert_allclose(prims[1].transform[:3, 3], [0, 0, 0.2])
    np.testing.assert_allclose(prims[2].transform[:3, 3], [0, 0, -0.2])
    assert prims[1].dims == (0.05,)


def test_rotated_capsule_axis_follows_the_geom_z_axis():
    # the hopper's foot: quat (0.707, 0, -0.707, 0) turns local +Z onto world -X
    quat = [np.sqrt(0.5), 0, -np.sqrt(0.5), 0]
    prims = mv.geom_primitives(mv.CAPSULE, [0.06, 0.195, 0], [-0.065, 0, 0.1], quat)
    np.testing.assert_allclose(prims[0].transform[:3, :3] @ [0, 1, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(prims[0].transform[:3, 3], [-0.065, 0, 0.1])
    np.testing.assert_allclose(prims[1].transform[:3, 3], [-0.065 - 0.195, 0, 0.1], atol=1e-12)


def test_box_half_sizes_are_doubled_and_pose_is_kept():
    quat = [np.cos(0.3), 0, 0, np.sin(0.3)]  # 0.6 rad about z
    (p,) = mv.geom_primitives(mv.BOX, [0.1, 0.2, 0.3], [1, 2, 3], quat)
    assert p.kind == "box" and p.dims == (0.2, 0.4, 0.6)
    np.testing.assert_allclose(p.transform[:3, 3], [1, 2, 3])
    np.testing.assert_allclose(p.transform[:2, 0], [np.cos(0.6), np.sin(0.6)], atol=1e-12)


def test_cylinder_sphere_ellipsoid():
    (c,) = mv.geom_primitives(mv.CYLINDER, [0.1, 0.5, 0], [0, 0, 0], IDENTITY_Q)
    assert c.kind == "cylinder" and c.dims == (1.0, 0.1)
    (s,) = mv.geom_primitives(mv.SPHERE, [0.25, 0, 0], [0, 0, 0], IDENTITY_Q)
    assert s.kind == "sphere" and s.dims == (0.25,)
    (e,) = mv.geom_primitives(mv.ELLIPSOID, [0.1, 0.2, 0.3], [0, 0, 0], IDENTITY_Q)
    assert e.kind == "ellipsoid" and e.dims == (0.1, 0.2, 0.3)


def test_plane_is_a_thin_box_whose_top_face_is_the_plane():
    (p,) = mv.geom_primitives(mv.PLANE, [20, 20, 0.125], [0, 0, 0], IDENTITY_Q)
    assert p.kind == "box" and p.dims == (40.0, 40.0, mv.PLANE_THICKNESS)
    assert p.transform[2, 3] + p.dims[2] / 2 == pytest.approx(0.0)
    (inf,) = mv.geom_primitives(mv.PLANE, [0, 0, 1], [0, 0, 0], IDENTITY_Q)  # size 0: infinite
    assert inf.dims[:2] == (2 * mv.INFINITE_PLANE_HALF_SIZE, 2 * mv.INFINITE_PLANE_HALF_SIZE)
    # a tilted plane (normal +X) is pushed back along its own normal
    (t,) = mv.geom_primitives(mv.PLANE, [1, 1, 0], [0, 0, 0], [np.sqrt(0.5), 0, np.sqrt(0.5), 0])
    np.testing.assert_allclose(t.transform[:3, 3], [-mv.PLANE_THICKNESS / 2, 0, 0], atol=1e-12)


def test_unsupported_geoms_give_nothing_and_bad_input_raises():
    for gtype in (mv.HFIELD, 7, 8):
        assert mv.geom_primitives(gtype, [1, 1, 1], [0, 0, 0], IDENTITY_Q) == []
    with pytest.raises(ValueError, match="geom_type"):
        mv.geom_primitives(42, [1, 1, 1], [0, 0, 0], IDENTITY_Q)
    with pytest.raises(ValueError, match="size"):
        mv.geom_primitives(mv.BOX, [1, 1], [0, 0, 0], IDENTITY_Q)
    with pytest.raises(ValueError, match="size"):
        mv.geom_primitives(mv.BOX, [1, -1, 1], [0, 0, 0], IDENTITY_Q)
    with pytest.raises(ValueError, match="quat"):
        mv.geom_primitives(mv.BOX, [1, 1, 1], [0, 0, 0], [0, 0, 0, 0])


# --- kinematics: our primitives land exactly where MuJoCo puts its geoms ----------------------
@pytest.mark.parametrize("name", ["Hopper-v5", "HalfCheetah-v5"])
def test_primitives_in_world_match_mujoco_geom_poses(name):
    model, q0 = _model(name)
    rng = np.random.default_rng(0)
    q = q0 + rng.normal(0, 0.3, size=(3, model.nq))
    poses = mv.body_transforms(model, q)
    assert poses.shape == (3, model.nbody, 4, 4)
    data = mujoco.MjData(model)
    for t in range(3):
        data.qpos[:] = q[t]
        mujoco.mj_kinematics(model, data)
        for g in range(model.ngeom):
            gtype = int(model.geom_type[g])
            if gtype == mv.PLANE:
                continue
            prim = mv.geom_primitives(gtype, model.geom_size[g], model.geom_pos[g], model.geom_quat[g])[0]
            world = poses[t, model.geom_bodyid[g]] @ prim.transform
            np.testing.assert_allclose(world[:3, 3], data.geom_xpos[g], atol=1e-9)
            axis = world[:3, 1] if prim.kind == "cylinder" else world[:3, 2]  # meshcat +Y = MuJoCo +Z
            np.testing.assert_allclose(axis, data.geom_xmat[g].reshape(3, 3)[:, 2], atol=1e-9)


def test_body_transforms_known_values_and_bad_qpos(hopper):
    model, q0 = hopper
    poses = mv.body_transforms(model, q0[None])
    np.testing.assert_allclose(poses[0, 1, :3, 3], [0, 0, 1.25])  # the torso stands at 1.25 m
    np.testing.assert_allclose(poses[0, 1, :3, :3], np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match=r"qpos must have shape \(T, 6\)"):
        mv.body_transforms(model, q0)  # 1-D
    with pytest.raises(ValueError, match=r"\(T, 6\)"):
        mv.body_transforms(model, np.zeros((4, 5)))
    with pytest.raises(ValueError, match="finite"):
        mv.body_transforms(model, np.full((2, 6), np.nan))


def test_view_centres_follow_the_body_at_its_first_height():
    poses = np.tile(np.eye(4), (3, 2, 1, 1))
    poses[:, 1, :3, 3] = [[0, 0, 1.2], [0.5, 0.1, 1.4], [1.0, 0.2, 0.9]]
    np.testing.assert_allclose(mv.view_centres(poses, 1), [[0, 0, 1.2], [0.5, 0.1, 1.2], [1.0, 0.2, 1.2]])
    np.testing.assert_allclose(mv.view_centres(poses, None), np.zeros((3, 3)))


def test_checker_png_has_two_tones_in_quadrants():
    from PIL import Image
    img = np.asarray(Image.open(io.BytesIO(mv.checker_png(8, dark=0.5))))
    assert img.shape == (8, 8, 3)
    assert img[0, 0, 0] == 255 and img[7, 7, 0] == 255 and img[0, 7, 0] == 128 and img[7, 0, 0] == 128
    with pytest.raises(ValueError, match="pixels"):
        mv.checker_png(7)


# --- the scene commands and the exported page (no browser) ------------------------------------
def _commands(model, q, **kw):
    vis = meshcat.Visualizer(window=mv.Recorder())
    skipped = mv.build_scene(vis, model, q[0])
    mv.animate(vis, model, q, **kw)
    return [umsgpack.unpackb(c) for c in vis.window.commands], skipped


def test_scene_has_one_object_per_primitive_and_an_animation_per_body(hopper):
    model, q0 = hopper
    q = _hopper_qpos(q0)
    cmds, skipped = _commands(model, q, fps=125.0)
    assert skipped == []
    n_prims = sum(len(mv.geom_primitives(int(model.geom_type[g]), model.geom_size[g], model.geom_pos[g],
                                         model.geom_quat[g])) for g in range(model.ngeom))
    assert sum(c["type"] == "set_object" for c in cmds) == n_prims == 1 + 4 * 3  # floor + 4 capsules
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert anim["options"] == {"play": True, "repetitions": float("inf")}
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert set(clips) == {"/meshcat"} | {f"/meshcat/{p}" for p in mv._body_paths(model)[1:]}
    torso = clips["/meshcat/" + mv._body_paths(model)[1]]
    assert torso["fps"] == 125.0
    pos = {t["name"]: t["keys"] for t in torso["tracks"]}[".position"]
    assert len(pos) == 20 and [k["time"] for k in pos] == list(range(20))
    np.testing.assert_allclose([k["value"] for k in pos], mv.body_transforms(model, q)[:, 1, :3, 3])
    # the scene moves under the camera: the root shift is minus the torso's x, y (height fixed)
    root = {t["name"]: t["keys"] for t in clips["/meshcat"]["tracks"]}[".position"]
    np.testing.assert_allclose([k["value"] for k in root][-1], [-0.4, 0, -1.25], atol=1e-12)


def test_animate_bad_arguments(hopper):
    model, q0 = hopper
    vis = meshcat.Visualizer(window=mv.Recorder())
    with pytest.raises(ValueError, match="fps"):
        mv.animate(vis, model, q0[None], fps=0)
    with pytest.raises(ValueError, match="track_body"):
        mv.animate(vis, model, q0[None], track_body=99)
    with pytest.raises(ValueError, match=r"qpos must have shape \(T, 6\)"):
        mv.animate(vis, model, np.zeros((0, 6)))
    with pytest.raises(ValueError, match=r"qpos0 must have shape \(6,\)"):
        mv.build_scene(vis, model, np.zeros(5))


def test_export_html_is_self_contained_and_starts_no_server(hopper, tmp_path, monkeypatch):
    import meshcat.visualizer

    def no_server(*a, **k):
        raise AssertionError("export_html must not start a meshcat server")
    monkeypatch.setattr(meshcat.visualizer, "start_zmq_server_as_subprocess", no_server)
    model, q0 = hopper
    path = mv.export_html(model, _hopper_qpos(q0), tmp_path / "sub" / "hopper.html", loop=False)
    assert path == tmp_path / "sub" / "hopper.html"
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in page and 'status = "ready"' in page
    assert "<script src" not in page and "cdn" not in page.lower()  # the viewer script is inlined
    assert 0.8e6 < len(page) < 1.2e6
    assert [p.name for p in path.parent.iterdir()] == ["hopper.html"]  # no temporary file left
    with pytest.raises(ValueError, match=r"\(T, 6\)"):
        mv.export_html(model, np.zeros((3, 4)), tmp_path / "bad.html")
    assert not (tmp_path / "bad.html").exists()


def test_show_embeds_or_links(hopper, tmp_path):
    model, q0 = hopper
    path = mv.export_html(model, q0[None], tmp_path / "one.html")
    embedded = mv.show(path, height=300)
    assert "<iframe srcdoc=" in embedded.data and "height: 300px" in embedded.data
    assert "&lt;!DOCTYPE html&gt;" in embedded.data and "<script" not in embedded.data  # escaped
    linked = mv.show(path, embed=False)
    assert linked.src == str(path)
    with pytest.raises(ValueError, match="path"):
        mv.show(tmp_path / "missing.html")


# --- the page in a real browser ---------------------------------------------------------------
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None)


def _chromium(args, tmp_path):
    cmd = [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,600",
           "--virtual-time-budget=3000", "--enable-logging=stderr", "--v=0", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium)")
def test_exported_page_renders_the_hopper_in_headless_chromium(hopper, tmp_path):
    from PIL import Image
    model, q0 = hopper
    page = mv.export_html(model, _hopper_qpos(q0), tmp_path / "hopper.html", fps=125.0)
    url = page.resolve().as_uri()

    dom = _chromium(["--dump-dom", url], tmp_path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert 'data-status="ready"' in dom.stdout, "the scene script did not finish"
    assert "data-error" not in dom.stdout, dom.stdout[-2000:]
    console = [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln and "GL Driver Message" not in ln]
    assert not [ln for ln in console if "error" in ln.lower() or "uncaught" in ln.lower()], console

    shot = tmp_path / "shot.png"
    run = _chromium([f"--screenshot={shot}", url], tmp_path)
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape == (600, 800, 3)
    assert img.std() > 20  # not a blank page: sky, checkered floor and robot
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    sky, robot = b > r + 40, (r > g + 15) & (g > b + 15)  # blue sky; the hopper is tan (0.8, 0.6, 0.4)
    assert sky[:100].mean() > 0.9
    ys, xs = np.nonzero(robot)
    assert len(ys) > 1000, f"only {len(ys)} robot-coloured pixels"
    assert 250 < xs.mean() < 550 and ys.max() - ys.min() > 120  # in the middle, upright (tall, not flat)
