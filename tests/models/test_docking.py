"""The docking mechanism's forward model (issue 4): geometry, Eq. 4, Eq. 6, the localized-load claim."""

import functools
from dataclasses import replace

import numpy as np
import pytest
import shapely

import fem
from fem import NeoHookean
from models.docking import (REVISION, DockingParams, _interpolate, coarse, contact_potentials, current_changes,
                            current_spread, evaluate, marker_spread, mesh_mechanism, mesh_spread, model_record,
                            objective, pair_clearances, params_from_record, sampled, simulate, states, wire_spread,
                            WIRE_TOLERANCE)
from models.lattice import Design, DesignError
from models.mechanism import POSITIONS, MechanismParams, TopologyParams, build_mechanism, male_tab, reentrant_corners
from models.errors import ParameterError

pytestmark = pytest.mark.heavy(seconds=200)

COARSE = coarse()  # linear triangles at 0.8 mm: fast enough for the suite; the default is tested below


@functools.cache
def solved(position, load="sma", params=COARSE):
    """The uniform design, solved once per position, load and parameters for the tests that share it."""
    return simulate(Design.uniform(), position, replace(params, load=load))


@pytest.mark.parametrize("position", POSITIONS)
def test_the_lattice_sits_inside_the_tab_with_a_shell_all_round(position):
    mech = build_mechanism(Design.uniform(), position)
    tab = mech.tab.polygon
    assert tab.contains(mech.lattice_box)
    assert mech.region.geom_type == "Polygon" and mech.region.is_valid
    gap = tab.exterior.distance(mech.lattice_box.exterior)
    assert gap >= MechanismParams().min_side_shell - 1e-9
    # the six interface points: three per side, at the row junctions, on the box's sides
    x0, _, x1, _ = mech.lattice_box.bounds
    assert np.allclose(mech.markers[:3, 0], x0) and np.allclose(mech.markers[3:, 0], x1)
    assert all(mech.region.buffer(1e-9).contains(shapely.Point(p)) for p in mech.markers)


@pytest.mark.parametrize("position", POSITIONS)
def test_every_mesh_holds_the_same_rigid_patches(position):
    # A patch used to end at the last node that happened to lie on it (0.1 mm short on one mesh and
    # not on the next), and at 0.1 A the markers moved by more on each halving of the element size.
    mech = build_mechanism(Design.uniform(), position)
    outline = np.asarray(mech.region.exterior.coords)
    # the patch ends are vertices of the outline, with no other vertex within 0.15 mm (an edge that short
    # would sit inside the contact barrier), and the outline stays the tab's to a micrometre
    assert mech.tab.polygon.exterior.hausdorff_distance(mech.region.exterior) < 1e-3
    for line in (line for pair in mech.patches for line in pair):
        assert line.length == pytest.approx(MechanismParams().patch_length, rel=1e-9)
        for end in (line.coords[0], line.coords[-1]):
            gap = np.sort(np.linalg.norm(outline[:-1] - end, axis=1))
            assert gap[0] < 1e-12 and gap[1] >= 0.15
    for size in (0.8, 0.4, 0.2):
        mesh = mesh_mechanism(mech, size)
        for i, pair in enumerate(mech.patches):
            for side, line in zip(("left", "right"), pair):
                span = [line.project(shapely.Point(p)) for p in mesh.points[mesh.nodes(f"wire{i}_{side}")]]
                assert min(span) < 1e-9 and max(span) > line.length - 1e-9, (size, i, side)


def test_reentrant_corners_are_the_vertices_where_the_material_angle_exceeds_180():
    ell = shapely.Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])  # one corner of 270 degrees
    assert reentrant_corners(ell).tolist() == [[1.0, 1.0]]
    assert reentrant_corners(shapely.Polygon(ell.exterior.coords[::-1])).tolist() == [[1.0, 1.0]]  # either winding
    frame = shapely.box(0, 0, 3, 3).difference(shapely.box(1, 1, 2, 2))  # a hole's corners are 270 in the material
    assert sorted(map(tuple, reentrant_corners(frame))) == [(1, 1), (1, 2), (2, 1), (2, 2)]
    # a bevel of the lattice's void tips gives two corners of 243 degrees; the tab's outline, sampled, none
    mech = build_mechanism(Design.uniform(), "lower")
    corners = reentrant_corners(mech.region)
    assert len(corners) > 0 and all(mech.lattice_box.buffer(1e-9).contains(shapely.Point(p)) for p in corners)


def test_a_graded_mesh_is_finer_at_the_singular_points_only():
    mech = build_mechanism(Design.uniform(), "upper")
    uniform, graded = mesh_mechanism(mech, 0.8), mesh_mechanism(mech, 0.8, corner_size=0.25)
    assert 2 * uniform.n_nodes < graded.n_nodes < 4 * uniform.n_nodes
    end = mech.patches[0][0].coords[0]
    for mesh, low, high in ((graded, 0.0, 0.3), (uniform, 0.3, 1.2)):
        cen = mesh.points[mesh.corners].mean(axis=1)
        near = mesh.corners[np.linalg.norm(cen - end, axis=1) < 0.3]  # the elements at a patch end
        longest = np.linalg.norm(mesh.points[near] - mesh.points[near][:, [1, 2, 0]], axis=2).max()
        assert low < longest < high, (longest, low, high)
    with pytest.raises(ParameterError, match="corner_size = 0"):
        DockingParams(corner_size=0.0)


def test_upper_and_lower_tabs_differ_and_open_outward():
    up, low = male_tab("upper"), male_tab("lower")
    assert not np.allclose(up.side_angles, low.side_angles, atol=0.5)
    for tab in (up, low):
        assert np.allclose(tab.neck[:, 1], 0.0, atol=1e-9)
        assert (tab.tip[1, 0] - tab.tip[0, 0]) > (tab.neck[1, 0] - tab.neck[0, 0])  # a dovetail: wider at its end
        assert all(0 < a < 90 for a in tab.side_angles)


def test_u_des_turns_both_sides_vertical():
    mech = build_mechanism(Design.uniform(), "upper")
    left, right = mech.tab.side_angles
    h = mech.markers[:3, 1]
    np.testing.assert_allclose(mech.u_des[:3], h / np.tan(np.radians(left)))
    np.testing.assert_allclose(mech.u_des[3:], -h / np.tan(np.radians(right)))
    # moving every point of the left side by u_des(y) puts it on the vertical through the neck corner
    side = mech.tab.side("left")
    moved = side[:, 0] + side[:, 1] / np.tan(np.radians(left))
    assert np.ptp(moved) < 0.05 * np.ptp(side[:, 0])


def test_objective_is_zero_at_u_des_and_falls_as_the_sides_approach_vertical():
    mech = build_mechanism(Design.uniform(), "lower")
    assert objective(mech.u_des, mech.u_des) == 0.0
    values = [objective(alpha * mech.u_des, mech.u_des) for alpha in np.linspace(0, 1, 6)]
    assert all(a > b for a, b in zip(values, values[1:]))
    assert values[0] == pytest.approx(np.sum(mech.u_des**2))


def test_marker_spread_is_the_largest_mean_distance_at_the_markers():
    from types import SimpleNamespace

    rng = np.random.default_rng(0)
    ref = rng.normal(size=(6, 2))
    moved = ref.copy()
    moved[:3] += [0.3, 0.4]  # three of the six markers move by 0.5 mm: a mean of 0.25 mm
    sims = [SimpleNamespace(marker_u=u) for u in (ref, ref + [0.0, 0.1], moved)]
    assert marker_spread(sims[:1]) == 0.0
    assert marker_spread(sims) == pytest.approx(0.25, rel=1e-12)
    # from the moved one: the shifted reference is 0.3 sqrt(2) mm away at three markers and 0.1 at three
    assert marker_spread(sims, default=2) == pytest.approx((0.3 * np.sqrt(2) + 0.1) / 2, rel=1e-12)


def test_states_group_solves_whose_markers_are_chained_within_the_separation():
    rng = np.random.default_rng(1)
    base = rng.normal(size=(6, 2))
    other = base + [0.6, 0.0]  # every marker 0.6 mm away: another state
    markers = [state + rng.uniform(-0.01, 0.01, size=(6, 2)) for state in (base, other, base, other, base)]
    assert states(markers) == [[0, 2, 4], [1, 3]]
    assert states(markers, separation=1.0) == [[0, 1, 2, 3, 4]]
    # Single linkage: steps of 0.1 mm join a chain whose ends are 0.4 mm apart, one state.
    assert states([base + [0.1 * k, 0.0] for k in range(5)]) == [[0, 1, 2, 3, 4]]
    assert states([base]) == [[0]]
    with pytest.raises(ParameterError, match=r"markers = \(1, 5, 2\) is invalid.*\(solves >= 1, 6, 2\)"):
        states([base[:5]])
    with pytest.raises(ParameterError, match="separation = 0"):
        states(markers, separation=0)


def test_marker_interpolation_is_exact_for_linear_fields():
    mech = build_mechanism(Design.uniform(), "upper")
    mesh = mesh_mechanism(mech, 0.8)
    a = np.array([[0.3, -0.1], [0.02, 0.5]])
    field = mesh.points @ a.T + [0.7, -0.2]
    np.testing.assert_allclose(_interpolate(mesh, field, mech.markers), mech.markers @ a.T + [0.7, -0.2], atol=1e-12)


@pytest.mark.parametrize("x, constraint", [
    ([5, 5, 6, 5, 5, 5, 5, 5], "sum of heights"),
    ([5, 5, 5, 3, 5.5, 5.5, 5.5, 5.5], "bounds of widths"),
])
def test_infeasible_designs_are_rejected_with_the_constraint(x, constraint):
    out = evaluate(x, "upper", COARSE)
    assert out["objective"] is None and out["status"].startswith("invalid") and constraint in out["status"]
    with pytest.raises(DesignError, match=constraint):
        simulate(Design.from_vector(x), "upper", COARSE)


def test_unknown_position_is_rejected():
    with pytest.raises(ParameterError, match="position = 'middle'"):
        simulate(Design.uniform(), "middle", COARSE)


@pytest.mark.parametrize("position", POSITIONS)
def test_uniform_design_solves_and_narrows_the_tab(position):
    sim = solved(position)
    assert sim.result.converged
    undeformed = np.ptp(sim.mechanism.tab.outline[:, 0])
    assert sim.max_width < undeformed - 2.0  # mm: the SMA pulls the free end in
    out = evaluate(Design.uniform().vector, position, COARSE)
    assert out["status"] == "ok" and out["objective"] == pytest.approx(sim.objective)
    assert out["dofs"] == 2 * sim.mesh.n_nodes


@pytest.mark.parametrize("position", POSITIONS)
def test_localized_sma_force_narrows_the_tab_far_more_than_the_same_force_spread(position):
    """Paper section I/III: the structure buckles under localized forces and barely deforms under distributed ones.

    Measured as the change of the tab's largest width (what undocking needs), at the default resolution with
    the paper's self-contact friction (2026-12-22, model revision 5, the spread force as the sides' consistent
    load): the SMA narrows it by 6.41 mm (upper) and 8.03 mm (lower); the same total force spread over the
    sides changes it by 1.55 and 1.79 mm, and outward (the free-end corners flare while the sides bow in):
    ratios 4.1 and 4.5. (2026-12-18, with the spread force lumped at the quadratic sides' nodes: 6.38 / 1.04
    and 8.02 / 1.78 mm, ratios 6.1 and 4.5; frictionless 7.6 and 4.4; with contact on the corner chords
    12.0 and 4.4.)
    """
    sma, spread = solved(position, params=DockingParams()), solved(position, "distributed", DockingParams())
    assert sma.result.converged and spread.result.converged
    undeformed = np.ptp(sma.mechanism.tab.outline[:, 0])
    narrowing_sma, change_spread = undeformed - sma.max_width, abs(undeformed - spread.max_width)
    assert narrowing_sma > 4.0  # mm
    assert narrowing_sma > 2.5 * change_spread, (narrowing_sma, change_spread)


def test_the_crushed_lower_lattice_overlaps_nowhere_and_folds_no_element_at_its_corners():
    """The most deformed state of the suite: the uniform lower design at the default 0.5 A, past its cascade.

    Checked with shapely, not with the solver's own (ipctk) collision test: no two segments of the contact
    polyline (through every boundary node, `Mesh.boundary_edges`) cross, and det F > 0 at every element's
    quadrature points and corners. Measured (2026-12-18): det F >= 0.50 at the quadrature points, >= 0.46 at
    the corners and >= 0.0009 at the side midpoints. What the test does not cover: the curved sides
    themselves, sampled at nine points each, cross in 9 places, where a side's quarter point stands off its
    half-side by up to 0.05 mm. With contact on the corner chords instead (`contact_mid_nodes=False`) the
    mid nodes stood off the chords by up to 0.34 mm and the polyline through them crossed in 79 places
    (docs/docking.md).
    """
    from fem import elements

    sim = solved("lower", params=DockingParams())
    assert sim.result.converged and sim.result.stats["stabilized_steps"] >= 1  # it snapped
    mesh, x = sim.mesh, sim.mesh.points + sim.result.displacement
    segments = np.asarray(mesh.boundary_edges)  # two per curved side, through its mid node
    lines = [shapely.LineString(x[e]) for e in segments]
    left, right = shapely.STRtree(lines).query(lines, predicate="intersects")
    assert not [(i, j) for i, j in zip(left, right) if i < j and not set(segments[i]) & set(segments[j])]
    grad_lam, _ = elements.barycentric_gradients(mesh)
    for lam in (elements.quadrature(mesh.order)[0], np.eye(3)):
        d = elements.barycentric_derivatives(mesh.order, lam)  # (points, nodes, 3)
        f = np.einsum("mae,mpad->mped", x[mesh.triangles], np.einsum("pai,mid->mpad", d, grad_lam))
        assert np.linalg.det(f).min() > 0.0


@pytest.mark.parametrize("position", POSITIONS)
def test_the_actuated_tab_moves_the_way_eq4_and_eq6_score_it(position):
    sim = solved(position)
    mech, u = sim.mechanism, sim.result.displacement
    # Eq. 4: the wires pull each side inward, toward u_des (left +x, right -x), which lowers the objective
    # well below its value at rest, sum u_des^2 (measured: 17.4 against 49.4 mm^2 upper, 27.7 against 75.0 lower)
    assert np.array_equal(np.sign(sim.marker_u[:, 0]), np.sign(mech.u_des))
    assert sim.objective < 0.5 * objective(np.zeros(len(mech.u_des)), mech.u_des)
    # Eq. 6's corners: the free end's, interpolated at their reference points rather than taken from the
    # nearest node, both move inward (measured 0.88 / 1.33 mm upper, 0.50 / 2.13 mm lower)
    tips = fem.interpolate(sim.mesh, u, np.asarray(mech.tab.tip), tolerance=1e-6)
    np.testing.assert_allclose(sim.tip_inward, [tips[0, 0], -tips[1, 0]], rtol=0, atol=1e-9)
    assert np.all(sim.tip_inward > 0.3)
    # the width is the deformed boundary's extent; at rest the clearance is the undeformed interference
    # (neck minus head), and actuation gains at least the narrowing, at most that plus the corners' motion
    boundary = np.unique(np.asarray(sim.mesh.boundary_edges))
    assert sim.max_width == pytest.approx(np.ptp(sim.mesh.points[boundary, 0] + u[boundary, 0]), abs=1e-9)
    rest = simulate(Design.uniform(), position, replace(COARSE, current=0.0))
    undeformed = np.ptp(mech.tab.outline[:, 0])
    assert rest.clearance == pytest.approx(mech.tab.female_neck_width - undeformed, abs=1e-9) and rest.clearance < 0
    gained, narrowing = sim.clearance - rest.clearance, undeformed - sim.max_width
    assert narrowing - 1e-9 <= gained <= narrowing + sim.tip_inward.sum() + 1e-9


def test_pair_clearances_follow_eq6():
    up, low = solved("upper"), solved("lower")
    c = pair_clearances(up, low)
    assert c["upper_into_lower_mm"] == pytest.approx(
        up.mechanism.tab.female_neck_width + low.tip_inward[1] + up.tip_inward[0] - up.max_width)
    assert c["lower_into_upper_mm"] == pytest.approx(
        low.mechanism.tab.female_neck_width + up.tip_inward[1] - low.max_width)
    # without actuation no tab fits its slot: the clearance is the undeformed interference
    assert up.mechanism.tab.female_neck_width < np.ptp(up.mechanism.tab.outline[:, 0])


def test_a_wire_offset_moves_only_that_anchor_along_the_side_and_lengthens_the_wire_by_its_tilt():
    level = build_mechanism(Design.uniform(), "upper")
    tilted = build_mechanism(Design.uniform(), "upper", MechanismParams(wire_offsets=((0.0, 0.0), (0.3, 0.0))))
    assert np.array_equal(tilted.wire_ends[0], level.wire_ends[0]) and np.array_equal(tilted.wire_ends[1, 1],
                                                                                      level.wire_ends[1, 1])
    left = tilted.wire_ends[1, 0]
    assert left[1] == pytest.approx(level.wire_y[1] + 0.3, abs=1e-12)
    assert tilted.tab.polygon.exterior.distance(shapely.Point(left)) < 1e-9  # still on the tab's side
    # the side leans outward going up, so the raised anchor sits further out; the wire spans the tilted chord
    assert left[0] < level.wire_ends[1, 0, 0]
    assert tilted.wire_lengths[1] == pytest.approx(np.hypot(*(tilted.wire_ends[1, 1] - left)), rel=1e-12)
    patch = tilted.patches[1][0]
    assert patch.length == pytest.approx(MechanismParams().patch_length, rel=1e-9)
    assert patch.interpolate(0.5, normalized=True).distance(shapely.Point(left)) < 1e-9
    assert np.array_equal(build_mechanism(Design.uniform(), "upper",
                                          MechanismParams(wire_offsets=((0, 0), (0, 0)))).wire_ends, level.wire_ends)
    # any sequence of pairs is taken, and kept as tuples of floats (hashable, equal to the same given as tuples)
    assert MechanismParams(wire_offsets=[[0, 0], [0.3, 0]]) == MechanismParams(wire_offsets=((0.0, 0.0), (0.3, 0.0)))
    assert hash(MechanismParams(wire_offsets=np.array([[0, 0], [0.3, 0]]))) == hash(
        MechanismParams(wire_offsets=((0.0, 0.0), (0.3, 0.0))))


@pytest.mark.parametrize("offsets, match", [(((0.3, 0.0),), "2 finite"), (((0, 0), (0, float("nan"))), "2 finite"),
                                            (((0, 0), (0.3,)), "2 finite"), ("up", "2 finite"),
                                            (((0, 0), (30.0, 0)), "anchors within")])
def test_bad_wire_offsets_are_rejected_with_the_input_and_its_range(offsets, match):
    with pytest.raises(ParameterError, match="wire_offsets") as err:
        build_mechanism(Design.uniform(), "upper", MechanismParams(wire_offsets=offsets))
    assert match in str(err.value)


@pytest.mark.parametrize("params, match", [
    (dict(shell=-3.0), r"shell = -3.0 is invalid; valid range: \(0.0, inf\)"),
    (dict(patch_length=-1.0), r"patch_length = -1.0 is invalid"),
    (dict(wire_heights=(0.35, 1.2)), r"wire_heights = \(0.35, 1.2\) is invalid; valid range: one or more fractions"),
])
def test_bad_mechanism_params_are_rejected_naming_themselves(params, match):
    with pytest.raises(ParameterError, match=match):
        MechanismParams(**params)


def test_a_model_record_read_back_from_json_rebuilds_the_parameters_and_refuses_another_revision():
    import json

    params = DockingParams(current=0.3, steps=20, corner_size=0.25, friction=0.5, slip_length=0.004,
                           wire_gains=(1.1, 0.9),
                           material=NeoHookean(c10=0.1, plane="strain", d1=0.5),
                           mechanism=MechanismParams(wire_offsets=((0.0, 0.0), (0.3, -0.1)), shell=1.2,
                                                     topology=TopologyParams(edge=200.0)))
    record = json.loads(json.dumps(model_record(params)))
    assert record["mechanism"]["wire_offsets"] == [[0.0, 0.0], [0.3, -0.1]] and record["material_model"] == "NeoHookean"
    assert params_from_record(record) == params and params_from_record(record) != DockingParams()
    with pytest.raises(ParameterError, match=f"revision = {REVISION - 1} is invalid"):
        params_from_record({**record, "revision": REVISION - 1})
    with pytest.raises(ParameterError, match="unexpected keyword argument 'mesh'"):
        params_from_record({**record, "mesh": 0.4})


def test_a_lattice_that_does_not_fit_the_tab_is_rejected():
    small = MechanismParams(topology=TopologyParams(edge=150.0))
    with pytest.raises(ParameterError, match="lattice"):
        build_mechanism(Design.uniform(), "upper", small)


def test_a_solve_started_from_a_solution_keeps_it_and_one_from_another_mesh_finds_the_equilibrium_there():
    # Frictionless (friction's slip history is not carried over), and at 0.3 A, short of any snap-through.
    frictionless = replace(COARSE, friction=0.0, current=0.3)
    sim = simulate(Design.uniform(), "upper", frictionless)
    again = simulate(Design.uniform(), "upper", frictionless, start=sim)
    assert again.result.converged and np.array_equal(again.result.times, [1.0, 1.0])
    # An equilibrium is its own nearest one: the restart stays there.
    np.testing.assert_allclose(again.result.displacement, sim.result.displacement, atol=1e-6)
    # From the 0.8 mm mesh onto a 0.6 mm one, against that mesh's own ramp: with no snap-through on the
    # way, one equilibrium.
    finer = replace(frictionless, mesh_size=0.6)
    ramp, mapped = simulate(Design.uniform(), "upper", finer), simulate(Design.uniform(), "upper", finer, start=sim)
    assert ramp.result.converged and mapped.result.converged and ramp.result.stats["stabilized_steps"] == 0
    assert mapped.objective == pytest.approx(ramp.objective, rel=1e-4)
    assert abs(mapped.objective - sim.objective) > 1e-3 * sim.objective  # the finer mesh's, not the start's
    with pytest.raises(ParameterError, match="start"):
        simulate(Design.uniform(), "lower", frictionless, start=sim)


def test_a_solve_that_stops_short_exits_1_and_reports_nothing_of_the_full_current(tmp_path, capsys, monkeypatch):
    # A budget too short for one Newton iteration: the solve stops at t = 0. What it reached is written, but
    # the numbers of the last load step are null and the exit code tells a script it failed.
    import json

    import fem
    from puzzlebot.cli import main

    real = fem.solve
    monkeypatch.setattr(fem, "solve", lambda model, loads, potentials=(), options=fem.SolverOptions(), initial=None:
                        real(model, loads, potentials, replace(options, max_seconds=1e-6), initial))
    assert main(["simulate", "--position", "upper", "--mesh-size", "1.6", "--out", str(tmp_path), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["converged"] is False and out["status"].startswith("failed: time budget")
    assert out["objective"] is None and out["clearance_mm"] is None and out["max_tab_width_mm"] is None
    assert json.loads((tmp_path / "simulate_upper.json").read_text())["converged"] is False


def test_simulate_cli_contract_and_its_spreads(tmp_path, capsys):
    import json

    from puzzlebot.cli import main

    out = tmp_path / "sim"
    assert main(["simulate", "--position", "upper", "--design", "5,5,5:5,5,5,5,5", "--current", "0.5",
                 "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {"objective", "clearance_mm", "max_tab_width_mm", "converged", "seconds", "dofs"} <= set(res)
    assert res["converged"] and res["objective"] > 0 and res["dofs"] > 10_000  # the default resolution
    # The crushed state's corners are nearly or just folded: here a few elements dip to det F = -0.0038
    # between their quadrature points, which the solver's inversion check does not see (docs/docking.md, "A
    # fold between quadrature points"); which crushed state a machine reaches is its draw, so the bound is
    # loose. Short of the snap, below, nothing comes close.
    assert res["min_det_f"] < 0.1
    assert (out / "mechanism_upper.png").stat().st_size > 0 and (out / "mechanism_upper.vtu").stat().st_size > 0
    # the result file names the model that made it, and rebuilds it
    saved = json.loads((out / "simulate_upper.json").read_text())
    assert saved["model"]["revision"] == REVISION and params_from_record(saved["model"]) == DockingParams()
    # ... and the machine and libraries: past a snap, one solve is one machine's draw (docs/docking.md)
    import warp

    assert saved["software"]["packages"]["warp-lang"] == warp.__version__ and saved["software"]["cpu"]
    # Short of any snap-through the objective is smooth in the element size: 40.976 / 40.980 / 40.993 mm^2
    # at 0.78 / 0.80 / 0.82 mm for the lower position at 0.3 A (0.04 %; 2.3 % at 0.5 A, through a cascade),
    # and in the current: a millionth of it moves the objective by about a millionth (percents at 0.5 A).
    assert main(["simulate", "--position", "lower", "--current", "0.3", "--mesh-spread", "--current-spread",
                 "--wire-spread", "--samples", "3", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert params_from_record(res["model"]) == DockingParams(current=0.3)
    assert res["min_det_f"] > 0.3
    assert len(res["wire_spread_offsets_mm"]) == 9 and res["wire_spread_objectives"][0] == res["objective"]
    # A 0.3 mm move of one wire anchor moves it by far more than the mesh or the current do: 12.4 %, 0.133 mm
    # at the markers (38.47-43.50 mm^2 about 40.53), still one state.
    assert 0.05 < res["wire_spread"] < 0.2 and res["wire_spread_states"] == [list(range(9))]
    assert res["mesh_spread_sizes_mm"] == pytest.approx([0.78, 0.8, 0.82])
    assert res["mesh_spread_objectives"][1] == pytest.approx(res["objective"])
    assert 0 < res["mesh_spread"] < 0.005, res["mesh_spread_objectives"]
    assert 0 < res["mesh_spread_marker_mm"] < 0.005  # mm, a mean over the six markers: 0.6 um measured
    assert res["mesh_spread_states"] == [[0, 1, 2]]
    assert res["current_spread_currents_a"] == pytest.approx([0.3 * (1 - 1e-6), 0.3, 0.3 * (1 + 1e-6)], rel=1e-12)
    assert res["current_spread_objectives"][1] == res["objective"]
    assert 0 < res["current_spread"] < 1e-5, res["current_spread_objectives"]
    assert 0 < res["current_spread_marker_mm"] < 1e-4  # 1e-6 mm measured
    assert res["current_spread_states"] == [[0, 1, 2]]
    # Sampled within 0.1 % of the current: there the mean is the nominal objective to within 0.1 %.
    assert res["sampled_objectives"][0] == res["objective"] and len(res["sampled_currents_a"]) == 3
    assert res["sampled_objective"] == pytest.approx(res["objective"], rel=1e-3)
    assert 0 < res["sampled_objective_sem"] < 1e-3 * res["objective"]
    # one state: the three samples' markers within 1e-3 mm of each other
    assert [s["samples"] for s in res["sampled_states"]] == [[0, 1, 2]] and res["sampled_states"][0]["share"] == 1
    assert 0 < res["sampled_marker_spread_mm"] < 1e-3
    assert main(["simulate", "--position", "lower", "--samples", "0", "--out", str(out)]) == 2
    assert "samples = 0 is invalid; valid range: an integer in [1, inf)" in capsys.readouterr().err
    assert main(["simulate", "--position", "lower", "--mesh-size", "-1", "--out", str(out)]) == 2
    assert "mesh_size" in capsys.readouterr().err
    assert main(["simulate", "--position", "lower", "--corner-size", "1.5", "--out", str(out)]) == 2
    assert "corner_size = 1.5 is invalid; valid range: (0, 1] or None" in capsys.readouterr().err
    assert main(["simulate", "--position", "lower", "--steps", "0", "--out", str(out)]) == 2
    assert "steps = 0 is invalid; valid range: an integer in [1, inf)" in capsys.readouterr().err
    from puzzlebot.cli import build_parser
    from puzzlebot.commands.simulate import params_from_args

    mesh = mesh_mechanism(build_mechanism(Design.uniform(), "upper"), DockingParams.mesh_size)
    for flag, polyline in (([], mesh.boundary_edges), (["--contact", "chords"], mesh.boundary_sides)):
        params = params_from_args(build_parser().parse_args(["simulate", *flag]))
        np.testing.assert_array_equal(contact_potentials(mesh, params)[0].boundary_edges, polyline)
    # The friction's slip length (Abaqus' elastic slip) reaches the contact; by default a hundredth of dhat.
    for flag, eps in (([], 0.01 * DockingParams.dhat), (["--slip-length", "0.004"], 0.004)):
        params = params_from_args(build_parser().parse_args(["simulate", *flag]))
        assert contact_potentials(mesh, params)[0].friction.eps == pytest.approx(eps, rel=1e-12)
    assert main(["simulate", "--slip-length", "-1", "--out", str(out)]) == 2
    assert "slip_length = -1.0 is invalid; valid range: (0, inf) mm or None" in capsys.readouterr().err
    assert params_from_args(build_parser().parse_args(["simulate", "--corner-size", "0.25"])).corner_size == 0.25
    assert params_from_args(build_parser().parse_args(["simulate", "--steps", "20"])).steps == 20
    assert params_from_args(build_parser().parse_args(["simulate"])).steps == DockingParams.steps
    tilted = params_from_args(build_parser().parse_args(["simulate", "--wire-offsets", "0,0:0.3,-0.1"]))
    assert tilted.mechanism.wire_offsets == ((0.0, 0.0), (0.3, -0.1)) and tilted.mechanism.topology == TopologyParams()
    assert params_from_args(build_parser().parse_args(["simulate"])).mechanism.wire_offsets is None
    assert main(["simulate", "--wire-offsets", "0.3", "--out", str(out)]) == 2
    assert "--wire-offsets = '0.3' is invalid" in capsys.readouterr().err
    assert main(["simulate", "--wire-offsets", "0,0:0,0:0,0", "--out", str(out)]) == 2
    assert "2 finite (left, right) pairs" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="steps = 2.5"):
        DockingParams(steps=2.5)
    with pytest.raises(ParameterError, match=r"factors = \(0.9, 1.1\).*include 1.0"):
        mesh_spread(Design.uniform(), "upper", COARSE, factors=(0.9, 1.1))
    with pytest.raises(ParameterError, match=r"changes = \(0.5,\).*\(-0.5, 0.5\) that include 0.0"):
        current_spread(Design.uniform(), "upper", COARSE, changes=(0.5,))


def test_below_the_snap_the_objective_is_smooth_in_each_wire_anchor_and_a_moved_anchor_moves_it_by_percents():
    """Coarse model, 0.3 A, short of any snap. Measured 2026-12-18: a 0.3 mm move of one anchor changes the
    lower position's objective (44.01) by 1.0-1.6 mm^2 and the upper's (26.44) by 0.3-0.8: a spread of
    6.8 / 5.9 %, 0.075 mm at the markers, one state. Each anchor's -/+ pair lies on either side of the
    level objective, as a smooth response does."""
    for position in POSITIONS:
        level = solved(position, params=replace(COARSE, current=0.3))
        spread = wire_spread(Design.uniform(), position, replace(COARSE, current=0.3), solved=level)
        offsets, objectives = np.asarray(spread["wire_offsets_mm"]), spread["objectives"]
        assert objectives[0] == level.objective and np.array_equal(offsets[0], np.zeros((2, 2)))
        # every anchor moved once each way, and nothing else
        moved = offsets[1:].reshape(-1, 4) != 0
        assert (moved.sum(axis=1) == 1).all() and sorted(np.argmax(moved, axis=1).tolist()) == [0, 0, 1, 1, 2, 2, 3, 3]
        assert sorted(np.abs(offsets[1:]).sum(axis=(1, 2)).tolist()) == pytest.approx([WIRE_TOLERANCE] * 8)
        for lower, upper in zip(objectives[1::2], objectives[2::2]):  # -offset, then +offset, of one anchor
            assert (lower - level.objective) * (upper - level.objective) < 0, objectives
        assert 0.02 < spread["relative_spread"] < 0.15 and spread["states"] == [list(range(9))]
    with pytest.raises(ParameterError, match="offset = 0 is invalid"):
        wire_spread(Design.uniform(), "upper", COARSE, offset=0)


def test_a_sampled_objective_solves_at_the_currents_it_reports_and_averages_them():
    """Short of any snap (lower, 0.3 A) the objective is smooth in the current, so the samples at
    0.3 x (1 + d), |d| <= 1e-3, lie on one line in d: a sample solved at another current than the one
    reported would leave it. Measured: slope -25.7 mm^2 per unit d, residuals 1e-6 mm^2 against a spread
    of 0.03 mm^2."""
    params = replace(COARSE, current=0.3)
    nominal = simulate(Design.uniform(), "lower", params)
    out = sampled(Design.uniform(), "lower", params, samples=4, seed=3)
    d = np.array(out["currents_a"]) / 0.3 - 1.0
    assert d[0] == 0.0 and np.all(np.abs(d) <= 1e-3) and len(set(d)) == 4
    values = np.array(out["objective_samples"])
    assert values[0] == pytest.approx(nominal.objective, rel=1e-9) == out["nominal_objective"]
    line = np.polyval(np.polyfit(d, values, 1), d)
    assert np.abs(values - line).max() < 1e-3 * np.ptp(values), (d, values)
    assert out["objective"] == pytest.approx(values.mean()) and out["status"] == "ok"
    assert out["states"] == [{"samples": [0, 1, 2, 3], "share": 1.0, "objective": pytest.approx(values.mean())}]
    assert 0 < out["objective_sem"] < 1e-3 * out["objective"]
    # The same currents for every design and call; another seed draws others.
    np.testing.assert_allclose(current_changes(4, seed=3), d, rtol=0, atol=1e-14)
    assert not np.array_equal(current_changes(4, seed=4), current_changes(4, seed=3))
    # What the optimizer calls: the same means from the design vector.
    via = evaluate(Design.uniform().vector, "lower", params, samples=4, seed=3)
    assert via["objective"] == pytest.approx(out["objective"], rel=1e-9)
    assert via["clearance_mm"] == pytest.approx(out["clearance_mm"], rel=1e-9)


def test_a_sampled_objective_fails_when_any_sample_fails(monkeypatch):
    import dataclasses

    import models.docking as docking

    real = docking.simulate

    def fail_off_nominal(design, position, params, start=None, max_seconds=None):
        sim = real(design, position, params, start, max_seconds)
        if params.current == 0.3:
            return sim
        return dataclasses.replace(sim, result=dataclasses.replace(sim.result, converged=False,
                                                                   reason="line search", failed_time=0.7))

    monkeypatch.setattr(docking, "simulate", fail_off_nominal)
    out = evaluate(Design.uniform().vector, "lower", replace(COARSE, current=0.3), samples=3)
    assert out["objective"] is None and out["converged"] is False
    assert out["status"].startswith("failed: 2 of 3 samples") and "line search at t = 0.7" in out["status"]
    assert out["nominal_objective"] > 0  # the nominal solve is kept and reported


def test_an_evaluation_past_its_time_budget_fails_with_the_reason_and_does_not_raise():
    # A budget the meshing alone uses up: the solve stops at its first iteration, one solve or several.
    for samples in (1, 3):
        out = evaluate(Design.uniform().vector, "upper", COARSE, samples=samples, max_seconds=1e-6)
        assert out["objective"] is None and out["converged"] is False
        assert "time budget at t = 0.1" in out["status"], out["status"]
    with pytest.raises(ParameterError, match=r"max_seconds = 0 .*None or \(0, inf\) s"):
        evaluate(Design.uniform().vector, "upper", COARSE, max_seconds=0)


@pytest.mark.parametrize("kwargs, match", [
    ({"samples": 0}, r"samples = 0 .*integer in \[1, inf\)"),
    ({"samples": 2.5}, r"samples = 2.5 .*integer"),
    ({"samples": 2, "tolerance": 0.5}, r"tolerance = 0.5 .*\(0, 0.5\)"),
])
def test_bad_sampling_is_rejected_with_the_input_and_its_range(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        sampled(Design.uniform(), "upper", COARSE, **kwargs)
    if "tolerance" not in kwargs:
        with pytest.raises(ParameterError, match=match):  # the caller's error, not a failed design
            evaluate(Design.uniform().vector, "upper", COARSE, **kwargs)
