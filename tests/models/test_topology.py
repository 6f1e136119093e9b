"""Module topology: the truths of paper section II and NOTES.md sections 1-2."""

import functools
import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from models.curves import JigsawCurve, SinusoidalCurve, make_curve
from models.errors import ParameterError
from models.solids import ARCHIMEDEAN, PLATONIC, SOLIDS, make_solid
from models.topology import (build_topology, face_chart, max_neighbour_gap, point_polyline_distance,
                             spherical_area)

A_EDGE = 150.0
COARSE = dict(ds=1.5, sine_samples=15)  # sampling for the all-solids tests


@pytest.fixture(scope="module")
def cube():
    return build_topology(make_solid("cube", A_EDGE), JigsawCurve(A_EDGE))


@functools.cache
def coarse_topology(name):
    return build_topology(make_solid(name, A_EDGE), JigsawCurve(A_EDGE, **COARSE))


# --- solids -------------------------------------------------------------------

@pytest.mark.parametrize("name, faces, limbs", [
    ("tetrahedron", 4, {3}), ("cube", 6, {4}), ("octahedron", 8, {3}),
    ("dodecahedron", 12, {5}), ("icosahedron", 20, {3}), ("cuboctahedron", 14, {3, 4})])
def test_solid_counts_and_regular_faces(name, faces, limbs):
    s = make_solid(name, 2.0)
    assert s.n_faces == faces and set(s.face_types()) == limbs
    for f, face in enumerate(s.faces):
        v = s.vertices[list(face)]
        edges = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
        np.testing.assert_allclose(edges, 2.0, rtol=1e-12)
        # counter-clockwise seen from outside: the polygon's normal points away from the centre
        normal = np.cross(v[1] - v[0], v[2] - v[1])
        assert normal @ s.face_centre(f) > 0
    np.testing.assert_allclose(np.linalg.norm(s.vertices, axis=1), s.radius, rtol=1e-12)


def test_circumradius_closed_forms():
    a = 3.0
    phi = (1 + 5**0.5) / 2
    expected = {"tetrahedron": a * math.sqrt(6) / 4, "cube": a * math.sqrt(3) / 2,
                "octahedron": a / math.sqrt(2), "dodecahedron": a * math.sqrt(3) * phi / 2,
                "icosahedron": a * math.sqrt(phi * math.sqrt(5)) / 2, "cuboctahedron": a}
    for name, r in expected.items():
        assert make_solid(name, a).radius == pytest.approx(r, rel=1e-12)


def test_every_edge_has_one_neighbour_running_it_backwards():
    for name in SOLIDS:
        s = make_solid(name, 1.0)
        nb = s.neighbours()
        assert len(nb) == sum(len(f) for f in s.faces)
        for (f, k), (g, j) in nb.items():
            assert g != f and nb[(g, j)] == (f, k)
            a, b = s.faces[f][k], s.faces[f][(k + 1) % len(s.faces[f])]
            assert (s.faces[g][j], s.faces[g][(j + 1) % len(s.faces[g])]) == (b, a)


# --- curves -------------------------------------------------------------------

def test_default_jigsaw_curve_is_odd_with_vertices_on_the_edge():
    c = JigsawCurve(A_EDGE)
    p = c.polyline()
    assert np.abs(p + p[::-1]).max() < 1e-12 * A_EDGE
    np.testing.assert_allclose(p[0], [-A_EDGE / 2, 0.0], atol=1e-12 * A_EDGE)
    np.testing.assert_allclose(p[-1], [A_EDGE / 2, 0.0], atol=1e-12 * A_EDGE)


def test_sinusoidal_curve_is_odd_and_follows_its_formula():
    c = SinusoidalCurve(A_EDGE, A=0.4)
    p = c.polyline()
    assert np.abs(p + p[::-1]).max() < 1e-12 * A_EDGE
    x = np.array([-A_EDGE / 4, A_EDGE / 8])
    np.testing.assert_allclose(np.interp(x, p[:, 0], p[:, 1]), 0.4 * A_EDGE / 2 * np.sin(2 * np.pi * x / A_EDGE),
                               atol=1e-3 * A_EDGE)


def test_jigsaw_end_pieces_follow_eq1():
    c = JigsawCurve(A_EDGE, A=0.3)
    p = c.polyline()
    end = p[: c.sine_samples]  # the quarter wave from the vertex to the chord's end
    assert end[-1, 0] == pytest.approx(-3 * A_EDGE / 8)
    np.testing.assert_allclose(end[:, 1], -0.3 * A_EDGE / 2 * np.sin(4 * np.pi * end[:, 0] / A_EDGE), atol=1e-12)
    assert end[-1, 1] == pytest.approx(-0.3 * A_EDGE / 2)  # quarter wave ends at -A a / 2


@pytest.mark.parametrize("construction, theta", [("consistent", 70.0), ("consistent", 55.0), ("printed", 70.0)])
def test_slant_angle_measured_from_the_points(construction, theta):
    """NOTES.md: the consistent slants make exactly theta with the chord, the printed ones atan(2 tan theta)."""
    c = JigsawCurve(A_EDGE, theta=theta, construction=construction)
    lock = c.lock_points()
    top, foot = lock[1], lock[2]  # p2 and p3 of the first half-lock (chord frame)
    angle = math.degrees(math.atan2(abs(top[1] - foot[1]), abs(top[0] - foot[0])))
    want = theta if construction == "consistent" else math.degrees(math.atan(2 * math.tan(math.radians(theta))))
    assert angle == pytest.approx(want, abs=1e-9)


def test_printed_construction_is_not_odd_and_breaks_the_shared_boundary():
    c = JigsawCurve(A_EDGE, construction="printed")
    p = c.polyline()
    assert np.abs(p + p[::-1]).max() > 1.0
    topo = build_topology(make_solid("cube", A_EDGE), c)
    assert max_neighbour_gap(topo) > 1.0  # mm: neighbours would clash


def test_half_locks_share_endpoints_and_table1_heights():
    c = JigsawCurve(A_EDGE, n=3)
    lock = c.lock_points().reshape(2 * c.n + 1, 4, 2)
    np.testing.assert_allclose(lock[1:, 0], lock[:-1, 3], atol=1e-12)  # p4,i-1 = p1,i
    for i, hl in enumerate(lock, start=1):
        sign = 1 if i % 2 else -1
        np.testing.assert_allclose(hl[:, 1], sign * c.lock_height * np.array([1, 1, -1, -1]))
    assert lock[0, 0, 0] == pytest.approx(-c.lock_length / 2)
    assert lock[-1, 3, 0] == pytest.approx(c.lock_length / 2)
    assert c.lock_length == pytest.approx(A_EDGE * math.sqrt((c.A - c.C) ** 2 + 9 / 16))


# --- projections --------------------------------------------------------------

def test_spherical_outlines_lie_on_the_sphere(cube):
    for m in cube.modules:
        np.testing.assert_allclose(np.linalg.norm(m.spherical, axis=1), cube.radius, rtol=1e-12)


@pytest.mark.parametrize("name", SOLIDS)
def test_neighbours_share_their_boundary_on_the_sphere(name):
    topo = coarse_topology(name)
    assert max_neighbour_gap(topo) < 1e-9 * topo.radius


@pytest.mark.parametrize("name", SOLIDS)
def test_spherical_modules_tile_the_sphere(name):
    topo = coarse_topology(name)
    R = topo.radius
    total = sum(spherical_area(m.spherical, m.chart.f, R) for m in topo.modules)
    assert total == pytest.approx(4 * np.pi * R**2, rel=1e-6)
    # No overlap and no hole: random points on the sphere lie in exactly one module.
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(1500, 3))
    pts = R * pts / np.linalg.norm(pts, axis=1)[:, None]
    boundary = np.vstack([m.spherical for m in topo.modules])
    clear = point_polyline_distance(pts, np.vstack([boundary, boundary[:1]])) > 1e-3 * R
    counts = np.zeros(len(pts), int)
    for m in topo.modules:
        near = pts @ m.chart.f > 0  # the module lies within 90 degrees of its centre
        poly = m.polygon
        q = m.chart.forward(pts[near])
        counts[np.flatnonzero(near)] += [poly.contains(Point(x)) for x in q]
    assert clear.sum() > 1000
    assert np.all(counts[clear] == 1), np.bincount(counts[clear])


def test_azimuthal_equidistant_preserves_great_circle_distance_from_the_centre():
    s = make_solid("dodecahedron", A_EDGE)
    chart = face_chart(s, 3)
    rng = np.random.default_rng(1)
    p = rng.normal(size=(400, 3))
    p = s.radius * p / np.linalg.norm(p, axis=1)[:, None]
    p = p[p @ chart.f > -0.95 * s.radius]  # away from the antipode, where the chart is singular
    q = chart.forward(p)
    great_circle = s.radius * np.arctan2(np.linalg.norm(np.cross(p, chart.f), axis=1), p @ chart.f)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), great_circle, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(chart.inverse(q), p, atol=1e-9 * s.radius)


def test_orthographic_projection_keeps_vertices_on_the_solid(cube):
    s = cube.solid
    for m in cube.modules:
        for slot in range(m.n_limbs):
            v = s.vertices[s.faces[m.index][slot]]
            np.testing.assert_allclose(m.edge_points(slot)[0], v, atol=1e-9)


# --- outlines and docking features --------------------------------------------

@pytest.mark.parametrize("name", SOLIDS)
def test_outlines_are_simple_and_tabs_have_a_positive_neck(name):
    topo = coarse_topology(name)
    for m in topo.modules:
        poly = m.polygon
        assert poly.is_valid and poly.exterior.is_simple and poly.exterior.is_ccw
        assert len(m.features) == m.n_limbs * 2 * topo.curve.n
        for f in m.features:
            assert 0 < f.neck_width < f.bottom_width


def test_n2_docking_positions_and_labels(cube):
    feats = [f for f in cube.modules[0].features if f.slot == 0]
    labels = [(f.k, f.kind, f.row, f.side) for f in feats]
    assert labels == [(1, "male", "outer", "lower"), (2, "female", "inner", "lower"),
                      (3, "male", "inner", "upper"), (4, "female", "outer", "upper")]


def test_a_male_tab_is_its_neighbours_female_slot(cube):
    """On the sphere, module A's tab at position k is the region of B's slot at 2n + 1 - k,
    and an upper male docks into a lower female (paper section IV-B)."""
    n = cube.curve.n
    for m in cube.modules:
        for f in (f for f in m.features if f.kind == "male"):
            nb, nb_slot = m.neighbours[f.slot]
            other = cube.modules[nb]
            (g,) = [g for g in other.features if g.slot == nb_slot and g.k == 2 * n + 1 - f.k]
            assert g.kind == "female" and {f.side, g.side} == {"upper", "lower"} and f.row == g.row
            mine = m.chart.inverse(f.outline)
            theirs = other.chart.inverse(g.outline)
            np.testing.assert_allclose(mine, theirs[::-1], atol=1e-9 * cube.radius)


def test_male_tabs_protrude_and_female_slots_cut_in(cube):
    m = cube.modules[0]
    body = m.polygon
    for f in m.features:
        tab = Polygon(f.outline)
        inside = body.intersection(tab).area / tab.area
        assert inside == pytest.approx(1.0 if f.kind == "male" else 0.0, abs=1e-6)


def test_archimedean_solid_has_two_module_types():
    topo = coarse_topology("cuboctahedron")
    counts = {}
    for m in topo.modules:
        counts[m.n_limbs] = counts.get(m.n_limbs, 0) + 1
    assert counts == {3: 8, 4: 6}
    assert set(ARCHIMEDEAN) <= set(SOLIDS) and set(PLATONIC) <= set(SOLIDS)


# --- bad input ----------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name", [
    (dict(theta=0.0), "theta"), (dict(theta=90.0), "theta"), (dict(theta=-5.0), "theta"), (dict(theta=120.0), "theta"),
    (dict(A=-0.1), "A"), (dict(A=1.5), "A"), (dict(n=0), "n"), (dict(n=-1), "n"), (dict(n=1.5), "n"),
    (dict(C=0.0), "C"), (dict(C=2.0), "C"), (dict(construction="other"), "construction")])
def test_bad_curve_parameters_name_the_parameter_value_and_range(kwargs, name):
    with pytest.raises(ParameterError) as err:
        JigsawCurve(A_EDGE, **kwargs)
    msg = str(err.value)
    assert msg.startswith(f"{name} = {list(kwargs.values())[0]!r}") and "valid range" in msg


def test_lock_too_wide_for_its_half_lock():
    with pytest.raises(ParameterError, match=r"theta = 20.0 .*valid range: \(42\.\d+, 90\).*neck width"):
        JigsawCurve(A_EDGE, theta=20.0)


def test_unknown_solid_and_curve():
    with pytest.raises(ParameterError, match="solid = 'cubee'.*cube"):
        make_solid("cubee", A_EDGE)
    with pytest.raises(ParameterError, match="curve = 'spline'.*jigsaw"):
        make_curve("spline", A_EDGE)
    with pytest.raises(ParameterError, match="edge = -1"):
        make_solid("cube", -1.0)


def test_self_intersecting_outline_is_rejected():
    with pytest.raises(ParameterError, match="intersects itself"):
        build_topology(make_solid("cube", A_EDGE), JigsawCurve(A_EDGE, A=0.05, C=0.5, theta=85.0))


def test_module_outline_is_one_edge_rotated_about_the_face_centre(cube):
    """NOTES.md: the full outline is the one-edge curve rotated by 2 pi k / n_e about the face centre."""
    from scipy.spatial.transform import Rotation

    m = cube.modules[1]
    first = m.edge_points(0)
    for k in range(1, m.n_limbs):
        rot = Rotation.from_rotvec(2 * np.pi * k / m.n_limbs * m.chart.f)
        np.testing.assert_allclose(rot.apply(first), m.edge_points(k), atol=1e-9 * cube.radius)
