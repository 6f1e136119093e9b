"""Quadratic (6-node) triangles: the mesh conversion, shape functions, patch test, bending against beam theory."""

import meshio
import numpy as np
import pytest
import shapely
from shapely.geometry import Point, box

from fem import (EdgeTraction, ElasticModel, Fixed, Mesh, MeshError, NeoHookean, SolverOptions, interpolate,
                 mesh_polygon, rectangle_mesh, signed_areas, solve, write_vtu)
from fem.elements import shape_gradients, values


@pytest.fixture(scope="module")
def plate():
    # A plate with a hole and a line set on its left side.
    geom = box(0, 0, 4, 2).difference(Point(2.5, 1).buffer(0.5, 16))
    return mesh_polygon(geom, 0.5, regions={"left": box(0, 0, 4, 2).exterior.intersection(box(-1, -1, 0, 3))})


def test_quadratic_mesh_adds_one_node_per_edge_at_its_midpoint(plate):
    q = plate.quadratic()
    t = plate.triangles
    edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)
    assert q.order == 2 and q.triangles.shape == (plate.n_elements, 6)
    assert q.n_nodes == plate.n_nodes + len(edges)
    assert np.array_equal(q.corners, plate.triangles)
    for a, (i, j) in zip(range(3, 6), ((0, 1), (1, 2), (2, 0))):
        np.testing.assert_allclose(q.points[q.triangles[:, a]],
                                   0.5 * (q.points[q.triangles[:, i]] + q.points[q.triangles[:, j]]), atol=1e-12)
    # The boundary: twice the segments, the same length; its sides are the linear mesh's edges.
    assert len(q.boundary_edges) == 2 * len(plate.boundary_edges)
    seg = np.linalg.norm(np.diff(q.points[q.boundary_edges], axis=1)[:, 0], axis=1).sum()
    ref = np.linalg.norm(np.diff(plate.points[plate.boundary_edges], axis=1)[:, 0], axis=1).sum()
    assert seg == pytest.approx(ref, rel=1e-12)
    assert np.array_equal(np.sort(q.boundary_sides, axis=1), np.sort(plate.boundary_edges, axis=1))


def test_a_line_set_gains_its_sides_mid_nodes_and_nothing_across_the_interior(plate):
    q = plate.quadratic()
    left = q.nodes("left")
    assert np.allclose(q.points[left, 0], 0.0)
    # Every boundary side on x = 0 has its mid node in the set.
    on_left = q.boundary_edges[np.all(np.isclose(q.points[q.boundary_edges, 0], 0.0), axis=1)]
    assert set(np.unique(on_left)) == set(left)


def test_an_interior_line_set_keeps_the_mid_nodes_along_it_and_holds_them_fixed():
    """A line set inside the body (mesh_polygon's regions) takes the mid node of each element side along it:
    held by `Fixed`, every node on the line stays put under a traction on the top edge. Without them the
    "fixed" line had moved by 15 % of the top edge's displacement (runs/review/fem.md, finding 2)."""
    from shapely.geometry import LineString, Polygon

    square = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)])
    mesh = mesh_polygon(square, 0.5, regions={"line": LineString([(1, 2), (3, 2)]),
                                              "top": LineString([(0, 4), (4, 4)])}).quadratic()
    on_line = np.flatnonzero(np.isclose(mesh.points[:, 1], 2.0) & (mesh.points[:, 0] > 1 - 1e-9)
                             & (mesh.points[:, 0] < 3 + 1e-9))
    assert set(mesh.nodes("line")) == set(on_line) and len(on_line) >= 9
    res = solve(ElasticModel(mesh, NeoHookean(), 1.0), [Fixed(mesh.nodes("line")),
                                                         EdgeTraction(mesh.nodes("top"), (0.0, 0.05))])
    assert res.converged and np.abs(res.displacement[mesh.nodes("top"), 1]).max() > 0.01
    assert np.abs(res.displacement[on_line]).max() < 1e-12


def test_curved_sides_are_rejected():
    q = rectangle_mesh(1.0, 1.0, 1, 1).quadratic()
    pts = q.points.copy()
    pts[q.triangles[0, 3]] += [0.0, 0.05]
    with pytest.raises(MeshError, match="mid-side node"):
        Mesh(pts, q.triangles)


def test_shape_functions_are_a_partition_of_unity_and_interpolate_quadratics_exactly(plate):
    q = plate.quadratic()
    rng = np.random.default_rng(1)
    lam = rng.dirichlet(np.ones(3), 50)
    assert np.allclose(values(2, lam).sum(axis=1), 1.0)
    grads, weights = shape_gradients(q)
    assert np.allclose(grads.sum(axis=2), 0.0, atol=1e-10)
    assert weights.sum() == pytest.approx(q_area(q), rel=1e-12)
    field = np.column_stack([q.points[:, 0] ** 2 - q.points[:, 0] * q.points[:, 1], q.points[:, 1] ** 2])
    pts = np.array([[0.3, 0.2], [1.1, 1.7], [3.7, 0.4], [1.9, 0.45]])
    exact = np.column_stack([pts[:, 0] ** 2 - pts[:, 0] * pts[:, 1], pts[:, 1] ** 2])
    np.testing.assert_allclose(interpolate(q, field, pts), exact, atol=1e-12)
    # Linear elements are exact for linear fields only.
    assert np.abs(interpolate(plate, field[: plate.n_nodes], pts) - exact).max() > 1e-3


def test_a_point_outside_the_mesh_is_taken_at_its_exact_nearest_point(plate):
    """`locate` with a tolerance snaps a point outside to the nearest point of the mesh: on its boundary and
    as near as shapely's nearest point, to rounding (a point on the hole's axis has two), for points beyond
    the plate's sides, its corners, inside its hole, and up to 10 mm away."""
    from matplotlib.tri import Triangulation
    from shapely.ops import nearest_points

    from fem.elements import locate

    region = box(0, 0, 4, 2).difference(Point(2.5, 1).buffer(0.5, 16))  # the plate's
    rng = np.random.default_rng(3)
    outside = np.array([[-0.3, 0.7], [4.2, 1.9], [-0.2, -0.25], [4.1, 2.3], [2.5, 1.05], [1.3, -0.4]])
    outside = np.vstack([outside, rng.uniform([-0.5, -0.5], [4.5, 2.5], (200, 2)),
                         rng.uniform([-10, -10], [14, 12], (100, 2))])
    outside = outside[Triangulation(*plate.points.T, plate.corners).get_trifinder()(*outside.T) < 0]
    k, lam = locate(plate, outside, tolerance=15.0)
    snapped = np.einsum("pi,pid->pd", lam, plate.points[plate.corners[k]])
    exact = np.array([nearest_points(region.boundary, Point(x))[0].coords[0] for x in outside])
    assert len(outside) > 120 and np.linalg.norm(outside - exact, axis=1).max() > 5
    np.testing.assert_allclose(region.boundary.distance(shapely.points(snapped)), 0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(snapped - outside, axis=1), np.linalg.norm(exact - outside, axis=1),
                               atol=1e-9)
    # Beyond the tolerance it is refused, naming the point.
    with pytest.raises(MeshError, match=r"-0\.3, 0\.7"):
        locate(plate, outside[:1], tolerance=0.2)


def q_area(mesh):
    return signed_areas(mesh.points, mesh.corners).sum()


def _p2_det_by_sampling(mesh, x, n=120):
    """det F over each quadratic triangle on a dense grid of its reference coordinates (the truth to n^-2)."""
    grid_r, grid_s = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    inside = grid_r + grid_s <= 1
    r, s = grid_r[inside], grid_s[inside]
    lam = 1 - r - s
    dr = np.stack([-(4 * lam - 1), 4 * r - 1, 0 * r, 4 * (lam - r), 4 * s, -4 * s], -1)
    ds = np.stack([-(4 * lam - 1), 0 * r, 4 * s - 1, -4 * r, 4 * r, 4 * (lam - s)], -1)
    xr, xs = np.einsum("pa,mad->mpd", dr, x[mesh.triangles]), np.einsum("pa,mad->mpd", ds, x[mesh.triangles])
    ref = mesh.points[mesh.triangles[:, :3]]
    jac = (ref[:, 1, 0] - ref[:, 0, 0]) * (ref[:, 2, 1] - ref[:, 0, 1]) - (ref[:, 1, 1] - ref[:, 0, 1]) * (
        ref[:, 2, 0] - ref[:, 0, 0])
    return (xr[..., 0] * xs[..., 1] - xr[..., 1] * xs[..., 0]) / jac[:, None]


def test_a_quadratic_triangles_smallest_det_f_is_found_exactly():
    """`min_jacobian`: the mid node of side 1-2 moved by (-c, -c) gives det F = 1 - 4 c (l1 + l2), whose
    minimum 1 - 4 c lies along that whole side; on randomly distorted meshes the exact minimum is never
    above a dense sampling's and within its grid error of it."""
    from fem import min_jacobian

    X = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]], float)
    one = Mesh(X, np.array([[0, 1, 2, 3, 4, 5]]))
    for c in (0.1, 0.26, 0.28):
        x = X.copy()
        x[4] -= c
        assert min_jacobian(one, x)[0] == pytest.approx(1 - 4 * c, abs=1e-12)
    mesh = rectangle_mesh(3.0, 2.0, 3, 2).quadratic()
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = mesh.points + rng.normal(0, 0.15, mesh.points.shape)
        exact, sampled = min_jacobian(mesh, x), _p2_det_by_sampling(mesh, x).min(axis=1)
        assert np.all(exact <= sampled + 1e-12) and np.max(sampled - exact) < 1e-3
        assert (exact <= 0).any() and (exact > 0).any()  # the distortion folds some elements, not all
    lin = rectangle_mesh(3.0, 2.0, 3, 2)
    x = lin.points * [2.0, 0.5]
    np.testing.assert_allclose(min_jacobian(lin, x), 1.0)  # a linear element's area ratio


def test_an_element_folded_between_its_quadrature_points_is_inverted_only_by_the_exact_rule():
    """At c = 0.28 det F is 0.627 and 0.067 at the quadrature points and -0.12 along side 1-2: inverted by
    the exact rule, not by the quadrature points' (Abaqus' and ANSYS' distortion check). Pushing that mid
    node with 100 N, the quadrature rule converges to a folded state; the exact one does not reach it."""
    from fem import NodalForce, min_jacobian

    X = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]], float)
    one = Mesh(X, np.array([[0, 1, 2, 3, 4, 5]]))
    x = X.copy()
    x[4] -= 0.28
    quadrature, exact = ElasticModel(one, NeoHookean(), 1.0), ElasticModel(one, NeoHookean(), 1.0, "exact")
    assert quadrature.inverted(x).tolist() == [] and np.isfinite(quadrature.energy(x))
    assert exact.inverted(x).tolist() == [0] and exact.energy(x) == np.inf
    loads = [Fixed([0, 1, 2, 3, 5]), NodalForce([4], (-100 / 2**0.5, -100 / 2**0.5))]
    folded = solve(quadrature, loads, options=SolverOptions(steps=10))
    assert folded.converged and min_jacobian(one, folded.positions)[0] < 0
    kept = solve(exact, loads, options=SolverOptions(steps=10))
    assert all(min_jacobian(one, X + u)[0] > 0 for u in kept.displacements)
    with pytest.raises(ValueError, match="inversion = 'gauss' is not a rule; valid: quadrature, exact"):
        ElasticModel(one, NeoHookean(), 1.0, "gauss")


def test_lumping_is_positive_and_conserves_the_total(plate):
    q = plate.quadratic()
    v = np.random.default_rng(2).uniform(1, 2, q.n_elements)
    w = q.lump(v)
    assert w.sum() == pytest.approx(v.sum(), rel=1e-12)
    assert w.min() > 0


def test_affine_deformation_is_exact_patch_test(plate):
    # A homogeneous deformation: energy W(F) x volume, no force on any interior node.
    q = plate.quadratic()
    mat = NeoHookean()
    f = np.array([[1.2, 0.15], [-0.05, 0.9]])
    x = q.points @ f.T
    model = ElasticModel(q, mat, thickness=2.0)
    e, g, _ = model.assemble(x)
    lin = ElasticModel(plate, mat, thickness=2.0)
    assert e == pytest.approx(lin.energy(plate.points @ f.T), rel=1e-12)
    interior = np.setdiff1d(np.arange(q.n_nodes), q.nodes("boundary"))
    assert np.abs(g[interior]).max() <= 1e-12 * np.abs(g).max()


def _cantilever_tip_ratio(nx, ny, order, length=20.0, height=1.0):
    # Tip deflection over Timoshenko's: P L^3 / (3 E I) + P L / (k G A), plane stress, E = 3 mu (incompressible).
    mesh = rectangle_mesh(length, height, nx, ny)
    mesh = mesh if order == 1 else mesh.quadratic()
    mat = NeoHookean()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, length))
    e, i, area = 3 * mat.mu, height**3 / 12, height
    load = 1e-6 * e * i / length**2  # small: the linear range
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(left), EdgeTraction(right, (0.0, load / height))],
                options=SolverOptions(steps=1))
    assert res.converged
    ref = load * length**3 / (3 * e * i) + load * length / (5 / 6 * mat.mu * area)
    return res.displacement[right, 1].mean() / ref


def test_quadratic_triangles_bend_like_a_beam_where_linear_ones_lock():
    # A slender cantilever (20 x 1 mm): what the lattice's 0.95 mm beams do.
    p2_one, p2_two = _cantilever_tip_ratio(20, 1, 2), _cantilever_tip_ratio(40, 2, 2)
    p1_two, p1_eight = _cantilever_tip_ratio(40, 2, 1), _cantilever_tip_ratio(160, 8, 1)
    assert p2_one == pytest.approx(1.0, abs=0.02)
    assert p2_two == pytest.approx(1.0, abs=0.01)
    assert p1_two < 0.7  # shear locking of the constant-strain triangle
    assert p1_eight < p2_one  # eight linear elements across are stiffer than one quadratic


def test_vtu_holds_quadratic_cells(tmp_path, plate):
    q = plate.quadratic()
    path = write_vtu(tmp_path / "q.vtu", q, np.zeros((q.n_nodes, 2)))
    back = meshio.read(path)
    assert back.cells[0].type == "triangle6"
    assert np.array_equal(back.cells[0].data, q.triangles)


def test_element_gradients_have_the_same_bits_whatever_blas_kernels_the_cpu_gets(older_blas_kernels, python_output):
    """OpenBLAS picks its kernels per CPU (`OPENBLAS_CORETYPE` overrides the pick). LAPACK's 2 x 2 inverses
    differed in their last bits between the SkylakeX kernels and the others, and past a snap-through that
    moved the uniform lower design's objective from 16.812 to 16.715 mm^2 between two machines
    (docs/docking.md). The gradients of a distorted mesh, computed with the machine's own kernels and with
    an old CPU's (Nehalem), must agree bit for bit."""
    code = ("import hashlib, numpy as np; from fem import Mesh, rectangle_mesh; "
            "from fem.elements import barycentric_gradients; m = rectangle_mesh(10.0, 3.0, 40, 12); "
            "m = Mesh(m.points + np.random.default_rng(0).uniform(-0.05, 0.05, m.points.shape), m.triangles); "
            "g, a = barycentric_gradients(m); print(hashlib.sha1(g.tobytes() + a.tobytes()).hexdigest())")
    digests = [python_output(code, extra) for extra in ({}, {"OPENBLAS_CORETYPE": older_blas_kernels})]
    assert len(digests[0]) == 40 and digests[0] == digests[1], digests


@pytest.mark.parametrize("order", [1, 2])
def test_a_uniform_traction_stretches_a_strip_uniformly_on_either_element(order):
    # A dead uniaxial traction on a neo-Hookean strip has a homogeneous solution, which both elements hold
    # exactly: every node of the loaded edge moves alike, by the stretch that balances the traction. That
    # takes the side's consistent load (L/6, 2L/3, L/6 on a quadratic side); halving each of its two
    # segments onto their ends (L/4, L/2, L/4) moved the edge's nodes by 0.98-1.05 times it on this mesh.
    mesh = rectangle_mesh(4.0, 2.0, 4, 2)
    mesh = mesh if order == 1 else mesh.quadratic()
    mat = NeoHookean()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 4.0))
    corner = mesh.nodes_where(lambda x, y: np.isclose(x, 0) & np.isclose(y, 0))
    traction = 0.3 * mat.mu  # MPa
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(left, (0,)), Fixed(corner, (1,)),
                                               EdgeTraction(right, (traction, 0.0))], options=SolverOptions(steps=2))
    assert res.converged
    ux = res.displacement[right, 0]
    # Incompressible plane stress, uniaxial, both other stretches lambda^-1/2: P = mu (lambda - lambda^-2).
    from scipy.optimize import brentq

    stretch = brentq(lambda s: mat.mu * (s - s**-2) - traction, 1.0, 3.0, xtol=1e-14)
    np.testing.assert_allclose(ux, 4.0 * (stretch - 1.0), rtol=1e-8)
