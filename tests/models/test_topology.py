"""Module topology: the truths of paper section II and NOTES.md sections 1-2."""

import functools
import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from models.curves import JigsawCurve, SinusoidalCurve, make_curve
from models.errors import ParameterError
from models.solids import ARCHIMEDEAN, PLATONIC, SOLIDS, make_solid
from models.topology import (build_topology, face_chart, max_neighbour_gap, planar_tab_misfit,
                             point_polyline_distance, sphere_area_rel_error, sphere_coverage_error, spherical_area)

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


# --- independent truths: sketch corners in closed form, sphere frames and charts by hand -------------------------

def sketch_corners(c: JigsawCurve, k: int) -> dict[str, np.ndarray]:
    """Neck and bottom corners (2, 2) of tab k in the edge's sketch frame, from the consistent construction's
    closed form: half-lock i has its slant tops at xc_i +- c cot(theta), xc_i = -l/2 + l_s (i - 1/2), heights
    +-c alternating (Table I), all rotated by phi."""
    a, l_s, h = c.edge, c.half_lock_length, c.C * c.edge / 2
    l = a * math.sqrt((c.A - c.C) ** 2 + 9 / 16)
    run = h / math.tan(math.radians(c.theta))
    xc = [-l / 2 + l_s * (i - 0.5) for i in (k, k + 1)]
    sign = 1.0 if k % 2 else -1.0  # half-lock k is at +c on its left, -c on its right if k is odd
    neck = np.array([[xc[0] + run, sign * h], [xc[1] - run, sign * h]])
    bottom = np.array([[xc[0] - run, -sign * h], [xc[1] + run, -sign * h]])
    phi = math.atan2(c.A / 2, 3 / 8)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    return {"neck": neck @ rot.T, "bottom": bottom @ rot.T}


def sketch_frame(solid, face: int, slot: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e, s, m) of an edge of a face: along the edge, toward the face, toward the midpoint (unit)."""
    idx = solid.faces[face]
    p, q = solid.vertices[idx[slot]], solid.vertices[idx[(slot + 1) % len(idx)]]
    m = (p + q) / np.linalg.norm(p + q)
    e = (q - p) / np.linalg.norm(q - p)
    s = np.cross(m, e)
    if s @ solid.face_centre(face) < 0:
        s = -s
    return e, s, m


def on_sphere(solid, face: int, slot: int, xy: np.ndarray) -> np.ndarray:
    e, s, m = sketch_frame(solid, face, slot)
    z = np.sqrt(solid.radius**2 - (xy**2).sum(axis=1))
    return xy[:, :1] * e + xy[:, 1:] * s + z[:, None] * m


def chart_distance(solid, face: int, p: np.ndarray) -> float:
    """Distance between the images of the sphere points p (2, 3) in the azimuthal equidistant chart of `face`:
    polar radii R * (angle from the face centre), polar angle difference between their tangent directions."""
    f = solid.face_centre(face) / np.linalg.norm(solid.face_centre(face))
    r = solid.radius * np.arctan2(np.linalg.norm(np.cross(p, f), axis=1), p @ f)
    t = p - np.outer(p @ f, f)
    cos_d = t[0] @ t[1] / (np.linalg.norm(t[0]) * np.linalg.norm(t[1]))
    return math.sqrt(r[0] ** 2 + r[1] ** 2 - 2 * r[0] * r[1] * cos_d)


def test_bottom_and_neck_width_closed_forms_and_slant_angle():
    c = JigsawCurve(A_EDGE)  # defaults: A = 0.3, C = 0.14, theta = 70, n = 2
    l_s = A_EDGE * math.sqrt((0.3 - 0.14) ** 2 + 9 / 16) / 5
    run = 2 * (0.14 * A_EDGE / 2) / math.tan(math.radians(70))
    assert c.bottom_width == pytest.approx(l_s + run, rel=1e-12) and c.bottom_width == pytest.approx(30.64968, abs=1e-5)
    assert c.neck_width == pytest.approx(l_s - run, rel=1e-12) and c.neck_width == pytest.approx(15.36293, abs=1e-5)
    assert c.slant_angle == pytest.approx(70.0, abs=1e-9)
    printed = JigsawCurve(A_EDGE, construction="printed")
    assert printed.slant_angle == pytest.approx(math.degrees(math.atan(2 * math.tan(math.radians(70)))), abs=1e-9)


def test_sketch_sites_are_the_closed_form_corners():
    c = JigsawCurve(A_EDGE, n=3, theta=65.0)
    p = c.polyline()
    for site in c.sites():
        want = sketch_corners(c, site.k)
        np.testing.assert_allclose(p[list(site.neck)], want["neck"], atol=1e-9)
        np.testing.assert_allclose(p[list(site.bottom)], want["bottom"], atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(want["bottom"][1] - want["bottom"][0]), c.bottom_width, rtol=1e-12)


def test_projection_onto_the_sphere_keeps_the_sketch_coordinates(cube):
    """P . e = x, P . s = y and P . m = sqrt(R^2 - x^2 - y^2) for every sample of every edge (NOTES.md section 1)."""
    xy = cube.curve.polyline()
    R = cube.radius
    for m in cube.modules[:3]:
        for slot in range(m.n_limbs):
            e, s, mid = sketch_frame(cube.solid, m.index, slot)
            pts = m.edge_points(slot)
            np.testing.assert_allclose(np.column_stack([pts @ e, pts @ s]), xy, atol=1e-9)
            np.testing.assert_allclose(pts @ mid, np.sqrt(R**2 - (xy**2).sum(axis=1)), atol=1e-9)


def test_chart_x_axis_points_to_the_first_vertex():
    s = make_solid("icosidodecahedron", A_EDGE)
    for f in (0, 7, 20):
        q = face_chart(s, f).forward(s.vertices[list(s.faces[f])])
        assert q[0, 0] > 0 and abs(q[0, 1]) < 1e-9 * A_EDGE
        assert np.all(np.abs(q[1:, 1]) > 1e-3 * A_EDGE)  # no other vertex on the x axis of a 3- or 5-gon


# --- the planar configuration does not dock -------------------------------------------------------------------

def _kabsch_depth(male: np.ndarray, slot: np.ndarray) -> float:
    """Largest distance outside `slot` of the male outline after scipy's best proper rotation plus translation."""
    from scipy.spatial.transform import Rotation

    target = slot[::-1]
    pad = np.zeros((len(male), 1))
    a = np.hstack([target - target.mean(axis=0), pad])
    b = np.hstack([male - male.mean(axis=0), pad])
    rot, _ = Rotation.align_vectors(a, b)
    moved = rot.apply(b)[:, :2] + target.mean(axis=0)
    poly = Polygon(slot)
    return max((poly.exterior.distance(Point(x)) for x in moved if not poly.contains(Point(x))), default=0.0)


@pytest.mark.parametrize("name", ["cube", "tetrahedron", "icosahedron"])
def test_planar_tab_misfit_against_the_charts_by_hand(name):
    """A male tab's bottom corners and its neighbour's slot corners are the same sphere points; their distance in
    each module's own chart, by the law of cosines, gives the widths and the excess that planar_tab_misfit reports
    (every directed edge of a Platonic solid is equivalent, so one edge gives the maximum)."""
    solid = make_solid(name, A_EDGE)
    topo = build_topology(solid, JigsawCurve(A_EDGE))
    m = topo.modules[0]
    nb, nb_slot = m.neighbours[0]
    bottom_excess, neck_excess, depth = [], [], []
    for f in (f for f in m.features if f.slot == 0 and f.kind == "male"):
        corners = {k: on_sphere(solid, 0, 0, v) for k, v in sketch_corners(topo.curve, f.k).items()}
        mine = {k: chart_distance(solid, 0, p) for k, p in corners.items()}
        theirs = {k: chart_distance(solid, nb, p) for k, p in corners.items()}
        assert f.bottom_width == pytest.approx(mine["bottom"], rel=1e-9)
        assert f.neck_width == pytest.approx(mine["neck"], rel=1e-9)
        (g,) = [g for g in topo.modules[nb].features if g.slot == nb_slot and g.k == 2 * topo.curve.n + 1 - f.k]
        assert g.bottom_width == pytest.approx(theirs["bottom"], rel=1e-9)
        bottom_excess.append(mine["bottom"] - theirs["bottom"])
        neck_excess.append(mine["neck"] - theirs["neck"])
        depth.append(_kabsch_depth(f.outline, g.outline))
    misfit = planar_tab_misfit(topo)
    assert misfit["bottom_width_excess_mm"] == pytest.approx(max(bottom_excess), rel=1e-6)
    assert misfit["neck_width_excess_mm"] == pytest.approx(max(neck_excess), rel=1e-6)
    assert misfit["penetration_mm"] == pytest.approx(max(depth), rel=1e-6)
    # Not complements: the tab's wide end is wider than the slot's, and it does not go in.
    assert max(bottom_excess) > 0.5 and max(depth) > 0.5


def test_planar_tab_misfit_is_zero_without_tabs():
    topo = build_topology(make_solid("cube", A_EDGE), SinusoidalCurve(A_EDGE))
    assert planar_tab_misfit(topo) == {"bottom_width_excess_mm": 0.0, "neck_width_excess_mm": 0.0,
                                       "penetration_mm": 0.0, "worst": None}


# --- coverage, outline checks and guards ----------------------------------------------------------------------

def test_coverage_error_sees_what_the_area_sum_does_not():
    bad = JigsawCurve(A_EDGE, A=0.05, C=0.5, theta=85.0, **COARSE)  # self-intersecting modules
    topo = build_topology(make_solid("cube", A_EDGE), bad, check=False)
    assert sphere_area_rel_error(topo) < 1e-9  # the signed areas still sum to the sphere's
    assert sphere_coverage_error(topo, samples=4000) > 0
    assert sphere_coverage_error(coarse_topology("cube"), samples=4000) == 0.0


def _area_outside(topo, kind):
    """Largest fraction of a `kind` tab's area on the wrong side of its module's outline (shapely)."""
    worst = 0.0
    for m in topo.modules:
        body = m.polygon
        for f in (f for f in m.features if f.kind == kind):
            tab = Polygon(f.outline)
            wrong = tab.difference(body) if kind == "male" else tab.intersection(body)
            worst = max(worst, wrong.area / tab.area)
    return worst


def test_male_tab_cut_by_the_next_limbs_slot_is_rejected():
    """The review's case: the icosahedron's outline is simple, but 11.6 mm^2 of a male tab lies outside its module."""
    solid = make_solid("icosahedron", A_EDGE)
    curve = JigsawCurve(A_EDGE, A=0.1, C=0.35, theta=85.0, n=2)
    assert _area_outside(build_topology(solid, curve, check=False), "male") > 1e-3
    with pytest.raises(ParameterError) as err:
        build_topology(solid, curve)
    msg = str(err.value)
    assert msg.startswith("curve parameters = {'A': 0.1, 'C': 0.35, 'theta': 85.0, 'n': 2}")
    assert "male tabs lie inside their module" in msg and "outside its module" in msg


@pytest.mark.parametrize("name", SOLIDS)
def test_default_parameters_pass_the_outline_checks_on_every_solid(name):
    topo = build_topology(make_solid(name, A_EDGE), JigsawCurve(A_EDGE))  # check=True: would raise
    assert _area_outside(topo, "male") < 1e-6 and _area_outside(topo, "female") < 1e-6


@pytest.mark.parametrize("name", SOLIDS)
def test_the_modules_of_one_kind_are_congruent_so_one_of_each_is_checked(name):
    """`build_topology` checks the first module of each kind only: each kind's planar outlines have one area,
    one perimeter, one validity and the same tabs' wrong-side areas, also for parameters that fail the check."""
    def wrong_side(m):
        if not m.polygon.is_valid:  # a self-intersecting outline, refused before the tabs are looked at
            return [np.nan] * len(m.features)
        return sorted(Polygon(f.outline).difference(m.polygon).area for f in m.features)

    for curve in (JigsawCurve(A_EDGE), JigsawCurve(A_EDGE, A=0.1, C=0.35, theta=85.0, n=2)):
        topo = build_topology(make_solid(name, A_EDGE), curve, check=False)
        for n in {m.n_limbs for m in topo.modules}:
            kind = [m for m in topo.modules if m.n_limbs == n]
            for measure in (lambda m: m.polygon.area, lambda m: m.polygon.length, lambda m: m.polygon.is_valid,
                            wrong_side):
                np.testing.assert_allclose([measure(m) for m in kind], [measure(kind[0])] * len(kind),
                                           rtol=1e-9, atol=1e-9 * A_EDGE**2)


def test_edge_points_refuses_an_unknown_configuration(cube):
    m = cube.modules[0]
    assert m.edge_points(1, "planar").shape[1] == 2 and m.edge_points(1, "spherical").shape[1] == 3
    with pytest.raises(ParameterError, match=r"config = 'sphere' is invalid; valid range: 'spherical' or 'planar'"):
        m.edge_points(1, config="sphere")


@pytest.mark.parametrize("cls, kwargs", [
    (JigsawCurve, dict(sine_samples=10.5)), (JigsawCurve, dict(sine_samples=1)), (JigsawCurve, dict(sine_samples=True)),
    (JigsawCurve, dict(ds=1e-9)), (JigsawCurve, dict(ds=-1.0)), (JigsawCurve, dict(ds=math.inf)),
    (SinusoidalCurve, dict(samples=201.0)), (SinusoidalCurve, dict(samples=4)), (SinusoidalCurve, dict(samples=1))])
def test_bad_sampling_parameters_name_the_parameter_value_and_range(cls, kwargs):
    ((name, value),) = kwargs.items()
    with pytest.raises(ParameterError) as err:
        cls(A_EDGE, **kwargs)
    assert str(err.value).startswith(f"{name} = {value!r} is invalid; valid range: ")
    if name == "ds":
        assert "[0.0015, inf) mm" in str(err.value)  # 1e-5 a for a = 150


def test_smallest_spacing_and_integer_counts_are_accepted():
    assert len(JigsawCurve(1.0, ds=1e-5).polyline()) > 1e5
    assert len(JigsawCurve(A_EDGE, sine_samples=np.int64(7)).polyline()) > 0
    assert len(SinusoidalCurve(A_EDGE, samples=np.int32(5)).polyline()) == 5


def test_curve_outside_the_spheres_disc_is_refused():
    """A = 1 puts the sine ends at (+-3a/8, -+a/2), 0.625 a from the midpoint: outside the tetrahedron's disc."""
    with pytest.raises(ParameterError, match=r"curve extent = 0\.6\d+ is invalid; valid range: \[0, R\)"):
        build_topology(make_solid("tetrahedron", 1.0), JigsawCurve(1.0, A=1.0, C=0.05, theta=85.0))


def test_curve_and_solid_edge_must_agree():
    with pytest.raises(ParameterError, match=r"curve\.edge = 100\.0 is invalid; valid range: equal to the solid"):
        build_topology(make_solid("cube", A_EDGE), JigsawCurve(100.0))


def test_zero_edge_is_refused():
    with pytest.raises(ParameterError, match=r"edge = 0.0 is invalid; valid range: \(0.0, inf\)"):
        make_solid("cube", 0.0)
