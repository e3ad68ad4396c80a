"""Replay a run in MuJoCo: ``quadadapt replay RUN`` (the passive viewer, real time or slower)
and ``quadadapt video RUN`` (MuJoCo's offscreen renderer, encoded to MP4 or GIF).

Both read the run folder's ``model.xml`` (the compiled true vehicle) and the logged pose
(``pos_m``, ``quat_wxyz`` of ``flight.npz``), set ``qpos`` and call ``mj_forward``: nothing is
simulated again. The scene adds what a run's model leaves out: a ground grid, a light and the
chase camera of ``models/quadrotor/scene.xml`` (it tracks the vehicle's CoM).

Headless rendering: ``MUJOCO_GL=egl`` (default here when no display is set; Mesa's
``libegl1``/``libegl-mesa0`` render in software without a GPU) or ``MUJOCO_GL=osmesa``
(``libosmesa6``). The encoder is imageio with imageio-ffmpeg (an ffmpeg binary in its wheel;
the ``video`` extra).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results.run_folder import LOG, MODEL, load_log


class NoDisplay(QuadadaptError):
    """The passive viewer needs a display."""


def _headless_gl() -> None:
    """Pick a headless OpenGL backend when none is set and there is no display: EGL. MuJoCo
    reads MUJOCO_GL when it is first imported; if it already was (this package imports it), its
    context class is switched to EGL's before the renderer is made."""
    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux") or os.environ.get("DISPLAY"):
        return
    os.environ["MUJOCO_GL"] = "egl"
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if "mujoco.rendering.classic.gl_context" in sys.modules:
        from mujoco.rendering.classic import gl_context

        try:
            from mujoco.egl import GLContext
        except Exception:  # no libEGL: leave it, the renderer reports what is missing
            return
        gl_context.GLContext = GLContext


def scene_model(run_dir: str | Path):
    """The run's model with a ground, a light and the chase camera added (through MjSpec)."""
    import mujoco

    run = Path(run_dir)
    if not (run / MODEL).is_file():
        raise QuadadaptError(f"{run}: no {MODEL} (not a full run folder)")
    spec = mujoco.MjSpec.from_file(str(run / MODEL))
    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                           rgb1=[0.2, 0.3, 0.4], rgb2=[0.1, 0.2, 0.3], width=512, height=512,
                           mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.8, 0.8, 0.8])
    mat = spec.add_material(name="grid", texrepeat=[2, 2], texuniform=True, reflectance=0.2)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], material="grid", contype=0, conaffinity=0)
    world.add_light(name="sun", pos=[0, 0, 5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    # scene.xml's chase camera, raised so that it looks straight at the vehicle (which starts at z = 1).
    cam = world.add_camera(name="chase", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[-1.2, -1.2, 1.96])
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    cam.alt.xyaxes = [1, -1, 0, 0.4, 0.4, 1]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    return spec.compile()


def poses(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, qpos rows [x y z qw qx qy qz]) from the run's log."""
    run = Path(run_dir)
    if not (run / LOG).is_file():
        raise QuadadaptError(f"{run}: no {LOG} to replay (a sweep flight keeps only its summary; fly it with --full-logs)")
    log = load_log(run)
    return log["t_s"], np.concatenate([log["pos_m"], log["quat_wxyz"]], axis=1)


def frame_times(t_s: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Flight times of the video frames: ``fps`` frames per second of video, ``speed`` seconds of
    flight per second of video."""
    if fps <= 0 or speed <= 0:
        raise QuadadaptError("video: --fps and --speed must be positive")
    duration = float(t_s[-1] - t_s[0]) if len(t_s) else 0.0
    n = int(np.floor(duration * fps / speed + 1e-9)) + 1
    return t_s[0] + np.arange(n) * speed / fps


def _pose_at(t_s: np.ndarray, qpos: np.ndarray, t: float) -> np.ndarray:
    i = int(np.clip(np.searchsorted(t_s, t, side="right") - 1, 0, len(t_s) - 1))
    return qpos[i]


def render_video(run_dir: str | Path, out: str | Path, fps: float = 30.0, speed: float = 1.0, width: int = 640, height: int = 480,
                 max_frames: int | None = None, progress: Callable[[int, int], None] | None = None) -> dict:
    """Render the run from the chase camera into a video file; returns what was written."""
    _headless_gl()
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise QuadadaptError("video: imageio is not installed; pip install -e '.[video]'") from None
    import mujoco

    t_s, qpos = poses(run_dir)
    times = frame_times(t_s, fps, speed)
    if max_frames is not None:
        times = times[:max_frames]
    model = scene_model(run_dir)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # no OpenGL context: say which backend and what to install
        raise QuadadaptError(f"video: MuJoCo could not open an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')} "
                             f"({exc}); install libegl1 (EGL) or libosmesa6 and set MUJOCO_GL=osmesa") from None
    kwargs = {"fps": fps}
    if out.suffix.lower() in (".mp4", ".mkv", ".mov", ".avi"):
        kwargs.update(codec="libx264", quality=7, macro_block_size=8, pixelformat="yuv420p")
    try:
        writer = imageio.get_writer(str(out), **kwargs)
    except Exception as exc:
        raise QuadadaptError(f"video: cannot write {out} ({exc}); MP4 needs imageio-ffmpeg (pip install -e '.[video]')") from None
    camera = model.camera("chase").id
    with writer:
        for k, t in enumerate(times):
            data.qpos[:7] = _pose_at(t_s, qpos, float(t))
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            writer.append_data(renderer.render())
            if progress is not None:
                progress(k + 1, len(times))
    renderer.close()
    return {"file": str(out), "frames": len(times), "fps": fps, "speed": speed, "width": width, "height": height,
            "flight_s": float(times[-1] - times[0]) if len(times) else 0.0}


def replay(run_dir: str | Path, speed: float = 1.0, loop: bool = False) -> None:
    """Replay the run in MuJoCo's passive viewer at ``speed`` × real time (≤ 1 for slower)."""
    if speed <= 0:
        raise QuadadaptError("replay: --speed must be positive")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay("replay: no display here (DISPLAY is not set); render a video instead: quadadapt video RUN")
    import mujoco
    import mujoco.viewer

    t_s, qpos = poses(run_dir)
    model = scene_model(run_dir)
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        viewer.cam.fixedcamid = model.camera("chase").id
        while viewer.is_running():
            start = time.perf_counter()
            for i in range(len(t_s)):
                if not viewer.is_running():
                    return
                data.qpos[:7] = qpos[i]
                data.time = t_s[i]
                mujoco.mj_forward(model, data)
                viewer.sync()
                wait = (t_s[i] - t_s[0]) / speed - (time.perf_counter() - start)
                if wait > 0:
                    time.sleep(wait)
            if not loop:
                break
