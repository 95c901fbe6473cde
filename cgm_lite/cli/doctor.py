"""``python -m cgm_lite doctor``: is this machine ready for the workbook? Says what is broken and why."""
from __future__ import annotations

import importlib
import platform
import sys
from importlib.metadata import PackageNotFoundError, version

import cgm_lite
from cgm_lite import glbackend
from cgm_lite.utils import choose_bf16, cpu_description

def add_arguments(command: str, doc) -> None:
    doc.add_argument("--no-render", action="store_true", help="do not require off-screen rendering")
    doc.set_defaults(func=lambda a: run(check_render=not a.no_render))


REQUIRED = ["numpy", "torch", "mujoco", "gymnasium", "matplotlib", "ipywidgets", "jupyterlab", "nbval",
            "imageio_ffmpeg", "h5py", "tqdm", "meshcat", "ray"]


def _version(name: str) -> str:
    importlib.import_module(name)
    try:
        return version(name.replace("_", "-"))
    except PackageNotFoundError:
        return "?"


def run(check_render: bool = True, out=print) -> int:
    """Print the report; return 0 when everything required works, 1 otherwise."""
    problems: list[str] = []
    out(f"cgm_lite {cgm_lite.__version__}  python {platform.python_version()}  "
        f"({platform.machine()}, {platform.system()})")
    status = glbackend.configure()
    out(f"MUJOCO_GL        {status.backend or '(none)'}  (chosen by {status.chosen_by})")
    try:
        glbackend.check_mujoco_importable()
    except glbackend.InvalidGLSetting as e:
        out(f"FAIL  {e}")
        return 1
    for name in REQUIRED:
        try:
            out(f"{name:<16} {_version(name)}")
        except Exception as e:  # an import can fail in many ways; report each one
            problems.append(f"{name} does not import ({type(e).__name__}: {e}); run `make setup`")
            out(f"{name:<16} MISSING")
    try:  # each package imported here, one by one: a broken one is reported, not a crash of the doctor
        import torch
        out(f"torch threads    {torch.get_num_threads()}  (CPU build: {not torch.cuda.is_available()})")
    except Exception:
        pass
    cpu = cpu_description()
    out(f"CPU              {cpu}")
    out(f"precision        the sequence models train in {choose_bf16('auto', cpu)[1]}; --bf16 / --fp32 force one")
    try:
        import imageio_ffmpeg
        out(f"ffmpeg           {imageio_ffmpeg.get_ffmpeg_exe()}")
    except Exception as e:
        problems.append(f"no ffmpeg binary from imageio-ffmpeg ({e})")
    try:
        import gymnasium as gym
        env = gym.make("Hopper-v5")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        out("Hopper-v5        steps")
    except Exception as e:
        problems.append(f"gymnasium cannot run Hopper-v5 ({type(e).__name__}: {e})")
    if check_render:
        from cgm_lite.view import render  # here: it imports mujoco, which a bad MUJOCO_GL breaks
        try:
            backend = render.check()
            out(f"rendering        works ({backend}, off-screen)")
        except render.RenderingUnavailable as e:
            problems.append(f"rendering: {e}. (Run `python -m cgm_lite doctor --no-render` to check the "
                            "rest; notebooks then skip their videos.)")
    for p in problems:
        out(f"FAIL  {p}")
    out("OK: the workbook is ready." if not problems else f"{len(problems)} problem(s) found.")
    return 1 if problems else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run())
