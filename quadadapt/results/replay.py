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

import math
import os
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from quadadapt.errors import OutputError, QuadadaptError
from quadadapt.results.outputs import atomic_path, check_file_target
from quadadapt.results.run_folder import LOG, MODEL, RunFolderError, load_log, load_model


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


MAX_FPS = 240.0
MIN_FPS = 0.1
MIN_SPEED, MAX_SPEED = 1e-3, 1e3  # flight seconds per video (or wall) second
MIN_SIZE_PX, MAX_SIZE_PX = 16, 4096  # frame width and height; 4096 holds 4K, one frame is at most 48 MiB
MAX_FRAMES = 100_000
MAX_VIDEO_PIXELS = 2 * 10**10
"""Frames × width × height of one video: the rendering work (and, encoded, the disk) a video may
take. 1080p: 9,600 frames (5.4 min at 30 fps); 640x480: 65,000 frames (36 min)."""
VIDEO_SUFFIXES = (".mp4", ".gif", ".mkv", ".mov", ".avi")
POSE_COLUMNS = ("t_s", "pos_m", "quat_wxyz")


def scene_model(run_dir: str | Path, width: int = 640, height: int = 480):
    """The run's model with a ground, a light and the chase camera added (through MjSpec), its
    rendering settings MuJoCo's defaults and its offscreen buffer ``width`` x ``height`` (so that
    a model file cannot make the renderer allocate more)."""
    import mujoco

    spec = load_model(run_dir)
    default = mujoco.MjSpec().visual
    for field in ("shadowsize", "offsamples", "numslices", "numstacks", "numquads"):
        setattr(spec.visual.quality, field, getattr(default.quality, field))
    spec.visual.global_.offwidth, spec.visual.global_.offheight = width, height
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
    try:
        return spec.compile()
    except Exception as exc:  # noqa: BLE001 - names clash with what the scene adds: the model is not quadadapt's
        raise RunFolderError(f"{Path(run_dir) / MODEL}: cannot add the replay scene to it: {' '.join(str(exc).split())[:160]}") from None


def poses(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, qpos rows [x y z qw qx qy qz]) from the run's log."""
    log = load_log(run_dir, require=POSE_COLUMNS, columns=POSE_COLUMNS, min_samples=1)
    qpos = np.concatenate([log["pos_m"], log["quat_wxyz"]], axis=1).astype(float)
    # A pose MuJoCo cannot draw (a non-finite value, a zero quaternion) is held at the last good one.
    good = np.isfinite(qpos).all(axis=1) & (np.linalg.norm(np.nan_to_num(qpos[:, 3:]), axis=1) > 1e-9)
    if not good.any():
        raise RunFolderError(f"{Path(run_dir) / LOG}: no sample with a finite position and attitude to draw")
    last = np.maximum.accumulate(np.where(good, np.arange(len(good)), -1))
    qpos = qpos[np.where(last >= 0, last, np.argmax(good))]
    return log["t_s"].astype(float), qpos


def frame_count(t_s: np.ndarray, fps: float, speed: float) -> int:
    """How many frames :func:`frame_times` gives, computed without making them."""
    if not (fps > 0 and speed > 0):
        raise QuadadaptError("video: --fps and --speed must be positive")
    with np.errstate(over="ignore"):
        duration = float(t_s[-1] - t_s[0]) if len(t_s) else 0.0
    frames = duration * fps / speed + 1e-9
    if not math.isfinite(frames):
        raise QuadadaptError("video: the flight's duration is not finite")
    return math.floor(frames) + 1


def frame_times(t_s: np.ndarray, fps: float, speed: float, max_frames: int | None = None) -> np.ndarray:
    """Flight times of the video frames: ``fps`` frames per second of video, ``speed`` seconds of
    flight per second of video (at most ``max_frames``)."""
    n = frame_count(t_s, fps, speed)
    if max_frames is not None:
        n = min(n, max_frames)
    return t_s[0] + np.arange(n) * speed / fps


def check_video_size(frames: int, width: int, height: int) -> None:
    """Refuse a video beyond :data:`MAX_FRAMES` or :data:`MAX_VIDEO_PIXELS` (one line)."""
    if frames > MAX_FRAMES or frames * width * height > MAX_VIDEO_PIXELS:
        raise QuadadaptError(f"video: {frames} frames of {width}x{height} is more than a video may hold ({MAX_FRAMES} frames, "
                             f"{MAX_VIDEO_PIXELS:.0e} pixels in all); lower --fps, raise --speed, give --frames or a smaller "
                             f"--width/--height")


def _pose_at(t_s: np.ndarray, qpos: np.ndarray, t: float) -> np.ndarray:
    i = int(np.clip(np.searchsorted(t_s, t, side="right") - 1, 0, len(t_s) - 1))
    return qpos[i]


def render_video(run_dir: str | Path, out: str | Path, fps: float = 30.0, speed: float = 1.0, width: int = 640, height: int = 480,
                 max_frames: int | None = None, progress: Callable[[int, int], None] | None = None) -> dict:
    """Render the run from the chase camera into a video file; returns what was written. The
    target, the run folder and the video's size are checked before a renderer is made; the
    file is written atomically (the old one, or the complete new one)."""
    if not (MIN_FPS <= fps <= MAX_FPS and MIN_SPEED <= speed <= MAX_SPEED):
        raise QuadadaptError(f"video: --fps must be in [{MIN_FPS:g}, {MAX_FPS:g}] and --speed in [{MIN_SPEED:g}, {MAX_SPEED:g}]")
    if not (MIN_SIZE_PX <= width <= MAX_SIZE_PX and MIN_SIZE_PX <= height <= MAX_SIZE_PX):
        raise QuadadaptError(f"video: --width and --height must be in [{MIN_SIZE_PX}, {MAX_SIZE_PX}] pixels")
    out = check_file_target(out, VIDEO_SUFFIXES, "--out")
    t_s, qpos = poses(run_dir)
    frames = frame_count(t_s, fps, speed)
    if max_frames is not None:
        frames = min(frames, max_frames)
    check_video_size(frames, width, height)
    model = scene_model(run_dir, width, height)
    times = frame_times(t_s, fps, speed, frames)
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise QuadadaptError("video: imageio is not installed; pip install 'quadadapt[video]'") from None
    import mujoco

    _headless_gl()
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # no OpenGL context: say which backend and what to install
        raise QuadadaptError(f"video: MuJoCo could not open an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')} "
                             f"({' '.join(str(exc).split())[:200]}); install libegl1 (EGL) or libosmesa6 and set MUJOCO_GL=osmesa") from None
    kwargs = {"fps": fps}
    if out.suffix.lower() in (".mp4", ".mkv", ".mov", ".avi"):
        kwargs.update(codec="libx264", quality=7, macro_block_size=8, pixelformat="yuv420p")
    camera = model.camera("chase").id
    try:
        with atomic_path(out) as tmp:
            try:
                writer = imageio.get_writer(str(tmp), **kwargs)
            except Exception as exc:  # noqa: BLE001 - imageio's plugins raise many types
                raise QuadadaptError(f"video: cannot write {out} ({' '.join(str(exc).split())[:200]}); MP4 needs imageio-ffmpeg "
                                     f"(pip install 'quadadapt[video]')") from None
            try:
                with writer:
                    for k, t in enumerate(times):
                        data.qpos[:7] = _pose_at(t_s, qpos, float(t))
                        mujoco.mj_forward(model, data)
                        renderer.update_scene(data, camera=camera)
                        writer.append_data(renderer.render())
                        if progress is not None:
                            progress(k + 1, len(times))
            except (OSError, RuntimeError) as exc:  # the encoder failing (a full disk ends ffmpeg): one line
                raise OutputError(f"{out}: could not write the video: {' '.join(str(exc).split())[:200]}") from None
    finally:
        renderer.close()
    return {"file": str(out), "frames": len(times), "fps": fps, "speed": speed, "width": width, "height": height,
            "flight_s": float(times[-1] - times[0]) if len(times) else 0.0}


def replay(run_dir: str | Path, speed: float = 1.0, loop: bool = False) -> None:
    """Replay the run in MuJoCo's passive viewer at ``speed`` × real time (≤ 1 for slower)."""
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise QuadadaptError(f"replay: --speed must be in [{MIN_SPEED:g}, {MAX_SPEED:g}]")
    t_s, qpos = poses(run_dir)  # the folder is read before any display or renderer is needed
    model = scene_model(run_dir)
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay("replay: no display here (DISPLAY is not set); render a video instead: quadadapt video RUN")
    import mujoco
    import mujoco.viewer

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
                # Short sleeps: a long gap between samples still lets the viewer be closed.
                while viewer.is_running():
                    wait = (t_s[i] - t_s[0]) / speed - (time.perf_counter() - start)
                    if wait <= 0:
                        break
                    time.sleep(min(wait, 0.05))
            if not loop:
                break
