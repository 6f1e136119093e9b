"""Array arithmetic that rounds the same on every CPU: the geometry's products and angles.

Past a snap-through the docking solve lands in whichever crushed state its last bits lead it to
(docs/docking.md), so the geometry that feeds it must not depend on the CPU that computed it. Two parts of
numpy do:

- `@`, `np.dot` and the norm of a whole vector call BLAS for float64, and OpenBLAS picks its kernels per CPU
  (`OPENBLAS_CORETYPE` overrides the pick): they sum in different orders, with or without FMA.
- `np.arccos`, `np.arctan2`, `np.tan`, `np.exp`, `np.log` and `np.power` run SIMD code that numpy picks per
  CPU: on an AVX-512 machine its own (SVML) routines, elsewhere the C library's, which differ in the last
  bit (`NPY_DISABLE_CPU_FEATURES` overrides the pick).

Elementwise products and quotients, sums along an axis, `np.sqrt`, `np.sin` and `np.cos` round the same
whatever numpy and OpenBLAS pick. So the functions here are built from those, and the angles come from the
C library through `math`. The arrays they see are small (a tab's outline, a solid's vertices).
"""

from __future__ import annotations

import math

import numpy as np


def dot(a, b) -> np.ndarray:
    """Inner products along the last axis (broadcasting): `a @ b` for a vector `b`, without BLAS."""
    return np.sum(np.multiply(a, b), axis=-1)


def norm(a) -> np.ndarray:
    """Euclidean norms along the last axis: `np.linalg.norm(a, axis=-1)`, a float for one vector."""
    n = np.sqrt(dot(a, a))
    return float(n) if np.ndim(n) == 0 else n


def unit(a) -> np.ndarray:
    """`a` scaled to unit length along the last axis."""
    a = np.asarray(a, dtype=float)
    return a / np.sqrt(dot(a, a))[..., None]


def transform(points, matrix) -> np.ndarray:
    """Each row of `points` (N, d) times `matrix.T` (matrix (m, d)): `points @ matrix.T`, without BLAS."""
    points, matrix = np.asarray(points, dtype=float), np.asarray(matrix, dtype=float)
    return np.sum(points[..., None, :] * matrix, axis=-1)


def _libm(function, arguments: int = 1):
    elementwise = np.frompyfunc(function, arguments, 1)

    def apply(*x) -> np.ndarray:
        out = np.asarray(elementwise(*(np.asarray(a, dtype=float) for a in x)), dtype=float)
        return out[()] if out.ndim == 0 else out

    apply.__name__ = function.__name__
    apply.__doc__ = f"`math.{function.__name__}` of each element (numpy's own picks its code per CPU)."
    return apply


arccos = _libm(math.acos)
tan = _libm(math.tan)
arctan2 = _libm(math.atan2, 2)
