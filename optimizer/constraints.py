"""The constraint system of Eq. 5: groups of variables with a fixed sum and common bounds.

The paper's design has two groups: the 3 row heights sum to `H = 15 mm` and the
5 column widths sum to `L = 25 mm`; every height lies in `[h_l, h_u]`, every
width in `[w_l, w_u]`. Lengths are in mm throughout the package.

Eq. 5 writes the bounds as equalities with slack variables,
`X = [x, s_u, s_l]` with `x + s_u = upper` and `x - s_l = lower`, so that the
feasible set is `{A X = b, X >= 0}`. Its minimum-norm solution `X0 = A^+ b` is
the uniform design (every variable at `total / size`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

# Equalities hold to this absolute tolerance (mm) after any arithmetic; bounds
# hold exactly (no tolerance), because every routine here clips to them.
TOLERANCE = 1e-9


@dataclass(frozen=True)
class SumGroup:
    """`size` variables with `sum = total` and `lower <= each <= upper`."""

    name: str
    size: int
    total: float
    """Sum of the group's variables (mm)."""
    lower: float
    """Common lower bound (mm)."""
    upper: float
    """Common upper bound (mm)."""

    def __post_init__(self):
        for field in ("total", "lower", "upper"):
            object.__setattr__(self, field, float(getattr(self, field)))
            if not np.isfinite(getattr(self, field)):
                raise ValueError(f"group {self.name!r}: {field} = {getattr(self, field)} is outside the valid "
                                 "range: a finite number of mm (an infinite bound has no r_max)")
        if self.size < 2:
            raise ValueError(f"group {self.name!r}: size = {self.size} is outside the valid range [2, inf) "
                             "(a single variable with a fixed sum is not a design variable)")
        if not self.lower >= 0:
            raise ValueError(f"group {self.name!r}: lower = {self.lower} is outside the valid range [0, inf) "
                             "(Eq. 5 requires X >= 0)")
        mean = self.total / self.size
        # A bound typed as total / size (w_lower = 23.9 / 5 written 4.78) can miss the
        # quotient by a rounding; within the tolerance it is that quotient, a pinned group.
        for field in ("lower", "upper"):
            if abs(getattr(self, field) - mean) <= TOLERANCE:
                object.__setattr__(self, field, mean)
        if not self.lower <= mean:
            raise ValueError(f"group {self.name!r}: lower = {self.lower} is outside the valid range "
                             f"[0, total / size] = [0, {mean}]: infeasible bounds, "
                             f"size * lower = {self.size * self.lower} > total = {self.total}")
        if not self.upper >= mean:
            raise ValueError(f"group {self.name!r}: upper = {self.upper} is outside the valid range "
                             f"[total / size, inf) = [{mean}, inf): infeasible bounds, "
                             f"size * upper = {self.size * self.upper} < total = {self.total}")

    def repair(self, x: np.ndarray) -> np.ndarray:
        """This group's part of `Constraints.repair`."""
        return _repair_group(np.asarray(x, dtype=float), self)


@dataclass(frozen=True)
class Constraints:
    """Several `SumGroup`s; the design vector is their variables concatenated in order."""

    groups: tuple[SumGroup, ...]

    def __post_init__(self):
        if not self.groups:
            raise ValueError("groups = () is empty; the valid range is at least one group")
        names = [g.name for g in self.groups]
        if len(set(names)) != len(names):
            raise ValueError(f"group names = {names} must be unique")

    @property
    def size(self) -> int:
        """Number of design variables."""
        return sum(g.size for g in self.groups)

    @property
    def slices(self) -> tuple[slice, ...]:
        """Where each group's variables sit in the design vector."""
        out, start = [], 0
        for g in self.groups:
            out.append(slice(start, start + g.size))
            start += g.size
        return tuple(out)

    @property
    def lower(self) -> np.ndarray:
        return np.concatenate([np.full(g.size, g.lower) for g in self.groups])

    @property
    def upper(self) -> np.ndarray:
        return np.concatenate([np.full(g.size, g.upper) for g in self.groups])

    @property
    def equality_matrix(self) -> np.ndarray:
        """`E` with `E x = totals`: one row of ones per group."""
        E = np.zeros((len(self.groups), self.size))
        for k, s in enumerate(self.slices):
            E[k, s] = 1.0
        return E

    @property
    def totals(self) -> np.ndarray:
        return np.array([g.total for g in self.groups])

    def system(self) -> tuple[np.ndarray, np.ndarray]:
        """`(A, b)` of Eq. 5 over `X = [x, s_u, s_l]`.

        Rows: one sum per group, then `x + s_u = upper`, then `x - s_l = lower`.
        For the paper's groups, 18 equations in 24 unknowns.
        """
        n, m = self.size, len(self.groups)
        eye = np.eye(n)
        zeros = np.zeros((n, n))
        A = np.block([
            [self.equality_matrix, np.zeros((m, 2 * n))],
            [eye, eye, zeros],
            [eye, zeros, -eye],
        ])
        b = np.concatenate([self.totals, self.upper, self.lower])
        return A, b

    def x0(self) -> np.ndarray:
        """Design variables of `X0 = A^+ b`: every variable at its group's `total / size`.

        In closed form, not through `pinv`: the minimum-norm problem is the same for every variable
        of a group, so its solution is uniform, and `pinv`'s last bits depend on the BLAS kernels
        the CPU gets (a log written on one machine then failed to resume on another, and a pinned
        group missed its bounds by 1e-15). Every candidate descends from X0.
        """
        return np.concatenate([np.full(g.size, g.total / g.size) for g in self.groups])

    def slack(self, x: np.ndarray) -> np.ndarray:
        """The full `X = [x, s_u, s_l]` of Eq. 5 for a design `x`."""
        return np.concatenate([x, self.upper - x, x - self.lower])

    def r_max(self, squared: bool = False) -> float:
        """Exact `max ||x - x0||` over the feasible set (design variables only).

        A convex function is maximal at a vertex. Per group, the farthest vertex
        from the uniform point puts as many variables as possible at the upper
        bound, one at the remainder and the rest at the lower bound; the groups
        are independent, so their squared distances add. `squared=True` returns
        the squared distance that Algorithm 1 line 4 prints.
        """
        total = 0.0
        for g in self.groups:
            total += float(np.sum((_farthest_vertex(g) - g.total / g.size) ** 2))
        return total if squared else float(np.sqrt(total))

    def contains(self, x: np.ndarray, tol: float = TOLERANCE) -> bool:
        """Bounds hold exactly and every sum within `tol`."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.size,):
            return False
        if np.any(x < self.lower) or np.any(x > self.upper):
            return False
        return bool(np.all(np.abs(self.equality_matrix @ x - self.totals) <= tol))

    def repair(self, x: np.ndarray) -> np.ndarray:
        """Clip `x` to the bounds and put the sums back to `total` (for round-off).

        Meant for points that are feasible up to round-off: each group's
        residual goes to the variables with the most room, so the bounds hold
        exactly and the sums to a few ulps.
        """
        x = np.array(x, dtype=float)
        for g, s in zip(self.groups, self.slices):
            x[s] = g.repair(x[s])
        return x

    def project(self, x: np.ndarray) -> np.ndarray:
        """Euclidean projection of any `x` onto the feasible set."""
        x = np.asarray(x, dtype=float)
        out = np.empty_like(x)
        for g, s in zip(self.groups, self.slices):
            out[s] = _repair_group(_project_group(x[s], g), g)
        return out

    def null_basis(self) -> np.ndarray:
        """Orthonormal basis `N` (size x (size - groups)) of the null space of the sums.

        Block diagonal with a Helmert basis per group, so it is the same on
        every machine (an SVD basis could flip signs between LAPACK builds).
        Feasible designs are `x = x0 + N z` with `z` in a polytope.
        """
        cols = []
        for g, s in zip(self.groups, self.slices):
            for k in range(1, g.size):
                v = np.zeros(self.size)
                idx = np.arange(s.start, s.stop)
                v[idx[:k]] = 1.0
                v[idx[k]] = -k
                cols.append(v / np.sqrt(k * (k + 1)))
        return np.stack(cols, axis=1)

    def vertices(self) -> np.ndarray:
        """All vertices of the feasible polytope, by brute-force enumeration.

        Generic: fixes `size - groups` variables at a bound in every way, solves
        the sums for the rest and keeps the feasible, unique solutions. For
        tests and small problems only (combinatorial cost).
        """
        n, m = self.size, len(self.groups)
        E, t = self.equality_matrix, self.totals
        lo, hi = self.lower, self.upper
        found = []
        for free in itertools.combinations(range(n), m):
            fixed = [i for i in range(n) if i not in free]
            Ef = E[:, list(free)]
            if abs(np.linalg.det(Ef)) < 1e-12:
                continue
            for choice in itertools.product((0, 1), repeat=len(fixed)):
                x = np.empty(n)
                x[fixed] = np.where(np.array(choice) == 1, hi[fixed], lo[fixed])
                x[list(free)] = np.linalg.solve(Ef, t - E[:, fixed] @ x[fixed])
                if np.all(x >= lo - TOLERANCE) and np.all(x <= hi + TOLERANCE):
                    found.append(x)
        return np.unique(np.round(np.array(found), 9), axis=0)

    def describe(self) -> dict:
        """JSON-ready description (for run logs)."""
        return {"groups": [dict(name=g.name, size=g.size, total=g.total, lower=g.lower, upper=g.upper)
                           for g in self.groups]}


def paper_constraints(H: float = 15.0, L: float = 25.0, h_lower: float = 3.5, w_lower: float = 3.5,
                      h_upper: float | None = None, w_upper: float | None = None) -> Constraints:
    """The paper's 3 heights (sum `H`) and 5 widths (sum `L`), in mm.

    The paper gives the lower bound (3.5 mm) but not the upper ones; by default
    they are what the sums imply, `total - (size - 1) * lower` (8 and 11 mm).
    """
    if h_upper is None:
        h_upper = H - 2 * h_lower
    if w_upper is None:
        w_upper = L - 4 * w_lower
    return Constraints((SumGroup("h", 3, H, h_lower, h_upper), SumGroup("w", 5, L, w_lower, w_upper)))


def _farthest_vertex(g: SumGroup) -> np.ndarray:
    width = g.upper - g.lower
    if width == 0:
        return np.full(g.size, g.lower)
    k = min(int(np.floor((g.total - g.size * g.lower) / width + TOLERANCE)), g.size)
    x = np.full(g.size, g.lower)
    x[:k] = g.upper
    if k < g.size:
        x[k] = g.total - k * g.upper - (g.size - k - 1) * g.lower
    return x


def _repair_group(x: np.ndarray, g: SumGroup) -> np.ndarray:
    x = np.clip(x, g.lower, g.upper)
    for _ in range(g.size):
        r = g.total - float(np.sum(x))
        if r == 0.0:
            break
        room = (g.upper - x) if r > 0 else (x - g.lower)
        i = int(np.argmax(room))
        if room[i] <= 0.0:
            break
        x[i] = np.clip(x[i] + np.sign(r) * min(abs(r), room[i]), g.lower, g.upper)
    return x


def _project_group(y: np.ndarray, g: SumGroup) -> np.ndarray:
    # x(tau) = clip(y - tau, lower, upper); sum x(tau) falls piecewise linearly
    # in tau between the breakpoints y - upper and y - lower: find the piece.
    def excess(tau):
        return float(np.sum(np.clip(y - tau, g.lower, g.upper))) - g.total

    knots = np.unique(np.concatenate([y - g.upper, y - g.lower]))
    vals = np.array([excess(t) for t in knots])
    if vals[0] <= 0:  # every variable at the upper bound or the sum needs that
        return np.clip(y - knots[0], g.lower, g.upper)
    j = int(np.searchsorted(-vals, 0.0))  # first knot with excess <= 0
    if j == len(knots):
        return np.clip(y - knots[-1], g.lower, g.upper)
    t0, t1, v0, v1 = knots[j - 1], knots[j], vals[j - 1], vals[j]
    tau = t0 + (t1 - t0) * v0 / (v0 - v1)
    return np.clip(y - tau, g.lower, g.upper)
