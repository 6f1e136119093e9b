"""Suite-wide test ordering, and the fixtures several test directories share.

Under the README's `-n auto --dist loadfile` a test file is one unit of work for a worker. Files marked
`heavy(seconds=S)` (minutes of FEM each; S measured on one worker of a two-core machine) are collected
first, the longest first, so that the light files fill the other workers' time instead of one heavy file
running alone at the end of the run. pytest-xdist would reorder the files by their number of tests
(`--loadscope-reorder`, its default since 3.6), which put the five-test convergence file, the longest,
after dozens of light ones; pyproject.toml's `addopts` turns that off.
"""


import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

# MuJoCo picks its OpenGL backend when it is first imported. `import sim_env` sets EGL (offscreen) unless
# MUJOCO_GL says otherwise; a test file that imports mujoco first would leave it on GLFW, which needs a
# display, and the render tests collected after it in that worker would fail.
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def older_blas_kernels() -> str:
    """An `OPENBLAS_CORETYPE` that any CPU of this architecture runs, older than most pick for themselves
    (Nehalem: SSE4.2): a process forced to it rounds BLAS products as another machine would."""
    return {"x86_64": "Nehalem", "aarch64": "ARMV8"}[platform.machine()]


@pytest.fixture
def older_cpu_environment(older_blas_kernels) -> dict[str, str]:
    """Environment variables under which a process computes as an older CPU of this architecture would:
    OpenBLAS on `older_blas_kernels`, and numpy on its baseline code, without the SIMD code (AVX2, AVX-512
    SVML) it picks per CPU for its ufuncs."""
    from puzzlebot.io import numpy_simd

    return {"OPENBLAS_CORETYPE": older_blas_kernels, "NPY_DISABLE_CPU_FEATURES": " ".join(numpy_simd())}


@pytest.fixture
def python_output():
    """Run Python `code` in a fresh interpreter with `env` added to this one's environment (a CPU's kernels
    are picked at start-up): its stdout, stripped. A failing run fails the test."""
    def run(code: str, env: dict[str, str] | None = None) -> str:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).resolve().parents[1], env={**os.environ, **(env or {})}).stdout.strip()
    return run


def _seconds(item) -> float:
    mark = item.get_closest_marker("heavy")
    return 0.0 if mark is None else float(mark.kwargs.get("seconds", 1.0))


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: -_seconds(item))  # stable: file order kept among equals
