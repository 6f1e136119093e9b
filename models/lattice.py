"""The 3 x 5 re-entrant honeycomb array of the docking mechanism (paper section III-A, NOTES.md section 3).

Eight design variables: row heights `h1..h3` (bottom row first, from the
tab's neck toward its tip; they sum to H) and column widths `w1..w5` (left to
right along the edge; they sum to L). Cell (r, c) is a bow-tie in the box of
its row and column: horizontal top and bottom, the two side walls pushed in at
mid-height by `kappa * min(h_r, w_c)`. NOTES.md suggests `kappa * h_r`; that
is the same wherever a cell is at least as wide as it is tall, but it makes a
tall narrow cell's two walls cross (waist `w - 2 kappa h <= t`), which rules
out most of Eq. 5's feasible set (10 of 16 random feasible designs in a first
optimisation run). Bounding the depth by the width keeps every design that
satisfies Eq. 5 buildable. The beams are those centre-lines thickened by
`t / 2` on each side; the lattice is the part of the H x L box they cover.
Coordinates are the box's: x in [0, L], y in [0, H], mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, MultiLineString, Polygon, box
from shapely.ops import unary_union

from models.errors import ParameterError

_SUM_TOL = 1e-9  # relative tolerance of the sum constraints (Eq. 5 equalities)


class DesignError(ParameterError):
    """A design vector that violates a constraint of Eq. 5 or the lattice geometry."""

    def __init__(self, constraint: str, detail: str):
        self.constraint = constraint
        ValueError.__init__(self, f"design violates '{constraint}': {detail}")


@dataclass(frozen=True)
class LatticeSpec:
    """The array's fixed dimensions and the bounds of its design variables (mm)."""

    H: float = 15.0
    """Total height (the sum of the row heights)."""
    L: float = 25.0
    """Total length (the sum of the column widths)."""
    t: float = 0.95
    """Beam thickness as simulated: 0.85 mm designed, 0.95 mm as fabricated (NOTES.md 3)."""
    kappa: float = 0.25
    """Re-entrant depth of a cell's side walls, as a fraction of the smaller of its height and width."""
    h_bounds: tuple[float, float] = (3.5, 8.0)
    """Common bounds [h_l, h_u] of every row height; the upper one is what the sum and the minimum imply."""
    w_bounds: tuple[float, float] = (3.5, 11.0)
    """Common bounds [w_l, w_u] of every column width."""
    rows: int = 3
    cols: int = 5

    def __post_init__(self):
        for name in ("H", "L", "t", "kappa"):
            if not getattr(self, name) > 0:
                raise ParameterError(name, getattr(self, name), "(0, inf)")
        for name, (lo, hi), n, total, what in (("h_bounds", self.h_bounds, self.rows, self.H, "H"),
                                               ("w_bounds", self.w_bounds, self.cols, self.L, "L")):
            if not 0 < lo <= hi:
                raise ParameterError(name, (lo, hi), "0 < lower <= upper")
            if not (n * lo <= total * (1 + _SUM_TOL) and total * (1 - _SUM_TOL) <= n * hi):
                raise ParameterError(name, (lo, hi), f"bounds that {n} variables summing to {what} = {total:g} mm "
                                     f"can meet: lower <= {total / n:g} <= upper")


@dataclass(frozen=True)
class Design:
    """One point of the design space: row heights and column widths, mm."""

    heights: tuple[float, ...]
    widths: tuple[float, ...]

    @classmethod
    def uniform(cls, spec: LatticeSpec = LatticeSpec()) -> "Design":
        """All rows H / rows high and all columns L / cols wide (X0 = A^+ b: 5 mm each by default)."""
        return cls((spec.H / spec.rows,) * spec.rows, (spec.L / spec.cols,) * spec.cols)

    @classmethod
    def parse(cls, text: str) -> "Design":
        """From 'h1,h2,h3:w1,w2,w3,w4,w5' (mm)."""
        try:
            hs, ws = text.split(":")
            return cls(tuple(float(v) for v in hs.split(",")), tuple(float(v) for v in ws.split(",")))
        except ValueError:
            raise ParameterError("design", text, "'h1,h2,h3:w1,w2,w3,w4,w5' in mm") from None

    @classmethod
    def from_vector(cls, x, spec: LatticeSpec = LatticeSpec()) -> "Design":
        """From the optimizer's vector [h1..h_rows, w1..w_cols]."""
        x = np.asarray(x, dtype=float).ravel()
        if len(x) != spec.rows + spec.cols:
            raise ParameterError("design vector length", len(x), f"{spec.rows + spec.cols}")
        return cls(tuple(x[: spec.rows].tolist()), tuple(x[spec.rows:].tolist()))

    @property
    def vector(self) -> np.ndarray:
        return np.array(self.heights + self.widths)

    def __str__(self) -> str:
        return ",".join(f"{h:g}" for h in self.heights) + ":" + ",".join(f"{w:g}" for w in self.widths)


def check_design(design: Design, spec: LatticeSpec = LatticeSpec()) -> None:
    """Raise DesignError naming the first violated constraint: counts, sums, bounds, overlapping beams."""
    h, w = np.array(design.heights), np.array(design.widths)
    if len(h) != spec.rows or len(w) != spec.cols:
        raise DesignError("shape", f"{len(h)} heights and {len(w)} widths given; "
                                   f"need {spec.rows} and {spec.cols}")
    if not (np.isfinite(h).all() and np.isfinite(w).all()):
        raise DesignError("finite", f"heights {h.tolist()}, widths {w.tolist()}")
    for name, v, total in (("heights", h, spec.H), ("widths", w, spec.L)):
        if abs(v.sum() - total) > _SUM_TOL * total:
            raise DesignError(f"sum of {name}", f"{' + '.join(f'{x:g}' for x in v)} = {v.sum():.9g} mm; "
                                                f"must equal {total:g} mm")
    for name, v, (lo, hi) in (("heights", h, spec.h_bounds), ("widths", w, spec.w_bounds)):
        bad = np.flatnonzero((v < lo) | (v > hi))
        if len(bad):
            i = int(bad[0])
            raise DesignError(f"bounds of {name}", f"{name[0]}{i + 1} = {v[i]:g} mm is outside [{lo:g}, {hi:g}] mm")
    # A cell's two re-entrant walls meet if its waist is not wider than a beam,
    # and neighbouring cells' walls meet if the gap between them is not.
    depth = reentrant_depth(design, spec)
    waist = w[None, :] - 2 * depth
    r, c = np.unravel_index(np.argmin(waist), waist.shape)
    if waist[r, c] <= spec.t:
        raise DesignError("overlapping beams",
                          f"cell (row {r + 1}, column {c + 1}): waist w{c + 1} - 2 kappa min(h{r + 1}, w{c + 1}) = "
                          f"{w[c]:g} - 2*{depth[r, c]:g} = {waist[r, c]:.3g} mm; must exceed t = {spec.t:g} mm")
    gap = depth[:, :-1] + depth[:, 1:]
    if gap.size and gap.min() <= spec.t:
        r, c = np.unravel_index(np.argmin(gap), gap.shape)
        raise DesignError("overlapping beams", f"between columns {c + 1} and {c + 2} of row {r + 1}: the gap "
                                               f"{gap[r, c]:.3g} mm must exceed t = {spec.t:g} mm")


def reentrant_depth(design: Design, spec: LatticeSpec = LatticeSpec()) -> np.ndarray:
    """How far each cell's side walls are pushed in at mid-height, (rows, cols), mm."""
    return spec.kappa * np.minimum(np.array(design.heights)[:, None], np.array(design.widths)[None, :])


def row_edges(design: Design) -> np.ndarray:
    """y of the row boundaries, bottom to top: (rows + 1,), mm."""
    return np.concatenate([[0.0], np.cumsum(design.heights)])


def column_edges(design: Design) -> np.ndarray:
    """x of the column boundaries, left to right: (cols + 1,), mm."""
    return np.concatenate([[0.0], np.cumsum(design.widths)])


def centrelines(design: Design, spec: LatticeSpec = LatticeSpec()) -> MultiLineString:
    """The beams' centre-lines: every cell's bow-tie outline."""
    ys, xs = row_edges(design), column_edges(design)
    depth = reentrant_depth(design, spec)
    lines = []
    for r in range(spec.rows):
        y0, y1 = ys[r], ys[r + 1]
        ym = (y0 + y1) / 2
        for c in range(spec.cols):
            x0, x1, d = xs[c], xs[c + 1], depth[r, c]
            lines.append(LineString([(x0, y0), (x1, y0), (x1 - d, ym), (x1, y1), (x0, y1), (x0 + d, ym), (x0, y0)]))
    return MultiLineString(lines)


def lattice_region(design: Design, spec: LatticeSpec = LatticeSpec(), check: bool = True) -> Polygon:
    """The lattice material: the beams (centre-lines +- t/2) clipped to the H x L box."""
    if check:
        check_design(design, spec)
    beams = unary_union(centrelines(design, spec)).buffer(spec.t / 2, join_style="mitre", mitre_limit=3.0)
    return beams.intersection(box(0.0, 0.0, spec.L, spec.H))


def cell_holes(design: Design, spec: LatticeSpec = LatticeSpec()) -> list[Polygon]:
    """The voids of the box, one polygon each (cells, the diamonds between columns, the edge wedges)."""
    voids = box(0.0, 0.0, spec.L, spec.H).difference(lattice_region(design, spec))
    return list(getattr(voids, "geoms", [voids]))
