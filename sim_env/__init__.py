"""MuJoCo scenes, gaits, metrics, the Gymnasium environment and the hardware bridge."""

import os

# MuJoCo picks its OpenGL backend when it is imported: offscreen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

from sim_env.gait import GaitParams, GaitResult, design_params, run, slip_series
from sim_env.pullout import pull
from sim_env.scene import SceneParams, build_pair

__all__ = ["GaitParams", "GaitResult", "SceneParams", "build_pair", "design_params", "pull", "register_envs", "run",
           "slip_series"]


def register_envs() -> tuple[str, ...]:
    """Register the Gymnasium ids (`sim_env.envs.IDS`: PuzzleDock-v0, ...) and return them.

    Explicit, so that `import sim_env` does not import gymnasium; the env class is `sim_env.env.PuzzleDockEnv`.
    """
    from sim_env.envs import IDS

    return tuple(IDS)
