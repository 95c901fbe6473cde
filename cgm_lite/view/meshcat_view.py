"""A 3-D meshcat scene of a MuJoCo model, animated by a trajectory and saved as one HTML file.

The scene is built from the model itself: every body becomes a meshcat frame and every geom a
primitive inside it, so animating a rollout only means setting one transform per body per frame.
No meshcat server is started: a :class:`Recorder` stands in for meshcat's server connection and
keeps the drawing commands, and :func:`scene_html` packs them with meshcat's bundled viewer script
(three.js, inlined) into a page that needs no network. (meshcat's own server binds 127.0.0.1.)

Conventions that differ between the two libraries (checked in the tests):
    - MuJoCo box sizes are half-lengths; meshcat ``Box`` takes full lengths.
    - MuJoCo cylinders and capsules run along their local +Z; meshcat (three.js) cylinders along +Y,
      so a +90 degree turn about X is appended. meshcat has no capsule: cylinder + two end spheres.
    - A MuJoCo plane is infinite where its size is 0; here it is a thin box (20 m where size is 0)
      whose top face is the plane.
Meshes, height fields and SDF geoms are skipped: :func:`build_scene` returns their names.
"""
from __future__ import annotations

import base64
import io
import json
import os
from dataclasses import dataclass
from html import escape
from pathlib import Path

import meshcat
import meshcat.animation as ma
import meshcat.geometry as mg
import mujoco
import numpy as np
import umsgpack
from IPython.display import HTML, IFrame
from PIL import Image

from cgm_lite.utils import atomic_write_bytes

__all__ = ["Primitive", "geom_primitives", "body_transforms", "checker_png", "view_centres", "Recorder",
           "build_scene", "animate", "scene_html", "export_html", "show"]

G = mujoco.mjtGeom
PLANE, HFIELD, SPHERE, CAPSULE = int(G.mjGEOM_PLANE), int(G.mjGEOM_HFIELD), int(G.mjGEOM_SPHERE), int(G.mjGEOM_CAPSULE)
ELLIPSOID, CYLINDER, BOX = int(G.mjGEOM_ELLIPSOID), int(G.mjGEOM_CYLINDER), int(G.mjGEOM_BOX)
NOT_DRAWN = (HFIELD, int(G.mjGEOM_MESH), int(G.mjGEOM_SDF))  # height fields, meshes, SDF geoms
PLANE_THICKNESS = 0.02  # metres; the box that draws a plane sits just below it
INFINITE_PLANE_HALF_SIZE = 10.0  # metres; used where a plane's size is 0 (MuJoCo: infinite)
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # +90 deg about X


@dataclass(frozen=True)
class Primitive:
    """One meshcat shape: ``kind`` in box / sphere / cylinder / ellipsoid, ``dims`` in meshcat units
    (box: full lengths (3,); sphere: (radius,); cylinder: (height, radius) along +Y; ellipsoid: radii
    (3,)) and ``transform``, its 4x4 pose in the geom's body frame."""
    kind: str
    dims: tuple
    transform: np.ndarray


def _pose(pos, quat) -> np.ndarray:
    """4x4 transform from a position and a MuJoCo (w, x, y, z) quaternion (normalised here)."""
    q = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, q)
    T = np.eye(4)
    T[:3, :3] = rot.reshape(3, 3)
    T[:3, 3] = pos
    return T


def _shift(T: np.ndarray, dz: float) -> np.ndarray:
    """``T`` moved by ``dz`` along its own local Z axis."""
    out = T.copy()
    out[:3, 3] += dz * T[:3, 2]
    return out


def geom_primitives(geom_type: int, size, pos, quat) -> list[Primitive]:
    """The meshcat primitives that draw one MuJoCo geom (``geom_type``: an ``mjtGeom`` value;
    ``size``, ``pos``, ``quat``: the model's ``geom_size``, ``geom_pos``, ``geom_quat`` rows).

    Returns [] for geoms this viewer does not draw (height field, mesh, SDF)."""
    size = np.asarray(size, dtype=np.float64)
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size < 0):
        raise ValueError(f"size must be 3 finite non-negative numbers (MuJoCo geom_size), got {size}")
    if np.shape(pos) != (3,) or np.shape(quat) != (4,) or np.linalg.norm(quat) == 0:
        raise ValueError(f"pos must have shape (3,) and quat shape (4,) non-zero, got {pos}, {quat}")
    T = _pose(pos, quat)
    r, h = float(size[0]), float(size[1])
    if geom_type == PLANE:
        hx, hy = (s if s > 0 else INFINITE_PLANE_HALF_SIZE for s in size[:2])
        return [Primitive("box", (2 * hx, 2 * hy, PLANE_THICKNESS), _shift(T, -PLANE_THICKNESS / 2))]
    if geom_type == SPHERE:
        return [Primitive("sphere", (r,), T)]
    if geom_type == ELLIPSOID:
        return [Primitive("ellipsoid", tuple(float(s) for s in size), T)]
    if geom_type == BOX:
        return [Primitive("box", tuple(2 * float(s) for s in size), T)]
    if geom_type == CYLINDER:
        return [Primitive("cylinder", (2 * h, r), T @ _Y_TO_Z)]
    if geom_type == CAPSULE:
        return [Primitive("cylinder", (2 * h, r), T @ _Y_TO_Z),
                Primitive("sphere", (r,), _shift(T, h)), Primitive("sphere", (r,), _shift(T, -h))]
    if geom_type in NOT_DRAWN:
        return []
    raise ValueError(f"geom_type must be an mjtGeom value 0..{max(NOT_DRAWN)}, got {geom_type}")


def _check_qpos(model, qpos) -> np.ndarray:
    q = np.asarray(qpos, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, {model.nq}) with T >= 1 for this model "
                         f"(nq={model.nq}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("qpos must be finite (found NaN or inf)")
    return q


def body_transforms(model, qpos) -> np.ndarray:
    """World poses (T, nbody, 4, 4) of every body for each row of ``qpos`` (T, nq), by forward
    kinematics (``mj_kinematics``: positions only, no velocities or contacts needed)."""
    q = _check_qpos(model, qpos)
    data = mujoco.MjData(model)
    out = np.tile(np.eye(4), (len(q), model.nbody, 1, 1))
    for t in range(len(q)):
        data.qpos[:] = q[t]
        mujoco.mj_kinematics(model, data)
        out[t, :, :3, :3] = data.xmat.reshape(-1, 3, 3)
        out[t, :, :3, 3] = data.xpos
    return out


class Recorder:
    """Stands in for meshcat's server connection (``Visualizer(window=Recorder())``): it keeps every
    drawing command, msgpack-encoded, instead of sending it, so no server or port is involved."""

    def __init__(self):
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        self.commands.append(umsgpack.packb(command.lower()))

    def get_scene(self) -> str:
        return scene_html(self.commands)

    def close(self) -> None:
        pass


def _name(model, obj, i: int, prefix: str) -> str:
    name = mujoco.mj_id2name(model, obj, i) or f"{prefix}{i}"
    return "".join(c if c.isalnum() or c in "_-." else "_" for c in name)


def _body_paths(model) -> list[str]:
    return [f"bodies/{b:02d}_{_name(model, mujoco.mjtObj.mjOBJ_BODY, b, 'body')}" for b in range(model.nbody)]


def _colour(model, g: int) -> tuple[int, float]:
    """(0xRRGGBB, opacity): the geom's rgba, or its material's where the geom keeps MuJoCo's default."""
    rgba = model.geom_rgba[g]
    if model.geom_matid[g] >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1.0]):
        rgba = model.mat_rgba[model.geom_matid[g]]
    r, gr, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgba[:3])
    return (r << 16) | (gr << 8) | b, float(rgba[3])


def checker_png(pixels: int = 64, dark: float = 0.8) -> bytes:
    """A PNG tile of 2 x 2 checker squares, white and ``dark`` grey (the material colour multiplies
    it): repeated once per metre it draws the 0.5 m squares that make the floor's motion visible."""
    if pixels < 2 or pixels % 2 or not 0 <= dark <= 1:
        raise ValueError(f"pixels must be an even number >= 2 and dark in [0, 1], got {pixels}, {dark}")
    half = np.arange(pixels) < pixels // 2
    tile = np.where(half[:, None] == half[None, :], 255, round(255 * dark)).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(tile, mode="L").convert("RGB").save(buf, format="PNG")
    return buf.getvalue()


def build_scene(vis, model, qpos0=None) -> list[str]:
    """Add every geom of ``model`` to the meshcat visualizer ``vis`` under ``bodies/<body>/<geom>``,
    posed at ``qpos0`` (default: the model's ``qpos0``); planes get a checker texture (0.5 m squares).
    meshcat's own grid and axes are hidden. Returns the names of the geoms not drawn."""
    q0 = np.asarray(model.qpos0 if qpos0 is None else qpos0, dtype=np.float64)
    if q0.shape != (model.nq,):
        raise ValueError(f"qpos0 must have shape ({model.nq},) for this model, got {q0.shape}")
    poses = body_transforms(model, q0[None])[0]
    paths, skipped = _body_paths(model), []
    make = {"box": lambda d: mg.Box(list(d)), "sphere": lambda d: mg.Sphere(d[0]),
            "cylinder": lambda d: mg.Cylinder(d[0], d[1]), "ellipsoid": lambda d: mg.Ellipsoid(list(d))}
    for g in range(model.ngeom):
        name = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom")
        if model.geom_rgba[g, 3] == 0:  # invisible in MuJoCo too
            continue
        gtype = int(model.geom_type[g])
        prims = geom_primitives(gtype, model.geom_size[g], model.geom_pos[g], model.geom_quat[g])
        if not prims:
            skipped.append(name)
        colour, opacity = _colour(model, g)
        for k, p in enumerate(prims):
            material = mg.MeshLambertMaterial(color=colour, opacity=opacity)
            if gtype == PLANE:  # a checker texture, one 2 x 2 tile per metre
                material.map = mg.ImageTexture(mg.PngImage(checker_png()), wrap=[1000, 1000],  # repeat
                                               repeat=[p.dims[0], p.dims[1]])
            node = vis[f"{paths[model.geom_bodyid[g]]}/{name}/{k}"]
            node.set_object(make[p.kind](p.dims), material)
            node.set_transform(p.transform)
    for b, path in enumerate(paths):
        vis[path].set_transform(poses[b])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    return skipped


def view_centres(poses: np.ndarray, track_body: int | None) -> np.ndarray:
    """Points (T, 3) the camera looks at: ``track_body``'s x, y per frame at its first height
    (the floor does not bob with the hops); the origin everywhere when ``track_body`` is None."""
    centres = np.zeros((len(poses), 3))
    if track_body is not None:
        centres[:, :2] = poses[:, track_body, :2, 3]
        centres[:, 2] = poses[0, track_body, 2, 3]
    return centres


def animate(vis, model, qpos, fps: float = 50.0, track_body: int | None = 1, loop: bool = True,
            distance: float = 2.2) -> None:
    """Animate the scene of :func:`build_scene` along ``qpos`` (T, nq), ``fps`` frames per second.

    The camera looks from the side (-y), ``distance`` metres away, at :func:`view_centres` (with
    ``track_body=1`` it follows the torso of hopper / walker2d / halfcheetah). meshcat's mouse
    controls always orbit the scene origin, so the scene moves under a still camera instead.
    ``loop``: repeat forever (else play once and hold the last frame)."""
    if isinstance(fps, bool) or not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if track_body is not None and not (isinstance(track_body, (int, np.integer))
                                       and 0 <= track_body < model.nbody):
        raise ValueError(f"track_body must be a body id in 0..{model.nbody - 1} or None, got {track_body!r}")
    poses, paths = body_transforms(model, qpos), _body_paths(model)
    shift = np.tile(np.eye(4), (len(poses), 1, 1))
    shift[:, :3, 3] = -view_centres(poses, track_body)
    anim = ma.Animation(default_framerate=fps)
    for t in range(len(poses)):
        with anim.at_frame(vis, t) as frame:
            frame.set_transform(shift[t])  # the whole scene (this visualizer's root path)
            for b in range(1, model.nbody):  # the world body never moves
                frame[paths[b]].set_transform(poses[t, b])
    vis.set_transform(shift[0])
    # the camera's offset is written in three.js's Y-up frame: (x, up, -y)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, 0.3, float(distance)])
    vis.set_animation(anim, play=True, repetitions=float("inf") if loop else 1)


def _viewer_js() -> str:
    path = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist", "main.min.js")
    with open(path, encoding="utf-8") as f:
        return f.read().replace("</script", "<\\/script")


def scene_html(commands: list[bytes], title: str = "cgm_lite scene") -> str:
    """A self-contained HTML page that replays msgpack-encoded meshcat ``commands`` in meshcat's
    viewer (script inlined). When done the body carries ``data-status="ready"``; a script error sets
    ``data-error`` instead (the tests read both)."""
    blobs = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{escape(title)}</title>
<style>body {{margin: 0}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden}}</style>
</head><body>
<div id="meshcat-pane"></div>
<script>window.onerror = (msg) => {{ document.body.dataset.error = String(msg); }};</script>
<script>{_viewer_js()}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const b64 of {blobs}) {{
  viewer.handle_command_bytearray(Uint8Array.from(atob(b64), c => c.charCodeAt(0)));
}}
document.body.dataset.status = "ready";
</script>
</body></html>
"""


def export_html(model, qpos, path: str | Path, fps: float = 50.0, track_body: int | None = 1,
                loop: bool = True) -> Path:
    """Build the scene of ``model``, animate it along ``qpos`` (T, nq) and write one self-contained
    HTML file atomically to ``path``; returns the path. Size: ~0.9 MB plus ~0.13 KB per frame and
    moving body (hopper, 1000 frames: 1.5 MB); pass ``qpos[::k]`` with ``fps / k`` to shrink it.
    Real time for a gymnasium env: ``fps = 1 / env.unwrapped.dt`` (125 for Hopper-v5)."""
    q = _check_qpos(model, qpos)
    vis = meshcat.Visualizer(window=Recorder())
    skipped = build_scene(vis, model, q[0])
    animate(vis, model, q, fps=fps, track_body=track_body, loop=loop)
    if skipped:
        print(f"meshcat_view: not drawn (mesh / height field geoms): {', '.join(skipped)}")
    path = Path(path)
    atomic_write_bytes(path, vis.static_html().encode("utf-8"))
    return path


def show(path: str | Path, height: int = 600, embed: bool = True):
    """Display an exported scene in a notebook. ``embed=True`` copies the page into the notebook
    (an iframe ``srcdoc``: works offline and in saved notebooks, ~0.9 MB each); ``embed=False``
    links the file (an ``IFrame``; the path must be servable relative to the notebook). 600 px: tall
    enough for meshcat's open controls panel."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path must be an exported scene file, {path} does not exist")
    if not embed:
        return IFrame(str(path), width="100%", height=height)
    page = path.read_text(encoding="utf-8")
    return HTML(f'<div style="width: 100%; height: {height}px"><iframe srcdoc="{escape(page, quote=True)}" '
                'style="width: 100%; height: 100%; border: none"></iframe></div>')
