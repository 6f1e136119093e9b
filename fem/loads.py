"""Loads and constraints, and their reduction to the solver's unknowns.

Units: N, mm, MPa. Every load is scaled by its ramp, a function of the
pseudo-time t in [0, 1] of the load ramp: "linear" (t), "smooth" (the smooth
step t^3 (10 - 15 t + 6 t^2), zero slope at both ends), "constant" (1), or a
`Path` through several levels (a loading and unloading history).

Rigid patches move as rigid bodies with their rotation held fixed (the
paper's rigid shells that carry the SMA wires), so a patch has two unknowns,
its translation. The map from the unknowns q to the node displacements is

    u = P q + u_p(t),

with P a 0/1 prolongation matrix in which each node DOF has at most one
entry (a free DOF its own unknown, a patch DOF its patch's unknown, a
constrained DOF none) and u_p the prescribed displacements.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from fem.mesh import Mesh

RAMPS = ("linear", "smooth", "constant")


class LoadError(ValueError):
    """A load or constraint that does not fit the mesh; the message names it."""


def smooth_step(t):
    """The smooth step xi^3 (10 - 15 xi + 6 xi^2) of Abaqus' SMOOTH STEP amplitude, for xi in [0, 1]."""
    xi = np.clip(t, 0.0, 1.0)
    return xi**3 * (10.0 - 15.0 * xi + 6.0 * xi**2)


@dataclass(frozen=True)
class Path:
    """A load history through `levels` (scales of the load), from 0 at t = 0 to each level in turn.

    The pseudo-time is shared equally: the k-th level (k = 1..n) is reached at t = k / n by a smooth
    step from the level before, so a path (0.5, 1.0, 0.5) loads to half, to full, and unloads to half.
    """

    levels: tuple[float, ...]

    def __post_init__(self):
        levels = tuple(float(v) for v in np.atleast_1d(self.levels))
        if not levels or not all(np.isfinite(levels)):
            raise LoadError(f"Path.levels = {self.levels!r}; expected one or more finite numbers")
        object.__setattr__(self, "levels", levels)

    def times(self) -> np.ndarray:
        """(n,) pseudo-times at which each level is reached."""
        return np.arange(1, len(self.levels) + 1) / len(self.levels)

    def __call__(self, t: float) -> float:
        n = len(self.levels)
        s = float(np.clip(t, 0.0, 1.0)) * n
        k = min(int(s), n - 1)
        a = self.levels[k - 1] if k else 0.0
        return a + (self.levels[k] - a) * float(smooth_step(s - k))


def ramp_value(ramp: "str | Path", t: float) -> float:
    """Scale of a load with the named ramp (or a `Path`) at pseudo-time t."""
    if isinstance(ramp, Path):
        return ramp(t)
    if ramp == "linear":
        return float(t)
    if ramp == "smooth":
        return float(smooth_step(t))
    return 1.0


def _nodes(name: str, nodes, n_nodes: int) -> np.ndarray:
    idx = np.atleast_1d(np.asarray(nodes))
    if idx.size == 0:
        raise LoadError(f"{name}.nodes is empty; give at least one node index in [0, {n_nodes - 1}]")
    if not np.issubdtype(idx.dtype, np.integer):
        raise LoadError(f"{name}.nodes has dtype {idx.dtype}; expected integer node indices")
    bad = idx[(idx < 0) | (idx >= n_nodes)]
    if bad.size:
        raise LoadError(f"{name}.nodes holds node {int(bad[0])}, which does not exist; "
                        f"valid range is [0, {n_nodes - 1}]")
    return np.unique(idx).astype(np.int64)


def _vector(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise LoadError(f"{name} = {value!r}; expected two finite numbers (x, y)")
    return v


def _ramp(name: str, ramp) -> None:
    if not isinstance(ramp, Path) and ramp not in RAMPS:
        raise LoadError(f"{name}.ramp = {ramp!r}; valid values are {RAMPS}")


@dataclass(frozen=True)
class Fixed:
    """Nodes held in place. nodes: indices; components: subset of (0, 1) for x, y."""

    nodes: np.ndarray
    components: tuple[int, ...] = (0, 1)


@dataclass(frozen=True)
class Displacement:
    """Prescribed displacement, mm, of nodes (reaching `value` at t = 1 through `ramp`).

    components: which of (x, y) are prescribed; the others stay free.
    """

    nodes: np.ndarray
    value: tuple[float, float]
    components: tuple[int, ...] = (0, 1)
    ramp: str = "linear"


@dataclass(frozen=True)
class NodalForce:
    """Dead force, N, on each of `nodes` (at t = 1)."""

    nodes: np.ndarray
    force: tuple[float, float]
    ramp: str = "linear"


@dataclass(frozen=True)
class EdgeTraction:
    """Dead traction, MPa (N per mm^2 of the undeformed edge area: length x thickness), at t = 1.

    nodes: the boundary edges with both ends among these nodes carry the traction, as the consistent nodal
    load of each element side (quadratic sides: L/6, 2L/3, L/6), so a uniform traction gives a uniform
    stress on either element.
    """

    nodes: np.ndarray
    traction: tuple[float, float]
    ramp: str = "linear"


@dataclass(frozen=True)
class BodyForce:
    """Force per undeformed volume, N/mm^3, at t = 1. For gravity use `Gravity`.

    Its consistent nodal load (`Mesh.consistent_shares`: on quadratic elements nothing to the corners
    and a third of the element's volume to each mid node), so that a field quadratic in x and y is
    reproduced exactly (a plate hanging under its own weight, tests/fem/test_closed_forms.py)."""

    force: tuple[float, float]
    ramp: str = "constant"


@dataclass(frozen=True)
class Gravity:
    """Gravitational acceleration, mm/s^2, acting on each material's density (default -9810 in y), as the
    consistent load of the elements' masses (as `BodyForce`; the inertia of a dynamic solve stays lumped)."""

    acceleration: tuple[float, float] = (0.0, -9810.0)
    ramp: str = "constant"


@dataclass(frozen=True)
class RigidPatch:
    """Nodes that move as one rigid body with rotation held fixed (two unknowns: the translation)."""

    nodes: np.ndarray


@dataclass(frozen=True)
class SMAWire:
    """A constant-tension wire, N, between the centroids of two rigid patches, pulling them together.

    A patch on the boundary (every node on it) has the centroid of its boundary line, any other the
    mean of its nodes.

    Its potential is force x current length, so the force acts along the wire;
    both ends become rigid patches. The default ramp is the smooth step.
    """

    patch_a: np.ndarray
    patch_b: np.ndarray
    force: float
    ramp: str = "smooth"


Load = Fixed | Displacement | NodalForce | EdgeTraction | BodyForce | Gravity | RigidPatch | SMAWire


@dataclass(frozen=True, eq=False)
class Reduction:
    """The unknowns of a constrained problem: u = P q + u_p(t).

    dof_map: (2n,) unknown of each node DOF, -1 where constrained.
    n_unknowns: number of unknowns q.
    prolongation: P, (2n, n_unknowns) CSR.
    prescribed: (2n,) prescribed displacement at t = 1 per ramp, keyed by ramp name.
    """

    dof_map: np.ndarray
    n_unknowns: int
    prolongation: sp.csr_matrix
    prescribed: dict

    def displacement(self, q: np.ndarray, t: float) -> np.ndarray:
        """Node displacements (n, 2) from unknowns q at pseudo-time t."""
        u = self.prescribed_at(t)
        free = self.dof_map >= 0
        u[free] += q[self.dof_map[free]]
        return u.reshape(-1, 2)

    def prescribed_at(self, t: float) -> np.ndarray:
        """The (2n,) prescribed displacement at pseudo-time t."""
        u = np.zeros(len(self.dof_map))
        for ramp, value in self.prescribed.items():
            u += ramp_value(ramp, t) * value
        return u

    def restrict(self, vec: np.ndarray) -> np.ndarray:
        """P^T v for a full DOF vector (or an (n, 2) array)."""
        v = np.asarray(vec).ravel()
        free = self.dof_map >= 0
        return np.bincount(self.dof_map[free], weights=v[free], minlength=self.n_unknowns)


@dataclass(frozen=True, eq=False)
class LoadSet:
    """Loads and constraints checked against a mesh and reduced to unknowns.

    reduction: the map from unknowns to displacements.
    forces: ramp name -> (2n,) dead nodal force at t = 1, N.
    wires: (representative node a, representative node b, force N, ramp, centroid offset b - a at rest).
    """

    reduction: Reduction
    forces: dict
    wires: tuple

    def external_force(self, t: float) -> np.ndarray:
        """(2n,) dead nodal force at pseudo-time t, N."""
        f = np.zeros(len(self.reduction.dof_map))
        for ramp, value in self.forces.items():
            f += ramp_value(ramp, t) * value
        return f

    def wire_terms(self, x: np.ndarray, t: float, mesh: Mesh):
        """Wire potential (N mm), gradient (2n,) and Hessian triplets at positions x (n, 2)."""
        energy = 0.0
        grad = np.zeros(2 * len(x))
        rows, cols, vals = [], [], []
        for a, b, force, ramp, offset in self.wires:
            f = force * ramp_value(ramp, t)
            # The centroid of a rigid patch moves with any of its nodes.
            d = (x[b] - mesh.points[b]) - (x[a] - mesh.points[a]) + offset
            length = float(np.hypot(*d))
            n = d / length
            energy += f * length
            da, db = 2 * a + np.arange(2), 2 * b + np.arange(2)
            grad[db] += f * n
            grad[da] -= f * n
            k = f / length * (np.eye(2) - np.outer(n, n))
            for r, sr in ((da, -1), (db, 1)):
                for c, sc in ((da, -1), (db, 1)):
                    rows.append(np.repeat(r, 2))
                    cols.append(np.tile(c, 2))
                    vals.append((sr * sc * k).ravel())
        if rows:
            return energy, grad, (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
        return energy, grad, None


def edge_lengths(mesh: Mesh, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The boundary edges (k, 2) with both ends in `nodes`, and their undeformed lengths, mm."""
    inside = np.zeros(mesh.n_nodes, bool)
    inside[nodes] = True
    e = mesh.boundary_edges[inside[mesh.boundary_edges].all(axis=1)]
    d = mesh.points[e[:, 1]] - mesh.points[e[:, 0]]
    return e, np.hypot(d[:, 0], d[:, 1])


def _traction_shares(mesh: Mesh, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nodes of the boundary edges within `nodes` and each one's share of a unit traction, mm (per unit
    thickness): the consistent load of the element's side, as Abaqus' CPS3 / CPS6 (a linear side's length
    halved; a quadratic side of length L gives L/6 to each corner and 2L/3 to its mid node).

    A quadratic side is two boundary segments through its mid node; a side with only one of them in
    `nodes` (its far corner left out) gets that segment's length halved onto its two ends."""
    edges, length = edge_lengths(mesh, nodes)
    share = np.repeat(0.5 * length[:, None], 2, axis=1)
    if mesh.order == 2 and len(edges):
        is_mid = np.zeros(mesh.n_nodes, bool)
        is_mid[mesh.triangles[:, 3:]] = True
        mid_end = is_mid[edges[:, 1]].astype(int)  # which end of each segment is its side's mid node
        mid = edges[np.arange(len(edges)), mid_end]
        whole = np.bincount(mid, minlength=mesh.n_nodes)[mid] == 2  # both segments of the side are loaded
        share[whole, 1 - mid_end[whole]] = length[whole] / 3.0
        share[whole, mid_end[whole]] = 2.0 * length[whole] / 3.0
    return edges.ravel(), share.ravel()


def _patch_centroid(mesh: Mesh, nodes: np.ndarray) -> np.ndarray:
    """Centroid of a patch: of its boundary line (length-weighted edge midpoints) when every node of it
    is on the boundary, else of its nodes. For a line patch not the nodes' mean: that moves along the
    patch with the mesher's node spacing, and with it the wire's line of action (on the docking tab a
    patch that gained or lost a node tilted the wire enough to move the markers by 0.02 mm)."""
    edges, lengths = edge_lengths(mesh, nodes)
    on_boundary = np.isin(nodes, mesh.boundary_edges).all()
    if not on_boundary or not len(edges) or lengths.sum() == 0:
        return mesh.points[nodes].mean(axis=0)
    mids = mesh.points[edges].mean(axis=1)
    return (lengths[:, None] * mids).sum(axis=0) / lengths.sum()


def build_loads(mesh: Mesh, loads: Sequence[Load], thickness: float, element_mass: np.ndarray,
                element_volume: np.ndarray) -> LoadSet:
    """Check `loads` against the mesh and reduce them to unknowns.

    thickness: mm (edge tractions); element_mass: (m,) mass, t (gravity);
    element_volume: (m,) undeformed volume, mm^3 (body forces).
    """
    n = mesh.n_nodes
    patch_of = np.full(n, -1, np.int64)
    patches: list[np.ndarray] = []
    wires = []

    def add_patch(name, nodes):
        idx = _nodes(name, nodes, n)
        for p, existing in enumerate(patches):
            if np.array_equal(existing, idx):
                return p
        if (patch_of[idx] >= 0).any():
            raise LoadError(f"{name} overlaps another rigid patch at node {int(idx[patch_of[idx] >= 0][0])}; "
                            f"valid: disjoint patches")
        patch_of[idx] = len(patches)
        patches.append(idx)
        return len(patches) - 1

    known = (Fixed, Displacement, NodalForce, EdgeTraction, BodyForce, Gravity, RigidPatch, SMAWire)
    for i, load in enumerate(loads):
        if not isinstance(load, known):
            # A nested list, a class instead of an instance, a string: skipping it would solve another problem.
            raise LoadError(f"loads[{i}] = {load!r} is not a load; valid: instances of "
                            + ", ".join(k.__name__ for k in known))
    for i, load in enumerate(loads):
        if isinstance(load, RigidPatch):
            add_patch(f"loads[{i}] (RigidPatch)", load.nodes)
        elif isinstance(load, SMAWire):
            name = f"loads[{i}] (SMAWire)"
            _ramp(name, load.ramp)
            if not (np.isfinite(load.force) and load.force >= 0):
                raise LoadError(f"{name}.force = {load.force} is outside the valid range [0, inf) N")
            if isinstance(load.ramp, Path) and min(load.ramp.levels) < 0:
                raise LoadError(f"{name}.ramp.levels = {load.ramp.levels} has a negative level (a wire can only "
                                f"pull); valid range [0, inf)")
            pa = add_patch(name + ".patch_a", load.patch_a)
            pb = add_patch(name + ".patch_b", load.patch_b)
            if pa == pb:
                raise LoadError(f"{name}: patch_a and patch_b are the same patch; valid: two distinct patches")
            wires.append((pa, pb, float(load.force), load.ramp))

    # Constraints: per node DOF, the prescribed value (per ramp) or free.
    constrained = np.zeros(2 * n, bool)
    prescribed: dict[str, np.ndarray] = {}
    forces: dict[str, np.ndarray] = {}
    for i, load in enumerate(loads):
        name = f"loads[{i}] ({type(load).__name__})"
        if isinstance(load, (Fixed, Displacement)):
            idx = _nodes(name, load.nodes, n)
            comps = tuple(load.components) if np.ndim(load.components) == 1 else ()
            if not comps or any(c not in (0, 1) for c in comps) or len(set(comps)) != len(comps):
                raise LoadError(f"{name}.components = {load.components!r}; valid: a non-empty subset of (0, 1)")
            # A constraint on a node of a rigid patch constrains the whole patch.
            ext = [idx] + [patches[p] for p in np.unique(patch_of[idx]) if p >= 0]
            idx = np.unique(np.concatenate(ext))
            dofs = (2 * idx[:, None] + np.array(comps)[None, :]).ravel()
            # The last constraint on a DOF wins.
            for arr in prescribed.values():
                arr[dofs] = 0.0
            if isinstance(load, Displacement):
                _ramp(name, load.ramp)
                v = _vector(f"{name}.value", load.value)
                target = prescribed.setdefault(load.ramp, np.zeros(2 * n))
                target[dofs] = np.tile(v[list(comps)], len(idx))
            constrained[dofs] = True
        elif isinstance(load, NodalForce):
            _ramp(name, load.ramp)
            idx = _nodes(name, load.nodes, n)
            v = _vector(f"{name}.force", load.force)
            f = forces.setdefault(load.ramp, np.zeros(2 * n))
            np.add.at(f, 2 * idx, v[0])
            np.add.at(f, 2 * idx + 1, v[1])
        elif isinstance(load, EdgeTraction):
            _ramp(name, load.ramp)
            idx = _nodes(name, load.nodes, n)
            v = _vector(f"{name}.traction", load.traction)
            ends, share = _traction_shares(mesh, idx)
            if not len(ends):
                raise LoadError(f"{name}.nodes contain no boundary edge; valid: two or more adjacent boundary nodes")
            f = forces.setdefault(load.ramp, np.zeros(2 * n))
            for c in range(2):
                np.add.at(f, 2 * ends + c, share * thickness * v[c])
        elif isinstance(load, (BodyForce, Gravity)):
            _ramp(name, load.ramp)
            f = forces.setdefault(load.ramp, np.zeros(2 * n))
            if isinstance(load, Gravity):
                g = _vector(f"{name}.acceleration", load.acceleration)
                w = mesh.consistent_shares(element_mass)
            else:
                g = _vector(f"{name}.force", load.force)
                w = mesh.consistent_shares(element_volume)
            f[0::2] += w * g[0]
            f[1::2] += w * g[1]

    dof_map = np.full(2 * n, -1, np.int64)
    count = 0
    patch_dof = np.full((len(patches), 2), -1, np.int64)
    for dof in range(2 * n):
        if constrained[dof]:
            continue
        node, comp = divmod(dof, 2)
        p = patch_of[node]
        if p >= 0:
            if patch_dof[p, comp] < 0:
                patch_dof[p, comp] = count
                count += 1
            dof_map[dof] = patch_dof[p, comp]
        else:
            dof_map[dof] = count
            count += 1
    free = np.flatnonzero(dof_map >= 0)
    prolongation = sp.csr_matrix((np.ones(len(free)), (free, dof_map[free])), shape=(2 * n, count))
    reduction = Reduction(dof_map, count, prolongation, prescribed)
    wire_terms = []
    for pa, pb, force, ramp in wires:
        a, b = patches[pa], patches[pb]
        offset = _patch_centroid(mesh, b) - _patch_centroid(mesh, a)
        if np.hypot(*offset) == 0:
            raise LoadError("an SMAWire has patches with coincident centroids (length 0); valid: length > 0 mm")
        wire_terms.append((int(a[0]), int(b[0]), force, ramp, offset))
    return LoadSet(reduction, forces, tuple(wire_terms))
