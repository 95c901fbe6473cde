"""Choose MuJoCo's off-screen OpenGL backend *before* mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported. ``import cgm_lite`` therefore calls
:func:`configure` first: a value the user set is kept (and checked); otherwise the first backend whose
library loads is chosen, EGL (GPU or Mesa's llvmpipe) then OSMesa (pure software). Nothing here raises:
problems are recorded and reported by :func:`require` (called by ``cgm_lite.view.render``) and by
``python -m cgm_lite doctor``, with what to install.
"""
from __future__ import annotations

import ctypes
import os
import sys
from dataclasses import dataclass

# Values MuJoCo accepts on Linux; only egl and osmesa work without a display.
VALID = ("egl", "osmesa", "glfw", "glx", "disable", "disabled", "off")
OFFSCREEN = {"egl": ("libEGL.so.1", "libOpenGL.so.0"), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6")}
INSTALL_HINT = ("install EGL (Debian/Ubuntu: apt-get install libegl1 libopengl0 libgl1-mesa-dri) or OSMesa "
                "(apt-get install libosmesa6, then MUJOCO_GL=osmesa); everything except rendering works "
                "without them")


class RenderingUnavailable(RuntimeError):
    """Off-screen rendering cannot work here; the message says why and what to install."""


@dataclass
class GLStatus:
    backend: str | None  # the MUJOCO_GL value in force, or None when none could be chosen
    chosen_by: str  # "user", "cgm_lite" or "none"
    problem: str | None = None  # why rendering cannot work, if known before trying


def _loads(libs: tuple[str, ...], egl: bool) -> bool:
    try:
        if egl:  # EGL needs both the EGL and the OpenGL dispatch library
            return all(_try(lib) for lib in libs)
        return any(_try(lib) for lib in libs)
    except Exception:  # pragma: no cover - defensive, ctypes raises OSError
        return False


def _try(lib: str) -> bool:
    try:
        ctypes.CDLL(lib)
        return True
    except OSError:
        return False


def library_available(backend: str) -> bool:
    """Can the shared libraries of ``backend`` ('egl' or 'osmesa') be loaded?"""
    return _loads(OFFSCREEN[backend], egl=backend == "egl")


def choose(environ: dict, available=library_available) -> GLStatus:
    """Pure decision: which MUJOCO_GL to use, given the environment and a library probe."""
    user = environ.get("MUJOCO_GL")
    if user is not None:
        value = user.strip().lower()
        if value not in VALID:
            return GLStatus(user, "user", f"MUJOCO_GL={user!r} is not a value MuJoCo accepts; allowed: "
                                          f"{', '.join(VALID[:4])} (egl or osmesa for off-screen). Unset "
                                          "it to let cgm_lite choose.")
        if value in ("disable", "disabled", "off"):
            return GLStatus(value, "user", f"rendering is switched off (MUJOCO_GL={user!r})")
        if value in OFFSCREEN and not available(value):
            return GLStatus(value, "user", f"MUJOCO_GL={value} but its libraries {OFFSCREEN[value]} do not "
                                           f"load; {INSTALL_HINT}")
        return GLStatus(value, "user")
    for backend in ("egl", "osmesa"):
        if available(backend):
            return GLStatus(backend, "cgm_lite")
    return GLStatus(None, "none", f"no off-screen OpenGL library found; {INSTALL_HINT}")


STATUS: GLStatus | None = None


def configure() -> GLStatus:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) for this process unless the user chose; never raises."""
    global STATUS
    if STATUS is not None:
        return STATUS
    STATUS = choose(os.environ)
    if STATUS.chosen_by == "cgm_lite":
        if "mujoco" in sys.modules:
            STATUS.problem = ("mujoco was imported before cgm_lite, so MUJOCO_GL could not be set: "
                              f"import cgm_lite first or set MUJOCO_GL={STATUS.backend} yourself")
        else:
            os.environ["MUJOCO_GL"] = STATUS.backend
            os.environ.setdefault("PYOPENGL_PLATFORM", STATUS.backend)
    return STATUS


class InvalidGLSetting(RuntimeError):
    """MUJOCO_GL holds a value MuJoCo rejects: ``import mujoco`` itself would fail."""


def check_mujoco_importable() -> None:
    """Raise :class:`InvalidGLSetting` (a clear message) where ``import mujoco`` would fail on MUJOCO_GL."""
    status = configure()
    if status.backend is not None and status.backend.strip().lower() not in VALID:
        raise InvalidGLSetting(status.problem)


def require() -> str:
    """Return the backend in use, or raise :class:`RenderingUnavailable` with a clear reason."""
    status = configure()
    if status.problem:
        raise RenderingUnavailable(status.problem)
    return status.backend
