"""Module topology (MT) curves: the edge curve sketched on one edge of the base solid.

Coordinates are those of the edge's sketch frame (NOTES.md section 1): origin
at the edge midpoint, `x` along the edge with the solid's vertices at
`x = -a/2` and `x = +a/2`, `y` in the sketch plane pointing toward the module's
own face centre. The module lies on the `+y` side of its curve; a region the
curve encloses on the `-y` side is a male tab of this module, one on the `+y`
side a female slot (the neighbour's male tab).

A curve is sampled as a polyline from `(-a/2, 0)` to `(a/2, 0)`. The
neighbour sees the same edge in the frame `(x, y) -> (-x, -y)`, so two
neighbours share one boundary exactly when the curve is odd; the samples are
placed symmetrically so that oddness also holds sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models import portable as pf
from models.errors import ParameterError, check_range

CONSTRUCTIONS = ("consistent", "printed")
MIN_DS_FRACTION = 1e-5  # the smallest sample spacing `ds`, as a fraction of the edge (caps the sample count)


def _is_int(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


@dataclass(frozen=True)
class LockSite:
    """One docking position on an edge: the tab between half-locks `k` and `k + 1`.

    Indices refer to the curve's sampled polyline; the tab's outline is the
    polyline from `neck[0]` to `neck[1]` (through both bottom corners), closed
    by the neck line.
    """

    k: int
    """Position along the edge, 1 .. 2n, from the vertex at x = -a/2."""
    owner: str
    """'self' if the tab belongs to the module that sketches the curve (it is
    that module's male tab and the neighbour's female slot), 'neighbour' otherwise."""
    neck: tuple[int, int]
    """Polyline indices of the neck corners (the narrow side, where the tab joins its module)."""
    bottom: tuple[int, int]
    """Polyline indices of the bottom corners (the tab's wide free end)."""
    row: str
    """'outer' (next to a vertex) or 'inner'."""
    side: str
    """'upper' (x_r > 0) or 'lower' (x_r < 0): an upper male docks into a lower female."""


def _subdivide(vertices: list[np.ndarray], ds: float) -> tuple[np.ndarray, list[int]]:
    """Straight segments between consecutive vertices, each cut into pieces of at most `ds`.

    Returns the points and the index of every input vertex in them.
    """
    pts = [vertices[0]]
    index = [0]
    for p, q in zip(vertices[:-1], vertices[1:]):
        m = max(1, math.ceil(pf.norm(q - p) / ds - 1e-12))
        t = np.arange(1, m + 1) / m
        pts.extend(p + t[:, None] * (q - p))
        index.append(len(pts) - 1)
    return np.array(pts), index


@dataclass(frozen=True)
class SinusoidalCurve:
    """The earlier MT family `y = (A a / 2) sin(2 pi x / a)` (no interlocks)."""

    edge: float
    """Edge length a of the base solid (mm)."""
    A: float = 0.3
    """Relative amplitude, in [0, 1]."""
    samples: int = 201
    """Number of polyline samples along the edge (odd, so that x = 0 is one)."""

    def __post_init__(self):
        check_range("edge", self.edge, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("A", self.A, 0.0, 1.0)
        if not _is_int(self.samples) or self.samples < 3 or self.samples % 2 == 0:
            raise ParameterError("samples", self.samples, "odd integers >= 3")

    @property
    def odd(self) -> bool:
        return True

    def polyline(self) -> np.ndarray:
        a = self.edge
        x = a / 2 * np.linspace(-1.0, 1.0, self.samples)
        return np.column_stack([x, self.A * a / 2 * np.sin(2 * np.pi * x / a)])

    def sites(self) -> tuple[LockSite, ...]:
        return ()


@dataclass(frozen=True)
class JigsawCurve:
    """The jigsaw MT curve of Eq. 1-3 and Table I, with the NOTES.md corrections.

    Quarter sine waves `-(A a/2) sin(4 pi x/a)` run from each vertex to the
    chord ends `(-+3a/8, -+A a/2)`; along the chord (angle `phi = atan2(A/2, 3/8)`)
    lies the docking function: `2n + 1` half-locks of length `l_s = l/(2n+1)`,
    `l = a sqrt((A - C)^2 + 9/16)`, heights `+-c` with `c = C a / 2`, joined to the
    sine pieces by straight segments. Consecutive half-locks form `2n` tabs,
    alternately this module's and the neighbour's.
    """

    edge: float
    """Edge length a of the base solid (mm)."""
    A: float = 0.3
    """Relative amplitude of the sine end pieces, in [0, 1]."""
    C: float = 0.14
    """Lock height as a fraction of a/2 on each side of the chord, in (0, 1]."""
    theta: float = 70.0
    """Inclination of the lock's slanted sides (degrees), in (0, 90)."""
    n: int = 2
    """Tabs per module per edge (2n docking positions on an edge), >= 1."""
    construction: str = "consistent"
    """'consistent': slants centred on their half-lock, slant angle exactly theta
    and the curve exactly odd (NOTES.md section 2). 'printed': Eq. 3 as printed,
    `x2 = x1 + l_s/2 + c cot(theta)`, `x3 = x2 - c cot(theta)`; slant angle
    atan(2 tan theta) and not odd, kept for comparison."""
    ds: float = 0.0
    """Largest sample spacing along straight pieces (mm); 0 means a/400, else at least 1e-5 a."""
    sine_samples: int = 41
    """Samples on each quarter-sine end piece."""

    def __post_init__(self):
        check_range("edge", self.edge, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("A", self.A, 0.0, 1.0)
        check_range("C", self.C, 0.0, 1.0, lo_open=True)
        check_range("theta", self.theta, 0.0, 90.0, lo_open=True, hi_open=True)
        if not _is_int(self.n) or self.n < 1:
            raise ParameterError("n", self.n, "integers >= 1")
        if self.construction not in CONSTRUCTIONS:
            raise ParameterError("construction", self.construction, " or ".join(CONSTRUCTIONS))
        ds_min = MIN_DS_FRACTION * self.edge
        if not (self.ds == 0.0 or ds_min <= self.ds < math.inf):
            raise ParameterError("ds", self.ds, f"0 (meaning a/400) or [{ds_min:.6g}, inf) mm, "
                                 f"i.e. at least {MIN_DS_FRACTION:g} a for a = {self.edge:g} mm")
        if not _is_int(self.sine_samples) or self.sine_samples < 2:
            raise ParameterError("sine_samples", self.sine_samples, "integers >= 2")
        if self.neck_width <= 0.0:
            # A positive neck needs 2c cot(theta) < l_s, i.e. theta above this angle.
            theta_min = math.degrees(math.atan2(self._slant_run_coeff * self.lock_height, self.half_lock_length))
            raise ParameterError(
                "theta", self.theta, f"({theta_min:.3f}, 90) degrees for C = {self.C}, n = {self.n}",
                why=f"the lock is too wide for its half-lock: neck width "
                    f"{self.neck_width:.4g} mm <= 0 (half-lock length {self.half_lock_length:.4g} mm); "
                    "raise theta or n, or lower C")

    # Derived lengths (mm) -------------------------------------------------
    @property
    def phi(self) -> float:
        """Angle of the chord between the sine pieces' inner ends (rad)."""
        return math.atan2(self.A / 2, 3 / 8)

    @property
    def lock_length(self) -> float:
        """l = a sqrt((A - C)^2 + 9/16), the length of the docking function's domain."""
        return self.edge * math.sqrt((self.A - self.C) ** 2 + 9 / 16)

    @property
    def half_lock_length(self) -> float:
        """l_s = l / (2n + 1)."""
        return self.lock_length / (2 * self.n + 1)

    @property
    def lock_height(self) -> float:
        """c = C a / 2, the lock's height on each side of the chord."""
        return self.C * self.edge / 2

    @property
    def _slant_run_coeff(self) -> float:
        # Horizontal run of a slant is coeff * c * cot(theta).
        return 2.0 if self.construction == "consistent" else 1.0

    @property
    def slant_run(self) -> float:
        """Horizontal extent of a slanted side along the chord (mm)."""
        return self._slant_run_coeff * self.lock_height / math.tan(math.radians(self.theta))

    @property
    def neck_width(self) -> float:
        """Narrowest width of a tab, along the chord (mm)."""
        return self.half_lock_length - self.slant_run

    @property
    def bottom_width(self) -> float:
        """Widest width of a tab, along the chord (mm)."""
        return self.half_lock_length + self.slant_run

    @property
    def slant_angle(self) -> float:
        """Angle of the slanted sides to the chord (degrees)."""
        return math.degrees(math.atan2(2 * self.lock_height, self.slant_run))

    @property
    def odd(self) -> bool:
        return self.construction == "consistent"

    # Geometry -------------------------------------------------------------
    def lock_points(self) -> np.ndarray:
        """Critical points of the 2n + 1 half-locks in the chord frame (x_r, y_r), (4(2n+1), 2)."""
        l, ls, c = self.lock_length, self.half_lock_length, self.lock_height
        cot = 1.0 / math.tan(math.radians(self.theta))
        pts = []
        for i in range(1, 2 * self.n + 2):
            x1 = -l / 2 + ls * (i - 1)
            x4 = -l / 2 + ls * i
            if self.construction == "consistent":
                xc = (x1 + x4) / 2
                x2, x3 = xc + c * cot, xc - c * cot
            else:
                x2 = x1 + ls / 2 + c * cot
                x3 = x2 - c * cot
            sign = 1.0 if i % 2 else -1.0  # Table I: odd half-locks +c, +c, -c, -c
            pts += [(x1, sign * c), (x2, sign * c), (x3, -sign * c), (x4, -sign * c)]
        return np.array(pts)

    def _vertices(self) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        a, A = self.edge, self.A
        x_left = np.linspace(-a / 2, -3 * a / 8, self.sine_samples)
        left = np.column_stack([x_left, -A * a / 2 * np.sin(4 * np.pi * x_left / a)])
        right = -left[::-1]
        cphi, sphi = math.cos(self.phi), math.sin(self.phi)
        rot = np.array([[cphi, -sphi], [sphi, cphi]])
        lock = pf.transform(self.lock_points(), rot)
        # Consecutive half-locks share an end point (p4_i = p1_{i+1}): keep one.
        keep = [0] + [j for j in range(1, len(lock)) if j % 4 != 0]
        return left, right, [lock[j] for j in keep]

    def _sampled(self) -> tuple[np.ndarray, list[int]]:
        left, right, lock = self._vertices()
        ds = self.ds or self.edge / 400
        # Straight part: sine end -> lock polyline -> sine start, cut at ds.
        middle, index = _subdivide([left[-1], *lock, right[0]], ds)
        pts = np.vstack([left[:-1], middle, right[1:]])
        offset = len(left) - 1
        return pts, [offset + j for j in index[1:-1]]

    def polyline(self) -> np.ndarray:
        """The sampled curve from (-a/2, 0) to (a/2, 0), shape (N, 2), in mm."""
        return self._sampled()[0]

    def sites(self) -> tuple[LockSite, ...]:
        """The 2n docking positions on the edge, from x = -a/2 to x = +a/2."""
        _, idx = self._sampled()
        # idx lists the kept lock vertices: p1_1, p2_1, p3_1, p4_1, p2_2, p3_2, p4_2, ...
        p2 = [idx[1 + 3 * (i - 1)] for i in range(1, 2 * self.n + 2)]
        p3 = [idx[2 + 3 * (i - 1)] for i in range(1, 2 * self.n + 2)]
        sites = []
        for k in range(1, 2 * self.n + 1):
            # Tab between half-lock k and k + 1: neck at slant tops, bottom at slant feet.
            x_r = -self.lock_length / 2 + k * self.half_lock_length
            sites.append(LockSite(
                k=k,
                owner="self" if k % 2 else "neighbour",
                neck=(p2[k - 1], p3[k]),
                bottom=(p3[k - 1], p2[k]),
                row="outer" if k in (1, 2 * self.n) else "inner",
                side="upper" if x_r > 0 else "lower",
            ))
        return tuple(sites)


def make_curve(family: str, edge: float, **params) -> SinusoidalCurve | JigsawCurve:
    """The MT curve of the named family ('jigsaw' or 'sinusoidal') on an edge of length `edge` (mm)."""
    families = {"jigsaw": JigsawCurve, "sinusoidal": SinusoidalCurve}
    if family not in families:
        raise ParameterError("curve", family, " or ".join(families))
    cls = families[family]
    allowed = set(cls.__dataclass_fields__) - {"edge"}
    unknown = set(params) - allowed
    if unknown:
        raise ParameterError("curve parameters", sorted(unknown), f"names among {sorted(allowed)} for '{family}'")
    return cls(edge=edge, **params)
