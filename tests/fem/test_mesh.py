"""Meshing: quality, orientation, holes, named regions, and errors that name the input."""

import numpy as np
import pytest
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

from fem.mesh import Mesh, MeshError, map_mesh, mesh_polygon, rectangle_mesh, signed_areas


def _angles(mesh):
    p = mesh.points[mesh.triangles]
    out = []
    for i in range(3):
        a, b, c = p[:, i], p[:, (i + 1) % 3], p[:, (i + 2) % 3]
        u, v = b - a, c - a
        cos = np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.concatenate(out)


def test_square_with_hole_area_orientation_quality():
    outer = box(0, 0, 10, 10)
    poly = outer.difference(Polygon([(3, 3), (7, 3), (7, 7), (3, 7)]))
    mesh = mesh_polygon(poly, size=0.5)
    area = signed_areas(mesh.points, mesh.triangles)
    assert np.all(area > 0)
    assert area.sum() == pytest.approx(100 - 16, rel=1e-12)
    assert _angles(mesh).min() >= 30 - 1e-6
    # target size: no triangle larger than an equilateral one of edge 0.5
    assert area.max() <= np.sqrt(3) / 4 * 0.25 * (1 + 1e-9)
    # boundary: outer perimeter 40 plus hole perimeter 16, body on the left
    e = mesh.points[mesh.boundary_edges]
    d = e[:, 1] - e[:, 0]
    assert np.linalg.norm(d, axis=1).sum() == pytest.approx(56, rel=1e-12)
    mid = e.mean(axis=1)
    left = mid + 1e-3 * np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1)[:, None]
    assert all(poly.contains(Point(q)) for q in left)
    nodes = mesh.nodes("boundary")
    assert np.all(np.isin(np.unique(mesh.boundary_edges), nodes))


def test_multipolygon_and_named_regions_conform():
    lattice = box(0, 0, 4, 2)
    shell = box(0, 2, 4, 3)
    patch = LineString([(1, 3), (3, 3)])
    body = lattice.union(shell)
    mesh = mesh_polygon(body, size=0.4, regions={"lattice": lattice, "shell": shell, "patch": patch})
    a = signed_areas(mesh.points, mesh.triangles)
    assert a[mesh.element_sets["lattice"]].sum() == pytest.approx(8, rel=1e-12)
    assert a[mesh.element_sets["shell"]].sum() == pytest.approx(4, rel=1e-12)
    interface = mesh.interface("lattice", "shell")
    assert np.allclose(mesh.points[interface, 1], 2)
    assert mesh.points[interface, 0].min() == pytest.approx(0) and mesh.points[interface, 0].max() == pytest.approx(4)
    pn = mesh.points[mesh.nodes("patch")]
    assert np.allclose(pn[:, 1], 3) and pn[:, 0].min() == pytest.approx(1) and pn[:, 0].max() == pytest.approx(3)
    two = MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1)])
    m2 = mesh_polygon(two, size=0.3)
    assert signed_areas(m2.points, m2.triangles).sum() == pytest.approx(2, rel=1e-12)


def test_structured_meshes():
    m = rectangle_mesh(2, 1, 4, 3)
    assert m.n_elements == 24 and m.n_nodes == 20
    assert signed_areas(m.points, m.triangles).sum() == pytest.approx(2)
    q = map_mesh(rectangle_mesh(1, 1, 3, 3), [(0, 0), (48, 44), (48, 60), (0, 44)])
    assert signed_areas(q.points, q.triangles).sum() == pytest.approx(0.5 * (44 + 16) * 48)


def test_bad_meshes_name_the_input():
    pts = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], float)
    with pytest.raises(MeshError, match=r"triangle 0 .*inverted"):
        Mesh(pts, np.array([[0, 2, 1]]))
    with pytest.raises(MeshError, match=r"triangle 1 .*degenerate"):
        Mesh(np.vstack([pts, [2, 2]]), np.array([[0, 1, 2], [0, 3, 4]]))
    with pytest.raises(MeshError, match=r"triangles refers to node 7.*\[0, 3\]"):
        Mesh(pts, np.array([[0, 1, 7]]))
    with pytest.raises(MeshError, match="does not close"):
        mesh_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1]]), size=0.2)
    with pytest.raises(MeshError, match="does not close"):
        mesh_polygon(LineString([(0, 0), (1, 0), (1, 1)]), size=0.2)
    with pytest.raises(MeshError, match=r"size = -1 .*\(0, inf\)"):
        mesh_polygon(box(0, 0, 1, 1), size=-1)
    with pytest.raises(MeshError, match="not a valid polygon"):
        mesh_polygon(Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]), size=0.2)
    with pytest.raises(MeshError, match="node set 'nope'.*valid names"):
        rectangle_mesh(1, 1, 1, 1).nodes("nope")
    with pytest.raises(MeshError, match=r"1 node\(s\) no triangle uses, the first \[4\]"):
        Mesh(np.vstack([pts, [5, 5]]), np.array([[0, 1, 2], [1, 3, 2]]))  # a gmsh geometry point, say
    with pytest.raises(MeshError, match=r"triangle 0 \(nodes \[0, 1, 2\]\) appears 2 times"):
        Mesh(pts, np.array([[0, 1, 2], [1, 3, 2], [1, 2, 0]]))
    with pytest.raises(MeshError, match=r"node_sets\['right'\] has dtype bool; expected integer indices"):
        Mesh(pts, np.array([[0, 1, 2], [1, 3, 2]]), node_sets={"right": pts[:, 0] > 0.5})


def test_closed_outline_array_is_accepted():
    m = mesh_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]), size=0.25)
    assert signed_areas(m.points, m.triangles).sum() == pytest.approx(1)


def test_reentrant_lattice_with_patches_meshes():
    # Region lines that end on slanted edges of the body (T-junctions) must be noded exactly,
    # or Triangle fails or refines without end.
    import shapely

    t, kappa, h, w = 0.95, 0.25, 5.0, 5.0
    lines = []
    for r in range(3):
        for c in range(5):
            x0, y0, a = c * w, r * h, kappa * h
            lines += [LineString([(x0, y0), (x0 + w, y0)]), LineString([(x0, y0 + h), (x0 + w, y0 + h)]),
                      LineString([(x0, y0), (x0 + a, y0 + h / 2), (x0, y0 + h)]),
                      LineString([(x0 + w, y0), (x0 + w - a, y0 + h / 2), (x0 + w, y0 + h)])]
    body = shapely.union_all([ln.buffer(t / 2, cap_style="square", join_style="mitre") for ln in lines])
    body = body.intersection(box(-t / 2, -t / 2, 25 + t / 2, 15 + t / 2))
    patch = box(-t / 2, 6.0, 0.3, 9.0)
    mesh = mesh_polygon(body, size=0.5, regions={"patch": patch})
    assert signed_areas(mesh.points, mesh.triangles).sum() == pytest.approx(body.area, rel=1e-9)
    assert signed_areas(mesh.points, mesh.triangles)[mesh.element_sets["patch"]].sum() == pytest.approx(
        patch.intersection(body).area, rel=1e-9)
    assert _angles(mesh).min() > 10  # input angles (patch line on a slanted edge) bound it below 30


def test_trimesh_path_with_a_hole():
    import trimesh

    poly = box(0, 0, 2, 1).difference(Point(1, 0.5).buffer(0.2))
    mesh = mesh_polygon(trimesh.load_path(poly), size=0.2)
    assert signed_areas(mesh.points, mesh.triangles).sum() == pytest.approx(poly.area, rel=1e-9)


def test_a_line_region_along_a_curved_boundary_keeps_its_ends():
    # A stretch of an irregular outline (a load patch) lies on the boundary only to round-off: clipped to
    # the polygon itself, shapely drops up to half of it (151 of 200 such stretches lost a piece).
    from shapely.ops import substring

    rng = np.random.default_rng(0)
    angle = np.sort(rng.uniform(0, 2 * np.pi, 60))
    radius = 10 + rng.uniform(-1, 1, 60)
    poly = Polygon(np.c_[radius * np.cos(angle) + 3.3, radius * np.sin(angle) + 1.7])
    ring = LineString(poly.exterior.coords)
    patch = substring(ring, 29.73, 32.23)
    assert patch.intersection(poly).length < 0.6 * patch.length  # the case the mesher has to survive
    for size in (2.0, 1.0, 0.5):
        mesh = mesh_polygon(poly, size, regions={"patch": patch})
        on = mesh.points[mesh.node_sets["patch"]]
        for end in (patch.coords[0], patch.coords[-1]):
            assert np.linalg.norm(on - end, axis=1).min() < 1e-9
        span = [patch.project(Point(p)) for p in on]
        assert min(span) < 1e-9 and max(span) > patch.length - 1e-9


def test_a_size_field_grades_the_mesh_towards_a_point_and_keeps_the_geometry():
    # gmsh-style: the field gives the edge length at every centroid, capped at `size`
    poly = box(0, 0, 4, 2)
    size_at = lambda p: 0.05 + 0.3 * np.linalg.norm(p, axis=1)  # noqa: E731
    uniform = mesh_polygon(poly, 0.5)
    graded = mesh_polygon(poly, 0.5, size_at=size_at)
    area = np.abs(signed_areas(graded.points, graded.triangles))
    cen = graded.points[graded.triangles].mean(axis=1)
    edge = np.minimum(0.5, size_at(cen))
    assert np.all(area <= np.sqrt(3) / 4 * edge**2 * (1 + 1e-9))  # no triangle larger than its field allows
    assert area.sum() == pytest.approx(poly.area, rel=1e-12)
    near = np.linalg.norm(cen, axis=1) < 0.1
    assert near.sum() >= 4 and np.sqrt(area[near].max()) < 0.1  # small at the point
    far = np.linalg.norm(cen, axis=1) > 2.5
    assert np.median(area[far]) > 0.25 * np.median(np.abs(signed_areas(uniform.points, uniform.triangles)))
    assert _angles(graded).min() > 29.9  # the quality bound holds through the refinement
    with pytest.raises(MeshError, match="size_at gave -1"):
        mesh_polygon(poly, 0.5, size_at=lambda p: np.full(len(p), -1.0))


@pytest.mark.parametrize("size", [0.05, 0.016, 0.015, 0.004])
def test_a_small_element_size_is_the_size_the_mesh_gets(size):
    # Below 0.0152 mm the area bound was written with an exponent, which Triangle reads as no bound: 4 nodes.
    mesh = mesh_polygon(box(0, 0, 0.2, 0.2), size)
    edges = np.concatenate([mesh.triangles[:, [0, 1]], mesh.triangles[:, [1, 2]], mesh.triangles[:, [2, 0]]])
    lengths = np.linalg.norm(mesh.points[edges[:, 1]] - mesh.points[edges[:, 0]], axis=1)
    assert 0.5 * size < np.median(lengths) < 1.5 * size, (size, np.median(lengths))
