"""Shape functions of the linear (P1) and quadratic (P2) triangle, their quadrature, point interpolation.

Both elements have straight sides, so the map from barycentric coordinates
is affine and its gradients are constant per element. P1 is integrated with
one point (exact: its strain is constant); P2 with the 3-point rule of degree
2 (points at barycentric (2/3, 1/6, 1/6) and permutations), full integration
for linear elasticity, as Abaqus' CPS6. In barycentric coordinates l_i the
P2 functions are l_i (2 l_i - 1) at the corners and 4 l_i l_j at the mid
node of side i-j.
"""

from __future__ import annotations

import numpy as np

from fem.mesh import Mesh, MeshError, boundary_side_mask, signed_areas

# Barycentric quadrature points (q, 3) and weights (q,) summing to 1.
_QUADRATURE = {
    1: (np.array([[1.0, 1.0, 1.0]]) / 3.0, np.array([1.0])),
    2: (np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]), np.full(3, 1.0 / 3.0)),
}
_SIDES = ((0, 1), (1, 2), (2, 0))  # the mid nodes 3, 4, 5


def quadrature(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric points (q, 3) and weights (q,) (fractions of the area) of the element of `order`."""
    if order not in _QUADRATURE:
        raise MeshError(f"element order {order}; valid: 1 or 2")
    return _QUADRATURE[order]


def values(order: int, lam: np.ndarray) -> np.ndarray:
    """Shape function values (..., k) at barycentric coordinates lam (..., 3)."""
    lam = np.asarray(lam, dtype=np.float64)
    if order == 1:
        return lam.copy()
    corner = lam * (2 * lam - 1)
    mid = np.stack([4 * lam[..., i] * lam[..., j] for i, j in _SIDES], axis=-1)
    return np.concatenate([corner, mid], axis=-1)


def barycentric_derivatives(order: int, lam: np.ndarray) -> np.ndarray:
    """dN_a / dl_i, (..., k, 3), at barycentric coordinates lam (..., 3)."""
    lam = np.asarray(lam, dtype=np.float64)
    if order == 1:
        return np.broadcast_to(np.eye(3), lam.shape[:-1] + (3, 3)).copy()
    d = np.zeros(lam.shape[:-1] + (6, 3))
    for i in range(3):
        d[..., i, i] = 4 * lam[..., i] - 1
    for a, (i, j) in enumerate(_SIDES):
        d[..., 3 + a, i] = 4 * lam[..., j]
        d[..., 3 + a, j] = 4 * lam[..., i]
    return d


def _edge_inverse(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For triangles with corners p (k, 3, 2): the inverse (k, 2, 2) of the matrix whose columns are the two
    edge vectors from corner 0, its rows the gradients of l_1 and l_2, and its determinant (k,).

    In closed form, elementwise IEEE arithmetic: the same bits on every CPU. LAPACK's inverse took OpenBLAS'
    kernels for the CPU, whose last bits differ, and past a snap-through that moved the docking objectives
    by up to 0.6 % between machines (docs/docking.md)."""
    (a, c), (b, d) = (p[:, 1] - p[:, 0]).T, (p[:, 2] - p[:, 0]).T  # the matrix [[a, b], [c, d]]
    det = a * d - b * c
    inv = np.stack([np.stack([d, -b], axis=1), np.stack([-c, a], axis=1)], axis=1) / det[:, None, None]
    return inv, det


def barycentric_gradients(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Spatial gradients of the corners' barycentric coordinates (m, 3, 2), 1/mm, and the areas (m,), mm^2."""
    inv, det = _edge_inverse(mesh.points[mesh.corners])
    grad = np.concatenate([-(inv[:, 0] + inv[:, 1])[:, None], inv], axis=1)
    return grad, 0.5 * det


def shape_gradients(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of every element's shape functions at its quadrature points, (m, q, k, 2) 1/mm,
    and the quadrature weights times the element areas, (m, q) mm^2."""
    grad_lam, area = barycentric_gradients(mesh)
    points, weights = quadrature(mesh.order)
    d = barycentric_derivatives(mesh.order, points)  # (q, k, 3)
    return np.einsum("qai,mid->mqad", d, grad_lam), area[:, None] * weights[None, :]


# The six nodes of a quadratic triangle in its reference coordinates (r, s), their barycentric coordinates,
# and the monomials 1, r, s, r^2, r s, s^2 there: a quadratic's coefficients from its six nodal values.
_P2_NODES = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]])
_P2_NODE_LAMBDAS = np.column_stack([1 - _P2_NODES.sum(axis=1), _P2_NODES])
_P2_FIT = np.linalg.inv(np.column_stack([np.ones(6), _P2_NODES[:, 0], _P2_NODES[:, 1], _P2_NODES[:, 0] ** 2,
                                         _P2_NODES[:, 0] * _P2_NODES[:, 1], _P2_NODES[:, 1] ** 2]))


def min_jacobian(mesh: Mesh, x: np.ndarray) -> np.ndarray:
    """(m,) the smallest det F over each element at node positions x (n, 2), exactly.

    A linear triangle's det F is its area ratio. A quadratic one's reference is straight-sided, so F is
    linear over it and det F a quadratic polynomial in the reference coordinates (r, s), fixed by its values
    at the six nodes: its minimum over the triangle is at a corner, at a side's stationary point or at the
    interior one.
    """
    if mesh.order == 1:
        return signed_areas(np.asarray(x), mesh.triangles) / signed_areas(mesh.points, mesh.triangles)
    grad_lam, _ = barycentric_gradients(mesh)
    grad = np.einsum("pai,mid->mpad", barycentric_derivatives(2, _P2_NODE_LAMBDAS), grad_lam)  # (m, 6, 6, 2)
    f = np.einsum("mad,mpae->mpde", np.asarray(x)[mesh.triangles], grad)  # F at the six nodes
    q = f[..., 0, 0] * f[..., 1, 1] - f[..., 0, 1] * f[..., 1, 0]  # (m, 6)
    c0, c1, c2, c3, c4, c5 = (q @ _P2_FIT.T).T
    candidates = [q[:, 0], q[:, 1], q[:, 2]]
    # the sides s = 0, r = 0 and r + s = 1 (r = 1 - u, s = u) as a + b u + c u^2 over u in [0, 1]
    for a, b, c in ((c0, c1, c3), (c0, c2, c5), (c0 + c1 + c3, c2 - c1 - 2 * c3 + c4, c3 - c4 + c5)):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            u = -b / (2 * c)
            inside = (c > 0) & (u > 0) & (u < 1)
            candidates.append(np.where(inside, a + b * u + c * u**2, np.inf))
    det = 4 * c3 * c5 - c4**2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ri = (c4 * c2 - 2 * c5 * c1) / det
        si = (c4 * c1 - 2 * c3 * c2) / det
        inside = (det > 0) & (c3 > 0) & (ri > 0) & (si > 0) & (ri + si < 1)
        candidates.append(np.where(inside, c0 + c1 * ri + c2 * si + c3 * ri**2 + c4 * ri * si + c5 * si**2,
                                   np.inf))
    return np.min(candidates, axis=0)


def locate(mesh: Mesh, points: np.ndarray, tolerance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Element (p,) and barycentric coordinates (p, 3) of each point in the reference mesh.

    A point outside the mesh by at most `tolerance` (mm; e.g. a node of another mesh of the same
    region, on a boundary the two discretise differently) is taken at the nearest point of the mesh.
    Raises MeshError naming the points that lie further outside.
    """
    from matplotlib.tri import Triangulation

    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    tri = Triangulation(mesh.points[:, 0], mesh.points[:, 1], mesh.corners)
    k = tri.get_trifinder()(points[:, 0], points[:, 1])
    lam = _barycentric(mesh, k, points)
    outside = np.flatnonzero(k < 0)
    if outside.size and tolerance > 0:
        k_near, lam_near, gap = _nearest(mesh, points[outside])
        snap = gap <= tolerance
        k[outside[snap]], lam[outside[snap]] = k_near[snap], lam_near[snap]
    if np.any(k < 0):
        raise MeshError(f"points {points[k < 0].tolist()} lie outside the mesh (by more than {tolerance} mm); "
                        "valid: points inside it")
    return k, lam


def _barycentric(mesh: Mesh, k: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = mesh.points[mesh.corners[k]]
    lam = np.einsum("kij,kj->ki", _edge_inverse(p)[0], points - p[:, 0])
    return np.column_stack([1 - lam.sum(axis=1), lam])


def _nearest(mesh: Mesh, points: np.ndarray, chunk: int = 512):
    """For points outside the mesh: the element holding the mesh's nearest point to each, that point's
    barycentric coordinates there and the distance to it. Exact at any distance: the nearest point lies on
    a boundary side of the corner triangles, and every side is tried (in chunks of points, for memory)."""
    sides = np.concatenate([mesh.corners[:, [i, j]] for i, j in _SIDES])  # side s of element k at s m + k
    boundary = np.flatnonzero(boundary_side_mask(mesh.corners))
    a = mesh.points[sides[boundary, 0]]
    edge = mesh.points[sides[boundary, 1]] - a
    best, t_best, d_best = (np.zeros(len(points), dtype=np.int64), np.zeros(len(points)), np.zeros(len(points)))
    for lo in range(0, len(points), chunk):
        x = points[lo:lo + chunk, None, :] - a  # (c, sides, 2)
        t = np.clip(np.einsum("csd,sd->cs", x, edge) / np.einsum("sd,sd->s", edge, edge), 0.0, 1.0)
        d = np.linalg.norm(x - t[..., None] * edge, axis=2)
        j = np.argmin(d, axis=1)
        rows = np.arange(len(j))
        best[lo:lo + chunk], t_best[lo:lo + chunk], d_best[lo:lo + chunk] = j, t[rows, j], d[rows, j]
    m = len(mesh.corners)
    k, side = boundary[best] % m, boundary[best] // m
    lam = np.zeros((len(points), 3))
    ends = np.array(_SIDES)[side]
    lam[np.arange(len(points)), ends[:, 0]] = 1.0 - t_best
    lam[np.arange(len(points)), ends[:, 1]] = t_best
    return k, lam, d_best


def interpolate(mesh: Mesh, field: np.ndarray, points: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
    """A nodal field (n, ...) at points (p, 2) of the reference mesh, with the elements' own shape functions.

    tolerance: how far outside the mesh a point may lie (mm), taken at the mesh's nearest point (`locate`).
    """
    field = np.asarray(field)
    k, lam = locate(mesh, points, tolerance)
    n = values(mesh.order, lam)  # (p, k)
    return np.einsum("pa,pa...->p...", n, field[mesh.triangles[k]])


def transfer(mesh: Mesh, field: np.ndarray, points: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
    """A nodal field (n, ...) of `mesh` at the nodes `points` (p, 2) of another mesh of the same region.

    For a state to start from on that mesh (`fem.solve(initial=...)`): linear over each element's corner
    triangle, the mid-side values unused. A boundary node of the other mesh then lands on a corner chord
    of this one's deformed boundary, the polyline its contact saw (`Mesh.boundary_sides`), so a state
    without overlaps maps to one without. `interpolate` is the accurate choice for anything else.
    """
    field = np.asarray(field)
    k, lam = locate(mesh, points, tolerance)
    return np.einsum("pa,pa...->p...", lam, field[mesh.corners[k]])
