"""Off-screen MuJoCo frames, videos and their display in a notebook.

The GL backend was chosen when ``cgm_lite`` was imported (see :mod:`cgm_lite.glbackend`). Shadows and
reflections are off by default: software rendering (llvmpipe) is ~4x faster without them.
Videos are encoded with the ffmpeg binary that the ``imageio-ffmpeg`` wheel ships (no system ffmpeg).

``mujoco`` is imported inside the functions that need it, after :func:`require`: MuJoCo reads MUJOCO_GL
when it is imported and fails on a bad value, which must be reported (``doctor``), not crash this import.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
from IPython.display import Image, Video

from cgm_lite.glbackend import INSTALL_HINT, RenderingUnavailable, require

__all__ = ["RenderingUnavailable", "available", "Renderer", "render_env", "render_states", "save_video",
           "show_video", "count_frames"]


def available() -> bool:
    """True when off-screen rendering works here (tries one tiny frame, result cached)."""
    global _AVAILABLE
    if _AVAILABLE is None:
        try:
            check()
            _AVAILABLE = True
        except RenderingUnavailable:
            _AVAILABLE = False
    return _AVAILABLE


_AVAILABLE: bool | None = None


def check() -> str:
    """Render one 16x16 frame of an empty model; return the backend or raise RenderingUnavailable."""
    backend = require()
    import mujoco
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
        with mujoco.Renderer(model, 16, 16) as r:
            r.update_scene(mujoco.MjData(model))
            r.render()
    except Exception as e:  # the GL stack fails in many ways; wrap them all with the fix
        raise RenderingUnavailable(f"off-screen rendering with MUJOCO_GL={backend} failed "
                                   f"({type(e).__name__}: {e}); {INSTALL_HINT}") from e
    return backend


class Renderer:
    """A thin wrapper over ``mujoco.Renderer`` with a tracking camera and fast defaults.

    ``track_body``: body id the camera follows (1 = the torso of hopper / walker2d / halfcheetah);
    ``None`` gives MuJoCo's free default camera.
    """

    def __init__(self, model, width: int = 320, height: int = 240, shadows: bool = False,
                 reflections: bool = False, track_body: int | None = 1, distance: float = 3.5,
                 elevation: float = -15.0, azimuth: float = 90.0):
        require()
        import mujoco
        self._mj = mujoco
        self.model = model
        try:
            self._r = mujoco.Renderer(model, height, width)
        except Exception as e:
            raise RenderingUnavailable(f"could not create an off-screen renderer: {e}") from e
        self._r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        self._r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
        self.camera = mujoco.MjvCamera()
        if track_body is None:
            mujoco.mjv_defaultFreeCamera(model, self.camera)
        else:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self.camera.trackbodyid = track_body
            self.camera.distance, self.camera.elevation, self.camera.azimuth = distance, elevation, azimuth

    def frame(self, data) -> np.ndarray:
        """An RGB frame (height, width, 3) uint8 of ``data``'s current state."""
        self._r.update_scene(data, camera=self.camera)
        return self._r.render().copy()

    def close(self) -> None:
        self._r.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def render_env(env, **kw) -> np.ndarray:
    """One frame of a gymnasium MuJoCo env (any wrapper) in its current state."""
    u = env.unwrapped
    if not hasattr(u, "model") or not hasattr(u, "data"):
        raise TypeError(f"{type(u).__name__} is not a MuJoCo env (it has no model/data)")
    with Renderer(u.model, **kw) as r:
        return r.frame(u.data)


def mujoco_env(env) -> tuple[object, dict]:
    """The MuJoCo env inside ``env`` (the maze envs keep theirs as ``point_env`` / ``ant_env``) and the
    camera its video wants: the torso followed for a locomotion env, from higher up for the ant in its maze,
    the whole maze from MuJoCo's free camera for the point."""
    u = env.unwrapped
    if hasattr(u, "ant_env"):
        return u.ant_env, {"track_body": 1, "distance": 9.0, "elevation": -55.0}
    if hasattr(u, "point_env"):
        return u.point_env, {"track_body": None}
    return u, {}


def render_states(model, qpos: np.ndarray, qvel: np.ndarray | None = None, **kw) -> np.ndarray:
    """Frames (T, H, W, 3) of a stored trajectory: each row of ``qpos`` is set and forwarded."""
    import mujoco
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must have shape (T, {model.nq}) for this model, got {qpos.shape}")
    if qvel is not None and np.shape(qvel) != (len(qpos), model.nv):
        raise ValueError(f"qvel must have shape ({len(qpos)}, {model.nv}), got {np.shape(qvel)}")
    data = mujoco.MjData(model)
    frames = []
    with Renderer(model, **kw) as r:
        for t in range(len(qpos)):
            data.qpos[:] = qpos[t]
            if qvel is not None:
                data.qvel[:] = qvel[t]
            mujoco.mj_forward(model, data)
            frames.append(r.frame(data))
    return np.stack(frames)


def save_video(frames, path: str | Path, fps: int = 30) -> Path:
    """Encode frames (T, H, W, 3) uint8 to ``.mp4`` (H.264) or ``.gif``, written atomically."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise ValueError(f"frames must have shape (T>0, H, W, 3), got {frames.shape}")
    if frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 RGB, got {frames.dtype}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video format {suffix!r} not supported; use .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=suffix)
    os.close(fd)
    try:
        if suffix == ".mp4":
            h, w = frames.shape[1:3]
            # H.264 with yuv420p needs even sizes: pad by one pixel where needed
            frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            writer = imageio_ffmpeg.write_frames(tmp, (frames.shape[2], frames.shape[1]), fps=fps,
                                                 codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1,
                                                 output_params=["-loglevel", "error"])
            writer.send(None)
            for f in frames:
                writer.send(np.ascontiguousarray(f))
            writer.close()
        else:
            iio.imwrite(tmp, frames, extension=".gif", duration=1000 / fps, loop=0)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def count_frames(path: str | Path) -> int:
    """Number of frames in a video written by :func:`save_video` (decoded, not read from metadata)."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        return int(iio.imread(path, index=None).shape[0])
    return int(imageio_ffmpeg.count_frames_and_secs(str(path))[0])


def show_video(path: str | Path, width: int | None = None):
    """Display a saved video inline in a notebook (embedded, so the notebook file carries it)."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        return Image(filename=str(path), width=width)
    return Video(str(path), embed=True, width=width, html_attributes="controls loop muted autoplay")
