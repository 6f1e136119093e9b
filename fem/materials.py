"""Hyperelastic materials for the 2D solver, as small immutable objects.

Units: stress-like constants in MPa, D1 in 1/MPa, density in tonne/mm^3
(1 g/cm^3 = 1e-9 t/mm^3). Every law is a reduced polynomial of the deviatoric
invariants with an Abaqus-style volumetric term,

    W = C10 (I1b - 3) + C01 (I2b - 3) + C20 (I1b - 3)^2 + C30 (I1b - 3)^3 + (J - 1)^2 / D1,

where I1b, I2b are the isochoric invariants and J = det of the 3D deformation
gradient. `D1 = 0` means incompressible: only plane stress is meaningful then,
and the thickness stretch is exactly lambda3 = 1 / det(F2D). With `D1 > 0` the
law is compressible, in plane strain (lambda3 = 1) or plane stress (lambda3
solved in each element so that the through-thickness stress vanishes).

Every material maps to the same kernel parameters (`kernel_params`), so the
kernels have one code path per kinematic mode, not one per law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Kinematic modes of the kernels (see `fem.kernels`).
MODE_INCOMPRESSIBLE_PLANE_STRESS = 0
MODE_PLANE_STRAIN = 1
MODE_PLANE_STRESS = 2

DRAGON_SKIN_10_C10 = 0.0778  # MPa, the paper's Table II (its "shear modulus" column is C10)
DRAGON_SKIN_10_DENSITY = 1.07e-9  # t/mm^3 (1.07 g/cm^3)

_PLANES = ("stress", "strain")


class MaterialError(ValueError):
    """Material constants out of their valid range; the message names the constant."""


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise MaterialError(f"{name} = {value} is outside the valid range {rng}")


def _check_plane(plane: str, d1: float) -> None:
    if plane not in _PLANES:
        raise MaterialError(f"plane = {plane!r} is not valid; valid values are {_PLANES}")
    if d1 == 0 and plane == "strain":
        raise MaterialError("plane = 'strain' with D1 = 0 (incompressible) locks with linear triangles; "
                            "valid: plane = 'stress' for D1 = 0, or D1 > 0 for plane strain")


@dataclass(frozen=True)
class _Polynomial:
    def _mode(self) -> int:
        if self.d1 == 0:
            return MODE_INCOMPRESSIBLE_PLANE_STRESS
        return MODE_PLANE_STRAIN if self.plane == "strain" else MODE_PLANE_STRESS

    def kernel_params(self) -> tuple[int, np.ndarray]:
        """(mode, [C10, C01, C20, C30, 1/D1]) for the element kernels."""
        inv_d1 = 0.0 if self.d1 == 0 else 1.0 / self.d1
        return self._mode(), np.array([self._c10, self._c01, self._c20, self._c30, inv_d1], np.float64)

    @property
    def mu(self) -> float:
        """Initial shear modulus, MPa: 2 (C10 + C01)."""
        return 2.0 * (self._c10 + self._c01)

    @property
    def bulk(self) -> float:
        """Initial bulk modulus, MPa (inf when incompressible)."""
        return np.inf if self.d1 == 0 else 2.0 / self.d1

    _c01 = 0.0
    _c20 = 0.0
    _c30 = 0.0


@dataclass(frozen=True)
class NeoHookean(_Polynomial):
    """First-order Neo-Hookean solid, W = C10 (I1b - 3) + (J - 1)^2 / D1.

    c10: MPa, > 0 (shear modulus mu = 2 C10). Default: Dragon Skin 10.
    d1: 1/MPa, >= 0; 0 is incompressible (the default, plane stress only).
    plane: "stress" or "strain".
    density: t/mm^3, >= 0.
    """

    c10: float = DRAGON_SKIN_10_C10
    d1: float = 0.0
    plane: str = "stress"
    density: float = DRAGON_SKIN_10_DENSITY

    def __post_init__(self):
        _check_positive("c10", self.c10)
        _check_positive("d1", self.d1, allow_zero=True)
        _check_positive("density", self.density, allow_zero=True)
        _check_plane(self.plane, self.d1)

    @property
    def _c10(self) -> float:
        return self.c10

    @classmethod
    def from_lame(cls, youngs: float, poisson: float, plane: str = "stress", density: float = 0.0) -> "NeoHookean":
        """The compressible Neo-Hookean with the small-strain moduli E (MPa) and nu, in (-1, 0.5)."""
        _check_positive("youngs", youngs)
        if not (np.isfinite(poisson) and -1.0 < poisson < 0.5):
            raise MaterialError(f"poisson = {poisson} is outside the valid range (-1, 0.5) for a compressible law")
        mu = youngs / (2.0 * (1.0 + poisson))
        bulk = youngs / (3.0 * (1.0 - 2.0 * poisson))
        return cls(c10=mu / 2.0, d1=2.0 / bulk, plane=plane, density=density)


@dataclass(frozen=True)
class MooneyRivlin(_Polynomial):
    """Two-parameter Mooney-Rivlin solid, W = C10 (I1b - 3) + C01 (I2b - 3) + (J - 1)^2 / D1.

    c10, c01: MPa, c10 > 0, c01 >= 0. d1: 1/MPa, >= 0 (0 = incompressible).
    plane: "stress" or "strain". density: t/mm^3.
    """

    c10: float = DRAGON_SKIN_10_C10
    c01: float = 0.0
    d1: float = 0.0
    plane: str = "stress"
    density: float = DRAGON_SKIN_10_DENSITY

    def __post_init__(self):
        _check_positive("c10", self.c10)
        _check_positive("c01", self.c01, allow_zero=True)
        _check_positive("d1", self.d1, allow_zero=True)
        _check_positive("density", self.density, allow_zero=True)
        _check_plane(self.plane, self.d1)

    @property
    def _c10(self) -> float:
        return self.c10

    @property
    def _c01(self) -> float:
        return self.c01


@dataclass(frozen=True)
class Yeoh(_Polynomial):
    """Third-order Yeoh solid, W = sum_i Ci0 (I1b - 3)^i + (J - 1)^2 / D1.

    c10: MPa, > 0; c20: MPa, any sign (fits often give c20 < 0); c30: MPa,
    >= 0 so that the energy grows at large stretch. The initial shear modulus
    is 2 c10. d1: 1/MPa, >= 0.
    plane: "stress" or "strain". density: t/mm^3.
    """

    c10: float = DRAGON_SKIN_10_C10
    c20: float = 0.0
    c30: float = 0.0
    d1: float = 0.0
    plane: str = "stress"
    density: float = DRAGON_SKIN_10_DENSITY

    def __post_init__(self):
        _check_positive("c10", self.c10)
        for name in ("c20", "c30"):
            if not np.isfinite(getattr(self, name)):
                raise MaterialError(f"{name} = {getattr(self, name)} is outside the valid range (-inf, inf)")
        _check_positive("c30", self.c30, allow_zero=True)
        _check_positive("d1", self.d1, allow_zero=True)
        _check_positive("density", self.density, allow_zero=True)
        _check_plane(self.plane, self.d1)

    @property
    def _c10(self) -> float:
        return self.c10

    @property
    def _c20(self) -> float:
        return self.c20

    @property
    def _c30(self) -> float:
        return self.c30


Material = NeoHookean | MooneyRivlin | Yeoh
