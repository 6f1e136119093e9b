"""Files written by the commands: atomic JSON and stderr logs."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np

from fem.io import atomic_path

log = logging.getLogger("puzzlebot")


def setup_logging(verbose: bool = False) -> None:
    """Send the package's log records to stderr, so stdout stays machine-readable."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG if verbose else logging.INFO)


# The packages whose arithmetic reaches the numbers: past a snap-through, a solve differs in its last bits
# between machines and library versions, and so lands in another crushed state (docs/docking.md).
SOFTWARE_PACKAGES = ("puzzlebot", "numpy", "scipy", "warp-lang", "qdldl", "ipctk", "triangle", "shapely", "mujoco")


def software_record(extra_packages: tuple[str, ...] = ()) -> dict:
    """What made a result file: Python, the platform and CPU, the versions of `SOFTWARE_PACKAGES` and of
    `extra_packages` (None for one not installed), the BLAS libraries loaded with the kernels each picked
    for this CPU, and the SIMD code numpy picked for its ufuncs.

    A result past a snap is one machine's draw, and what told the machines apart was OpenBLAS' choice of
    kernels: the uniform lower design at 0.5 A gave 16.812 with its Haswell or Zen kernels and 16.715 with
    its SkylakeX ones, on one machine (`OPENBLAS_CORETYPE` sets the choice), until the element gradients
    were computed without LAPACK; then the geometry's BLAS products and numpy's per-CPU arccos, arctan2
    and tan still moved it, until `models.portable` (docs/docking.md). The docking model no longer
    depends on either choice; a file that holds such a number still says whose it is."""
    from importlib.metadata import PackageNotFoundError, version

    from threadpoolctl import threadpool_info

    def installed(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    return {"python": platform.python_version(), "platform": platform.platform(), "cpu": _cpu_model(),
            "cpu_count": os.cpu_count(),
            "packages": {name: installed(name) for name in (*SOFTWARE_PACKAGES, *extra_packages)},
            "blas": [{"library": Path(lib["filepath"]).name, "api": lib["internal_api"], "version": lib["version"],
                      "kernels": lib.get("architecture"), "threads": lib["num_threads"]}
                     for lib in threadpool_info() if lib["user_api"] == "blas"],
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"), "numpy_simd": numpy_simd(),
            "npy_disable_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES")}


def numpy_simd() -> list[str]:
    """The targets of numpy's per-CPU SIMD code that this CPU runs and the environment left enabled."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


def _cpu_model() -> str:
    """The CPU's model name where the OS tells it (Linux' /proc/cpuinfo), else platform's processor string."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars and arrays, paths and dataclasses to JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "iub" or (obj.dtype.kind == "f" and np.isfinite(obj).all()):
            return obj.tolist()
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kw) -> str:
    return json.dumps(to_jsonable(obj), allow_nan=False, **kw)


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    """Write `obj` as JSON to `path` atomically (`write_text_atomic`)."""
    return write_text_atomic(path, dumps(obj, indent=1))


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write `text` to `path` through a temporary file and a rename.

    A reader never sees a half-written file, and a killed writer leaves the
    previous version in place.
    """
    with atomic_path(path) as tmp, open(tmp, "x", newline="") as fh:
        fh.write(text)
    return Path(path)
