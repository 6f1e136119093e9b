"""Offscreen MP4 of a gait run (MuJoCo's renderer, EGL or MUJOCO_GL, piped into ffmpeg); what can render here."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

from fem.io import atomic_path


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


class Recorder:
    """An MP4 of a run as it happens: one frame per 1 / fps simulated seconds, MuJoCo's offscreen
    renderer piped into ffmpeg.

    Pass it as `on_step` to `sim_env.gait.run` (called with the runner after every physics step), so
    that the video shows the very run the CSV and JSON report, not a second one. Use it as a context
    manager, or call `close`, to finish the file.
    """

    def __init__(self, model, path: Path, fps: int = 10, width: int = 320, height: int = 240):
        import mujoco

        if not fps > 0:
            raise ValueError(f"fps = {fps!r} is invalid; valid range: (0, inf) frames per simulated second")
        self.path, self.fps, self.frames = Path(path), fps, 0
        self._renderer = mujoco.Renderer(model, height, width)
        self._camera = camera()
        # ffmpeg writes a temporary file, renamed onto `path` by a close that succeeds
        self._file = contextlib.ExitStack()
        tmp = self._file.enter_context(atomic_path(self.path))
        self._ffmpeg = subprocess.Popen([_ffmpeg(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
                                         "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p",
                                         str(tmp)], stdin=subprocess.PIPE)

    def __call__(self, runner) -> None:
        # A frame each time the simulated time reaches the next multiple of 1 / fps.
        if runner.time >= (self.frames + 1) / self.fps - 1e-9:
            self._renderer.update_scene(runner.data, self._camera)
            self._ffmpeg.stdin.write(self._renderer.render().tobytes())
            self.frames += 1

    def close(self) -> Path:
        with self._file:  # an error here leaves no file, and any earlier one at `path` in place
            self._renderer.close()
            self._ffmpeg.stdin.close()
            if self._ffmpeg.wait() != 0:
                raise RuntimeError(f"ffmpeg failed to encode {self.path} (exit code {self._ffmpeg.returncode})")
        return self.path

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
