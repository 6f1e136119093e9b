"""The solver's contracts: extra potentials, SMA wires on rigid patches, failures as results, bad input."""

import numpy as np
import pytest

from wall_potential import Wall  # tests/fem/wall_potential.py

from fem import (REASONS, Displacement, EdgeTraction, ElasticModel, Fixed, Gravity, LoadError, MaterialError,
                 NeoHookean, NodalForce, RigidPatch, SMAWire, SolverOptions, Yeoh, rectangle_mesh, smooth_step, solve)


def test_extra_potential_hook_stops_the_body_at_a_wall_and_balances_forces():
    mesh = rectangle_mesh(4.0, 1.0, 16, 4)
    mat = NeoHookean()
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    wall = Wall(level=-0.3, dhat=0.1, kappa=0.05)
    # Pushed down by 0.6: the 0.3 gap closes, then the block squeezes against the wall.
    res = solve(ElasticModel(mesh, mat), [Displacement(top, (0.0, -0.6))], potentials=[wall],
                options=SolverOptions(steps=6))
    assert res.converged, res.reason
    for u in res.displacements:
        assert (mesh.points[:, 1] + u[:, 1] > wall.level).all()
    x = res.positions
    assert (x[:, 1] - wall.level).min() < wall.dhat, "the block is in contact with the wall"
    load = res.reactions[-1][top, 1].sum()
    assert load < -1e-3
    assert -wall.gradient(x)[:, 1].sum() == pytest.approx(-load, rel=1e-6)
    assert res.energies[-1] == pytest.approx(res.strain_energies[-1] + wall.energy(x), rel=1e-9)
    assert wall.updates >= res.newton_iterations


class _LoggedWall(Wall):
    """The wall, logging the state of each energy evaluation."""

    def __init__(self, *args):
        super().__init__(*args)
        self.states = []

    def energy(self, x):
        self.states.append(np.array(x, copy=True))
        return super().energy(x)


def test_a_line_search_starts_from_the_potential_the_last_one_accepted():
    """An accepted trial's potential is the next line search's reference, not evaluated again: a
    potential's energy is asked twice in a row for one state only where a converged step is recorded.
    Without the reuse every Newton iteration after the first would ask twice."""
    mesh = rectangle_mesh(4.0, 1.0, 16, 4)
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    wall = _LoggedWall(-0.3, 0.1, 0.05)
    res = solve(ElasticModel(mesh, NeoHookean()), [Displacement(top, (0.0, -0.6))], potentials=[wall],
                options=SolverOptions(steps=6))
    assert res.converged, res.reason
    repeats = sum(np.array_equal(a, b) for a, b in zip(wall.states, wall.states[1:]))
    assert res.newton_iterations > 2 * len(res.times)
    assert repeats <= len(res.times), (repeats, res.newton_iterations, len(res.times))
    # Every line search still had its reference: the energies of the ramp are those of the states found.
    assert res.energies[-1] == pytest.approx(res.strain_energies[-1] + Wall.energy(wall, res.positions), rel=1e-12)


def test_sma_wire_between_rigid_patches_is_balanced_rigid_and_smoothly_ramped():
    length, height = 10.0, 2.0
    mesh = rectangle_mesh(length, height, 20, 4)
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, length))
    force = 0.05
    # The left patch is clamped; the wire pulls the free right patch towards it.
    res = solve(model, [Fixed(left), SMAWire(left, right, force)], options=SolverOptions(steps=4, rtol=1e-11))
    assert res.converged, res.reason
    for t, u, r in zip(res.times, res.displacements, res.reactions):
        ur = u[right]
        assert np.abs(ur - ur[0]).max() <= 1e-12, "the patch moves as a rigid body without rotation"
        # The strip carries the wire tension as compression: its internal force on the right patch.
        internal = model.assemble(mesh.points + u)[1][right].sum(axis=0)
        assert internal == pytest.approx([-force * smooth_step(t), 0.0], abs=1e-9 * force)
        # The wire is internal to the system: the clamp carries no net force.
        assert np.abs(r[left].sum(axis=0)).max() <= 1e-9 * force
    assert res.displacement[right[0], 0] < -0.05, "the wire shortens the strip"
    assert smooth_step(0.25) == pytest.approx(0.103515625)


def test_wire_force_acts_along_the_line_between_patch_centroids():
    mesh = rectangle_mesh(6.0, 6.0, 12, 12)
    model = ElasticModel(mesh, NeoHookean())
    a = mesh.nodes_where(lambda x, y: (x < 1.01) & (y < 1.01))
    b = mesh.nodes_where(lambda x, y: (x > 4.99) & (y > 3.99))
    res = solve(model, [RigidPatch(a), Fixed(a), SMAWire(a, b, 0.02)], options=SolverOptions(steps=2, rtol=1e-11))
    assert res.converged, res.reason
    x = res.positions
    d = x[b].mean(axis=0) - x[a].mean(axis=0)
    pull = model.assemble(x)[1][b].sum(axis=0)  # the body holds patch b against the wire
    assert np.linalg.norm(pull) == pytest.approx(0.02, rel=1e-8)
    assert pull[0] * d[1] - pull[1] * d[0] == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(d) < np.linalg.norm(mesh.points[b].mean(axis=0) - mesh.points[a].mean(axis=0))


def test_gravity_reaction_equals_weight():
    mesh = rectangle_mesh(5.0, 1.0, 10, 2)
    mat = NeoHookean()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    thickness = 3.0
    res = solve(ElasticModel(mesh, mat, thickness), [Fixed(left), Gravity()], options=SolverOptions(steps=1))
    assert res.converged, res.reason
    weight = mat.density * 5.0 * 1.0 * thickness * 9810.0
    assert res.reactions[-1][left, 1].sum() == pytest.approx(weight, rel=1e-9)


def test_a_tiny_dead_load_converges_to_the_linear_response():
    """Near the rest state the energy is tiny while each element's terms are of the shear modulus' size and
    cancel, so the line search must take the energy's round-off from those terms: with it taken from the
    energy itself, the solve under a thousandth of a mm/s^2 failed ('line search', no iteration). Far below
    any nonlinearity, the displacement scales with the load (to 1e-6, the quadratic terms' share)."""
    mesh = rectangle_mesh(25.0, 15.0, 50, 30)
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    model = ElasticModel(mesh, NeoHookean(), 10.0)
    small, tiny = (solve(model, [Fixed(bottom), Gravity((g, 0.0))], options=SolverOptions(steps=1))
                   for g in (0.981, 1e-3))
    assert small.converged and tiny.converged, (small.reason, tiny.reason)
    u_small, u_tiny = small.displacement, tiny.displacement
    assert np.abs(u_small).max() > 1e-9  # a real response
    assert np.abs(u_tiny * (0.981 / 1e-3) - u_small).max() <= 1e-6 * np.abs(u_small).max()


def test_load_beyond_the_limit_point_is_a_failed_result_not_an_exception():
    # A softening Yeoh strip (C20 < 0) has a largest nominal stress; a dead load above it has no equilibrium.
    mesh = rectangle_mesh(4.0, 1.0, 4, 1)
    mat = Yeoh(c10=0.1, c20=-0.01, c30=0.0)
    stretch = np.linspace(1, 6, 5001)
    i1 = stretch**2 + 2 / stretch
    peak = np.max(2 * (stretch - stretch**-2) * (mat.c10 + 2 * mat.c20 * (i1 - 3)))
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 4.0))
    loads = [Fixed(left, (0,)), Fixed(left[:1], (1,)), EdgeTraction(right, (2.0 * peak, 0.0))]
    res = solve(ElasticModel(mesh, mat), loads, options=SolverOptions(steps=4, max_cuts=3))
    assert not res.converged
    assert res.reason in REASONS
    assert 0.5 <= res.failed_time <= 1.0  # the limit point is at t = 0.5
    assert res.times[-1] < res.failed_time
    assert len(res.displacements) == len(res.times) and np.all(np.isfinite(res.displacements))


def test_a_solve_past_its_time_budget_stops_and_keeps_the_steps_it_converged():
    # Two runs of the same softening strip's ramp to below its limit point: without a budget all 4 steps
    # converge; with one that the first Newton iteration already uses up, the solve stops there.
    mesh = rectangle_mesh(4.0, 1.0, 8, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 4.0))
    loads = [Fixed(left), EdgeTraction(right, (0.05, 0.0))]
    model = ElasticModel(mesh, NeoHookean())
    free = solve(model, loads, options=SolverOptions(steps=4))
    assert free.converged and len(free.times) == 5
    stopped = solve(model, loads, options=SolverOptions(steps=4, max_seconds=1e-9))
    assert not stopped.converged and stopped.reason == "time budget" and stopped.reason in REASONS
    assert list(stopped.times) == [0.0] and stopped.failed_time == 0.25
    with pytest.raises(ValueError, match=r"SolverOptions.max_seconds = 0 .*None or \(0, inf\) s"):
        SolverOptions(max_seconds=0)


def test_unsupported_body_is_a_failed_result():
    mesh = rectangle_mesh(2.0, 1.0, 2, 1)
    res = solve(ElasticModel(mesh, NeoHookean()), [NodalForce([0], (0.01, 0.0))],
                options=SolverOptions(steps=1, max_cuts=1, max_iterations=10))
    assert not res.converged and res.reason in REASONS


def test_bad_input_names_the_input_value_and_range():
    mesh = rectangle_mesh(2.0, 1.0, 2, 1)
    with pytest.raises(MaterialError, match=r"c10 = -1.*\(0, inf\)"):
        NeoHookean(c10=-1.0)
    with pytest.raises(MaterialError, match=r"poisson = 0.5 .*\(-1, 0.5\)"):
        NeoHookean.from_lame(1.0, 0.5)
    with pytest.raises(MaterialError, match=r"d1 = -0.1 .*\[0, inf\)"):
        NeoHookean(d1=-0.1, plane="strain")
    with pytest.raises(MaterialError, match=r"plane = 'strain' with D1 = 0"):
        NeoHookean(plane="strain")
    with pytest.raises(MaterialError, match=r"thickness = 0 .*\(0, inf\)"):
        ElasticModel(mesh, NeoHookean(), thickness=0)
    model = ElasticModel(mesh, NeoHookean())
    with pytest.raises(LoadError, match=r"loads\[1\].*node 99.*does not exist.*\[0, 5\]"):
        solve(model, [Fixed([0, 3]), NodalForce([99], (1.0, 0.0))])
    with pytest.raises(LoadError, match=r"components"):
        solve(model, [Fixed([0], components=(2,))])
    with pytest.raises(LoadError, match=r"components = 0; valid: a non-empty subset of \(0, 1\)"):
        solve(model, [Fixed([0], 0)])  # (0,) meant; a bare TypeError before
    with pytest.raises(LoadError, match=r"ramp = 'cubic'"):
        solve(model, [Fixed([0, 3]), NodalForce([5], (1.0, 0.0), ramp="cubic")])
    with pytest.raises(LoadError, match=r"force = -1.0 .*\[0, inf\)"):
        solve(model, [Fixed([0, 3]), SMAWire([1], [5], -1.0)])
    with pytest.raises(ValueError, match=r"SolverOptions.steps = 0 .*\[1, inf\)"):
        SolverOptions(steps=0)
    for bad, words in ((dict(steps=2.5), r"steps = 2.5 .*an integer"), (dict(time_step=np.inf), "time_step = inf"),
                       (dict(stabilize_damping=-1.0), r"stabilize_damping = -1.0 .*\(0, inf\)")):
        with pytest.raises(ValueError, match=rf"SolverOptions.{words}"):
            SolverOptions(**bad)


def test_inertia_term_is_implicit_euler_and_vanishes_for_long_steps():
    mesh = rectangle_mesh(5.0, 1.0, 10, 2)
    model = ElasticModel(mesh, NeoHookean())
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    loads = [Fixed(left), Gravity()]
    far = mesh.nodes_where(lambda x, y: np.isclose(x, 5.0))
    static = solve(model, loads, options=SolverOptions(steps=1))
    # One short step from rest: the free end falls g h^2 (implicit Euler). With h = 1 us the
    # inertia stiffness m / h^2 (about 45 N/mm per node) dwarfs the elastic one (about 0.15 N/mm).
    h = 1e-6
    short = solve(model, loads, options=SolverOptions(steps=1, time_step=h))
    assert short.converged, short.reason
    assert short.displacement[far, 1].mean() == pytest.approx(-9810.0 * h**2, rel=1e-2)
    assert abs(short.displacement[far, 1].mean()) < 1e-3 * abs(static.displacement[far, 1].mean())
    # Long steps: the inertia term is negligible, the quasi-static answer comes back.
    long = solve(model, loads, options=SolverOptions(steps=1, time_step=100.0))
    assert np.abs(long.displacement - static.displacement).max() <= 1e-6 * np.abs(static.displacement).max()


def test_wire_with_prescribed_motion_and_patch_translation():
    # A wire together with a prescribed displacement: the tangent predictor reduces the
    # stiffness with the wire's entries in the fixed pattern too.
    mesh = rectangle_mesh(6.0, 1.0, 12, 2)
    model = ElasticModel(mesh, NeoHookean())
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 6.0))
    mid = mesh.nodes_where(lambda x, y: np.isclose(x, 3.0))
    res = solve(model, [Fixed(left), Displacement(mid, (0.5, 0.0), components=(0,)), SMAWire(left, right, 0.01)],
                options=SolverOptions(steps=3, rtol=1e-11))
    assert res.converged, res.reason
    u = res.displacement
    assert np.abs(u[right] - u[right][0]).max() <= 1e-12
    assert abs(u[mid, 0] - 0.5).max() <= 1e-12


def test_stabilized_continuation_reaches_newtons_equilibrium():
    # A large-deflection cantilever has one equilibrium: the viscous continuation, forced after one
    # Newton iteration, must end on it with nothing of its damping left.
    mesh = rectangle_mesh(20.0, 1.0, 40, 2).quadratic()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 20.0))
    loads = [Fixed(left), EdgeTraction(right, (0.0, 0.005))]
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    newton = solve(model, loads, options=SolverOptions(steps=1))
    relaxed = solve(model, loads, options=SolverOptions(steps=1, stabilize=True, stabilize_after=1))
    assert newton.converged and relaxed.converged
    assert relaxed.stats["stabilized_steps"] == 1
    assert newton.displacement[right, 1].mean() > 10.0  # large deflection: the tip turns by about 60 degrees
    assert np.abs(relaxed.displacement - newton.displacement).max() < 1e-5


def test_a_path_ramp_loads_and_unloads_the_wire_through_its_levels():
    """`Path((0.5, 1, 0.5))`: the wire's tension reaches each level at t = 1/3, 2/3, 1, and an elastic body
    returns on the way down to the state it had at the same tension on the way up (no history)."""
    from fem import Path

    path = Path((0.5, 1.0, 0.5))
    assert path(0.5) == pytest.approx(0.5 + 0.5 * smooth_step(0.5))
    assert [path(t) for t in path.times()] == pytest.approx([0.5, 1.0, 0.5])
    length = 10.0
    mesh = rectangle_mesh(length, 2.0, 20, 4)
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, length))
    force = 0.05
    res = solve(model, [Fixed(left), SMAWire(left, right, force, ramp=path)],
                options=SolverOptions(steps=6, rtol=1e-11))
    assert res.converged, res.reason
    for k, level in ((2, 0.5), (4, 1.0), (6, 0.5)):
        internal = model.assemble(mesh.points + res.displacements[k])[1][right].sum(axis=0)
        assert internal == pytest.approx([-force * level, 0.0], abs=1e-9 * force)
    assert np.abs(res.displacements[6] - res.displacements[2]).max() < 1e-8
    assert res.displacements[4][right[0], 0] < res.displacements[2][right[0], 0] - 0.01  # full tension: shorter
    with pytest.raises(LoadError, match="negative level"):
        solve(model, [Fixed(left), SMAWire(left, right, force, ramp=Path((0.5, -0.1)))])


def test_commit_is_called_once_per_converged_step():
    class Counting(Wall):
        commits = 0

        def commit(self, x):
            self.commits += 1

    mesh = rectangle_mesh(4.0, 1.0, 8, 2)
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    wall = Counting(level=-5.0, dhat=0.1, kappa=0.05)  # never touched
    res = solve(ElasticModel(mesh, NeoHookean()), [Displacement(top, (0.0, -0.2))], potentials=[wall],
                options=SolverOptions(steps=5))
    assert res.converged and res.stats["cuts"] == 0
    assert wall.commits == 5


@pytest.mark.parametrize("bad", [[NodalForce(np.array([1]), (0.0, -0.01))], NodalForce, "Fixed"])
def test_something_that_is_not_a_load_is_refused_not_skipped(bad):
    # A nested list, a class instead of an instance, a string: skipped, the solve converged to nothing moving.
    mesh = rectangle_mesh(2.0, 1.0, 2, 1)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    with pytest.raises(LoadError, match=r"loads\[1\] = .* is not a load; valid: instances of Fixed, Displacement"):
        solve(ElasticModel(mesh, NeoHookean(), 1.0), [Fixed(left), bad])
