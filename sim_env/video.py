"""Offscreen MP4 of a gait run (MuJoCo's renderer, EGL or MUJOCO_GL, piped into ffmpeg); what can render here."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path


def _ffmpeg() -> str | None:
    """An ffmpeg executable: on PATH, or the one the optional `imageio-ffmpeg` wheel bundles."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError):
            return None
    return exe


def gl_support() -> str | None:
    """None when MuJoCo can render offscreen here, else the reason it cannot."""
    try:
        import mujoco

        r = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 64, 64)
        r.close()
    except Exception as exc:  # the GL backends raise several types
        backend = getattr(getattr(mujoco, "GLContext", None), "__module__", "none")
        return (f"offscreen OpenGL is not available (MuJoCo's backend {backend}, chosen from MUJOCO_GL when mujoco "
                f"was first imported; MUJOCO_GL={os.environ.get('MUJOCO_GL')} now): {exc}")
    return None


def viewer_support() -> str | None:
    """None when the interactive MuJoCo viewer can open a window here, else the reason it cannot."""
    if sys.platform == "darwin":
        return None  # mujoco.viewer itself explains that macOS needs `mjpython`
    try:
        import glfw
    except ImportError as exc:
        return f"the MuJoCo viewer needs GLFW: {exc}"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ok = glfw.init()
    if not ok:
        why = "; ".join(str(w.message) for w in caught) or "glfw.init() failed"
        return f"no display for the MuJoCo viewer (GLFW: {why})"
    glfw.terminate()
    return None


def video_support() -> str | None:
    """None when an MP4 can be rendered here, else the reason it cannot."""
    if _ffmpeg() is None:
        return "no ffmpeg to encode the MP4 (install ffmpeg, or `pip install puzzlebot[video]` for imageio-ffmpeg)"
    return gl_support()


def camera(lookat=(0.0, 0.0, 0.0)):
    """The view of the docked pair used by the videos and the env: from above, 0.7 m away."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.lookat[:] = lookat
    cam.distance, cam.elevation, cam.azimuth = 0.7, -60, 90
    return cam


def render_video(params, path: Path, fps: int = 10) -> Path:
    """Re-run the gait and encode one frame per 1 / fps simulated seconds into an MP4 through ffmpeg."""
    import mujoco

    from sim_env.gait import Runner

    r = Runner(params)
    renderer = mujoco.Renderer(r.scene.model, 240, 320)
    cam = camera()
    proc = subprocess.Popen([_ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
                             "-s", "320x240", "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", str(path)],
                            stdin=subprocess.PIPE)
    try:
        hold = params.period / len(params.gait)
        for _ in range(params.cycles):
            for state in params.gait:
                for _ in range(max(1, int(round(hold * fps)))):
                    r.advance(1.0 / fps, state)
                    renderer.update_scene(r.data, cam)
                    proc.stdin.write(renderer.render().tobytes())
    finally:
        renderer.close()
        proc.stdin.close()
        proc.wait()
    return path
