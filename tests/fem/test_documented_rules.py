"""Documented rules of fem/ that no other test pinned down.

A review of fem/ (2026-12-22) found one-line mutants of each rule that passed every other test; each test
here fails on its mutant (checked). Each checks the rule against an independent truth (a closed form,
finite differences, a numpy eigen-decomposition) rather than against numbers taken from the code's own
output. The letter in each test's name is the row of the review's table of those mutants.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from fem import (Displacement, EdgeTraction, ElasticModel, Fixed, Gravity, Mesh, MooneyRivlin, NeoHookean,
                 NodalForce, RigidPatch, SMAWire, SolverOptions, rectangle_mesh, solve)
from fem import elements
from fem.contact import BarrierContact
from fem.loads import build_loads
from wall_potential import Wall  # tests/fem/wall_potential.py


# -- a. element PSD projection --------------------------------------------------------------------------------


def _b_matrix(grad):
    """B (4, 6) of a linear triangle: F_jk = sum_a x_aj dN_a/dX_k as the row 2j + k, x_aj as the column 2a + j."""
    b = np.zeros((4, 6))
    for a in range(3):
        for j in range(2):
            for k in range(2):
                b[2 * j + k, 2 * a + j] = grad[a, k]
    return b


@pytest.mark.parametrize("f", [[[1.0, 0.9], [0.0, 0.35]], [[0.5, 0.0], [0.0, 0.5]], [[1.8, 0.2], [-0.3, 0.4]],
                               [[0.3, 0.0], [0.0, 1.0]]])
def test_a_projected_element_hessian_is_the_nearest_psd_one(f):
    """a: the projected element Hessian is area * B' V max(L, 0) V' B, with V L V' the eigen-decomposition of
    dP/dF: the nearest PSD stress derivative (in the Frobenius norm), not just any PSD matrix (clamping by
    |L| or an unconverged Jacobi iteration also give PSD matrices, but other ones).

    dP/dF is recovered from the exact element Hessian, itself checked here against central differences of
    the element gradient."""
    X = np.array([[0.0, 0.0], [1.2, 0.1], [0.3, 1.0]])
    mesh = Mesh(X, np.array([[0, 1, 2]]))
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    x = X @ np.array(f).T
    h = model.assemble(x)[2].toarray()
    hp = model.assemble(x, project=True)[2].toarray()
    step = 1e-6
    h_fd = np.zeros((6, 6))
    for dof in range(6):
        dx = np.zeros(6)
        dx[dof] = step
        gp = model.assemble(x + dx.reshape(3, 2))[1].ravel()
        gm = model.assemble(x - dx.reshape(3, 2))[1].ravel()
        h_fd[:, dof] = (gp - gm) / (2 * step)
    assert np.abs(h_fd - h).max() <= 1e-6 * np.abs(h).max()
    grad, area = elements.barycentric_gradients(mesh)
    b = _b_matrix(grad[0])
    dpdf = np.linalg.pinv(b.T) @ h @ np.linalg.pinv(b) / area[0]
    lam, vec = np.linalg.eigh(0.5 * (dpdf + dpdf.T))
    assert lam.min() < -1e-3 * abs(lam).max(), "the state must have a negative stress-derivative eigenvalue"
    expected = area[0] * b.T @ vec @ np.diag(np.maximum(lam, 0.0)) @ vec.T @ b
    assert np.abs(hp - expected).max() <= 1e-10 * np.abs(expected).max()


# -- b. SMA wire Hessian -----------------------------------------------------------------------------------------


def test_b_wire_hessian_and_gradient_match_central_differences():
    """b: the wire potential F l(x) has gradient F n on patch b (-F n on a) and Hessian F / l (I - n n') in
    the representative DOFs: checked by central differences of the energy and of the gradient."""
    mesh = rectangle_mesh(4.0, 2.0, 4, 2)
    a = mesh.nodes_where(lambda x, y: x < 0.1)
    b = mesh.nodes_where(lambda x, y: x > 3.9)
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    ls = build_loads(mesh, [SMAWire(a, b, 0.3, ramp="linear")], 1.0, model.element_mass, model.area)
    x = mesh.points.copy()
    x[a] += [0.2, 0.1]
    x[b] += [-0.3, 0.4]
    t = 0.7
    _, g, (r, c, v) = ls.wire_terms(x, t, mesh)
    hess = sp.coo_matrix((v, (r, c)), shape=(x.size, x.size)).toarray()
    step = 1e-6
    dofs = [2 * a[0], 2 * a[0] + 1, 2 * b[0], 2 * b[0] + 1]
    for dof in dofs:
        d = np.zeros(x.size)
        d[dof] = step
        ep, gp, _ = ls.wire_terms(x + d.reshape(-1, 2), t, mesh)
        em, gm, _ = ls.wire_terms(x - d.reshape(-1, 2), t, mesh)
        assert (ep - em) / (2 * step) == pytest.approx(g[dof], abs=1e-8)
        np.testing.assert_allclose((gp - gm) / (2 * step), hess[:, dof], atol=1e-8)
    # The Hessian is not isotropic: along the wire the tension's direction does not change.
    sub = hess[np.ix_(dofs, dofs)]
    assert np.abs(sub).max() > 1e-3


# -- c. inertia term -----------------------------------------------------------------------------------------


def test_c_inertia_energy_is_consistent_with_its_gradient():
    """c: the inertia term of a dynamic step is (x - x~)' M (x - x~) / (2 h^2), whose gradient M (x - x~) / h^2
    and Hessian M / h^2 Newton uses. When inertia dominates the stiffness (a tiny time step) the step's
    incremental potential is almost exactly quadratic, so each full Newton step minimises it and the line
    search accepts it: a few iterations per step. An energy inconsistent with the gradient (e.g. twice the
    inertia) makes the line search reject full steps and the solve crawl or fail."""
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 2.0))
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    res = solve(model, [Fixed(left), NodalForce(right, (1.0, 0.5), ramp="constant")],
                options=SolverOptions(steps=3, time_step=1e-7, max_cuts=0))
    assert res.converged, res.reason
    assert np.abs(res.displacements[-1]).max() > 1e-6  # the body moved
    assert res.newton_iterations <= 3 * 3


# -- e. rigid-patch centroid -----------------------------------------------------------------------------------


def _graded_rectangle(length=3.0, height=2.0, nx=3, ny=6):
    """A rectangle mesh whose node spacing in y grades from y^2 at x = 0 to uniform at x = length."""
    mesh = rectangle_mesh(length, height, nx, ny)
    p = mesh.points.copy()
    power = 1.0 + (length - p[:, 0]) / length
    p[:, 1] = height * (p[:, 1] / height) ** power
    return Mesh(p, mesh.triangles)


def test_e_wire_acts_through_the_length_weighted_midpoint_of_a_boundary_patch():
    """e: the centroid of a patch made of boundary nodes is the centroid of its boundary line (the length-weighted
    midpoint of its edges), independent of the node spacing. Patches on the whole left and right sides of a
    3 x 2 rectangle have centroids (0, 1) and (3, 1) however the nodes are spaced, so the wire at rest is
    horizontal; the left side's nodes are graded (y^2), so neither their mean nor the plain mean of the edge
    midpoints is at y = 1."""
    mesh = _graded_rectangle()
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 3.0))
    assert abs(mesh.points[left, 1].mean() - 1.0) > 0.1  # the node mean is elsewhere
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    ls = build_loads(mesh, [SMAWire(left, right, 0.2, ramp="constant")], 1.0, model.element_mass, model.area)
    energy, g, _ = ls.wire_terms(mesh.points, 1.0, mesh)
    assert energy == pytest.approx(0.2 * 3.0, rel=1e-12)  # force x length between (0, 1) and (3, 1)
    a, b = ls.wires[0][:2]
    np.testing.assert_allclose(g[2 * b:2 * b + 2], [0.2, 0.0], atol=1e-12)  # the line of action is y = 1
    np.testing.assert_allclose(g[2 * a:2 * a + 2], [-0.2, 0.0], atol=1e-12)


# -- f. a constraint on a node of a rigid patch ----------------------------------------------------------------


def test_f_constraint_on_one_patch_node_holds_the_whole_patch():
    """f: "a constraint on a node of a rigid patch constrains the whole patch": fixing one node of a rigid patch
    holds every node of it, and a displacement prescribed on one node moves all of them by that value."""
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 2.0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    res = solve(model, [RigidPatch(right), Fixed(left), Fixed(right[:1]), EdgeTraction(top, (0.01, 0.02))],
                options=SolverOptions(steps=1))
    assert res.converged, res.reason
    assert np.abs(res.displacement[top[(top != right[0])]]).max() > 1e-4  # the load moves the body
    np.testing.assert_array_equal(res.displacement[right], 0.0)
    res = solve(model, [RigidPatch(right), Fixed(left), Displacement(right[1:2], (0.1, -0.05))],
                options=SolverOptions(steps=1))
    assert res.converged, res.reason
    np.testing.assert_allclose(res.displacement[right], np.tile([0.1, -0.05], (len(right), 1)), atol=1e-14)


# -- g. the last constraint on a DOF wins ----------------------------------------------------------------------


def test_g_last_constraint_on_a_dof_wins():
    """g: "the last constraint on a DOF wins": Displacement then Fixed holds the node; Fixed then Displacement
    moves it by the value; two Displacements on one DOF with different ramps give the last one's value, not
    their sum."""
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 2.0))
    model = ElasticModel(mesh, NeoHookean(), 1.0)
    opts = SolverOptions(steps=1)
    cases = [
        ([Displacement(right, (0.1, 0.05)), Fixed(right)], [0.0, 0.0]),
        ([Fixed(right), Displacement(right, (0.1, 0.05))], [0.1, 0.05]),
        ([Displacement(right, (0.1, 0.05)), Displacement(right, (-0.2, 0.0), ramp="smooth")], [-0.2, 0.0]),
        ([Displacement(right, (0.1, 0.05)), Fixed(right, components=(1,))], [0.1, 0.0]),
    ]
    for loads, expected in cases:
        res = solve(model, [Fixed(left)] + loads, options=opts)
        assert res.converged, res.reason
        np.testing.assert_allclose(res.displacement[right], np.tile(expected, (len(right), 1)), atol=1e-14)


# -- h. Gravity's default ramp ---------------------------------------------------------------------------------


def test_h_gravity_acts_in_full_from_t_0_by_default():
    """h: Gravity's default ramp is "constant": the full weight acts at every pseudo-time, so with steps = 2 the
    mid-ramp state (t = 0.5) is already the final equilibrium, and the support carries the whole weight
    rho * A * thickness * g there, as at t = 1. At t = 0 the body is at rest under the full load, so the
    support's recorded force there is the weight on its own nodes only (the free nodes' share is out of
    balance, not a reaction)."""
    rho, g, thickness = 1.2e-9, 9810.0, 2.0
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    model = ElasticModel(mesh, NeoHookean(density=rho), thickness)
    res = solve(model, [Fixed(top), Gravity()], options=SolverOptions(steps=2))
    assert res.converged, res.reason
    assert list(res.times) == [0.0, 0.5, 1.0]
    weight = rho * 2.0 * 1.0 * thickness * g
    for k in (1, 2):
        assert res.reactions[k][top].sum(axis=0) == pytest.approx([0.0, weight], rel=1e-9)
    np.testing.assert_allclose(res.displacements[1], res.displacements[2], atol=1e-12)
    assert np.abs(res.displacements[2]).max() > 0
    # At t = 0 (rest, full load) the support's force is the weight of the top nodes' shares: a third of each
    # element's weight per corner on the top.
    p, tri = mesh.points, mesh.triangles
    d1, d2 = p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    top_share = (np.isin(tri, top).sum(axis=1) * rho * area * thickness * g / 3).sum()
    assert res.reactions[0][top].sum(axis=0) == pytest.approx([0.0, top_share], rel=1e-12, abs=1e-20)


# -- i. default slip length --------------------------------------------------------------------------------------


def test_i_default_slip_eps_is_a_hundredth_of_dhat():
    """i: BarrierContact's documented default slip length is slip_eps = 0.01 dhat (and an explicit one is kept)."""
    t = np.linspace(0.0, 1.0, 11)[:-1]
    sq = np.concatenate([np.column_stack([t, 0 * t]), np.column_stack([1 + 0 * t, t]),
                         np.column_stack([1 - t, 1 + 0 * t]), np.column_stack([0 * t, 1 - t])])
    n = len(sq)
    loop = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    pts = np.vstack([sq, sq + [0.3, 1.5]])
    edges = np.vstack([loop, loop + n])
    c = BarrierContact(pts, edges, friction=0.5)
    assert c.dhat == pytest.approx(0.05)  # half the 0.1 mm edge
    assert c.friction.eps == pytest.approx(0.01 * c.dhat, rel=1e-12)
    assert BarrierContact(pts, edges, friction=0.5, slip_eps=0.003).friction.eps == 0.003


# -- o. Mooney-Rivlin shear modulus ----------------------------------------------------------------------------


def test_o_mooney_rivlin_mu_is_the_initial_shear_modulus():
    """o: MooneyRivlin(c10, c01).mu = 2 (c10 + c01), the initial shear modulus: in (incompressible) simple shear
    by gamma, I1 = I2 = 3 + gamma^2, so W = (c10 + c01) gamma^2 = mu gamma^2 / 2 exactly."""
    mat = MooneyRivlin(c10=0.05, c01=0.02)
    assert mat.mu == pytest.approx(2 * (0.05 + 0.02), rel=1e-15)
    X = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    gamma = 0.1
    x = X @ np.array([[1.0, gamma], [0.0, 1.0]]).T
    model = ElasticModel(Mesh(X, np.array([[0, 1, 2]])), mat, 1.0)
    assert model.energy(x) / 0.5 == pytest.approx(0.5 * mat.mu * gamma**2, rel=1e-12)
    assert model.shear_modulus == pytest.approx(0.14, rel=1e-15)


# -- k. the collision-free step's safety fraction --------------------------------------------------------------


class _RecordingWall(Wall):
    """The test wall, recording each collision-free fraction it reports and each state it is evaluated at."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.events = []

    def max_step(self, x, dx):
        a = super().max_step(x, dx)
        self.events.append(("step", x.copy(), dx.copy(), a))
        return a

    def energy(self, x):
        self.events.append(("energy", x.copy()))
        return super().energy(x)


def test_k_line_search_starts_at_the_safety_fraction_of_the_collision_free_step():
    """k: when a Newton step would collide (the potentials' collision-free fraction a < 1), the line search's first
    trial is collision_safety * a of it: the first state the energy is evaluated at after the step's collision
    check is x + safety * a * dx."""
    mesh = rectangle_mesh(4.0, 1.0, 8, 2)
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 1.0))
    wall = _RecordingWall(level=-0.3, dhat=0.1, kappa=0.05)
    safety = 0.6
    res = solve(ElasticModel(mesh, NeoHookean()), [Displacement(top, (0.0, -0.6))], potentials=[wall],
                options=SolverOptions(steps=3, collision_safety=safety))
    assert res.converged, res.reason
    checked = 0
    for i, event in enumerate(wall.events):
        if event[0] != "step" or not event[3] < 1:
            continue
        _, x, dx, a = event
        for later in wall.events[i + 1:]:
            if later[0] == "step":
                break
            if not np.array_equal(later[1], x):  # the first trial state
                np.testing.assert_allclose(later[1], x + safety * a * dx, rtol=0, atol=1e-12)
                checked += 1
                break
    assert checked >= 1, "no Newton step was capped by the wall"


# -- l. quadratic node sets ------------------------------------------------------------------------------------


def test_l_quadratic_node_set_takes_nothing_across_the_interior():
    """l: a node set of two opposite corners of a square (two point supports) is two points: on the quadratic mesh
    it does not gain the mid node of the interior diagonal joining them (an edge with both ends in the set, on no
    boundary and in no element whose three corners are in the set), while a boundary side's set gains its mid
    node."""
    X = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    mesh = Mesh(X, np.array([[0, 1, 3], [1, 2, 3]]))
    q = mesh.with_sets({"corners": np.array([1, 3]), "bottom": np.array([0, 1])}).quadratic()
    assert sorted(q.nodes("corners")) == [1, 3]
    bottom = q.nodes("bottom")
    assert len(bottom) == 3
    np.testing.assert_allclose(q.points[sorted(bottom)[-1]], [0.5, 0.0])


# -- m. lumped mass of quadratic elements in a dynamic solve ---------------------------------------------------


@pytest.mark.parametrize("order", [1, 2])
def test_m_dynamic_step_moves_a_node_by_h2_f_over_its_lumped_mass(order):
    """m: the inertia of a dynamic solve is the lumped mass: a third of each linear element's mass to each corner;
    on quadratic elements 1/12 to each corner and 1/4 to each mid node. When inertia dominates (tiny time step
    h), one implicit-Euler step from rest under a force F on one node moves it by h^2 F / m_node (to the
    relative size K h^2 / m of the stiffness, here ~ 1e-4)."""
    X = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    mesh = Mesh(X, np.array([[0, 1, 2]]))
    if order == 2:
        mesh = mesh.quadratic()
    rho, thickness, h, force = 1.0e-9, 1.0, 1.0e-7, 1.0
    mass = rho * 1.0 * thickness  # the element's area is 1 mm^2
    shares = {0: mass / 3} if order == 1 else {0: mass / 12, 3: mass / 4}
    for node, share in shares.items():
        res = solve(ElasticModel(mesh, NeoHookean(density=rho), thickness),
                    [NodalForce([node], (force, 0.0), ramp="constant")],
                    options=SolverOptions(steps=1, time_step=h))
        assert res.converged, res.reason
        assert res.displacement[node, 0] == pytest.approx(h**2 * force / share, rel=1e-3)


# -- n. initial state on a rigid patch -------------------------------------------------------------------------


def test_n_initial_state_gives_a_rigid_patch_the_mean_of_u0_over_it():
    """n: a solve from a given state (t0, u0) starts with that state as the first recorded one, except that a rigid
    patch (one translation) takes the mean of u0 over its nodes and a constrained DOF its prescribed value."""
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 2.0))
    rng = np.random.default_rng(3)
    u0 = 0.01 * rng.standard_normal((mesh.n_nodes, 2))
    res = solve(ElasticModel(mesh, NeoHookean()), [Fixed(left), RigidPatch(right)], initial=(1.0, u0),
                options=SolverOptions(steps=1))
    assert res.converged, res.reason
    start = res.displacements[0]
    np.testing.assert_allclose(start[right], np.tile(u0[right].mean(axis=0), (len(right), 1)), atol=1e-15)
    np.testing.assert_array_equal(start[left], 0.0)
    others = np.setdiff1d(np.arange(mesh.n_nodes), np.concatenate([left, right]))
    np.testing.assert_allclose(start[others], u0[others], atol=1e-15)


# -- d. velocity after a cut step ------------------------------------------------------------------------------


class _Gate:
    """A potential with no energy that reports a collision at every check until it has been asked `closed` times:
    it makes the solver cut its first step."""

    def __init__(self, closed):
        self.closed = closed
        self.calls = 0

    def energy(self, x):
        return 0.0

    def gradient(self, x):
        return np.zeros_like(x)

    def hessian(self, x):
        return sp.csr_matrix((x.size, x.size))

    def max_step(self, x, dx):
        self.calls += 1
        return 0.0 if self.calls <= self.closed else 1.0

    def update(self, x):
        pass


def test_d_a_cut_dynamic_step_equals_the_same_substeps_taken_uncut():
    """d: the velocity after an implicit-Euler substep is its displacement over the substep's own time h. A
    dynamic step of time T that is cut in two is two substeps of T/2, so it ends where a solve of two uncut
    steps of T/2 over the same load ramp does."""
    mesh = rectangle_mesh(2.0, 1.0, 4, 2)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0.0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 2.0))
    model = ElasticModel(mesh, NeoHookean(density=1e-6))
    loads = [Fixed(left), NodalForce(right, (0.0, 0.01), ramp="constant")]
    big = 2e-3
    gate = _Gate(closed=1)
    cut = solve(model, loads, potentials=[gate], options=SolverOptions(steps=1, time_step=big))
    assert cut.converged, cut.reason
    assert cut.stats["cuts"] == 1
    fine = solve(model, loads, options=SolverOptions(steps=2, time_step=big / 2))
    assert fine.converged, fine.reason
    once = solve(model, loads, options=SolverOptions(steps=1, time_step=big))
    scale = np.abs(fine.displacement).max()
    # The velocity matters here: one step of T ends elsewhere.
    assert np.abs(once.displacement - fine.displacement).max() > 0.05 * scale
    np.testing.assert_allclose(cut.displacement, fine.displacement, rtol=0, atol=1e-7 * scale)


# -- j. a friction step retried after a cut --------------------------------------------------------------------


def _two_squares(shift, gap):
    """Boundary loops (points, edges) of two unit squares with 0.1 mm edges, the second above the first by
    `gap` and shifted right by `shift`; and the second's nodes."""
    t = np.linspace(0.0, 1.0, 11)[:-1]
    sq = np.concatenate([np.column_stack([t, 0 * t]), np.column_stack([1 + 0 * t, t]),
                         np.column_stack([1 - t, 1 + 0 * t]), np.column_stack([0 * t, 1 - t])])
    n = len(sq)
    loop = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    return np.vstack([sq, sq + [shift, 1.0 + gap]]), np.vstack([loop, loop + n]), np.arange(n, 2 * n)


def test_j_a_retried_step_starts_from_the_same_slip_origins():
    """j: Friction.begin_step called again at the same state (a step retried after a cut) starts from the same
    slip origins, whatever was lagged in between. A contact that slid 0.1 mm (>> slip_eps) into the step
    resists with the full Coulomb force mu * N, opposing the slide; it must do so again on the retry, even
    after a lag at a state where the squares had parted (which would otherwise forget the slip)."""
    pts, edges, up = _two_squares(shift=0.3, gap=0.1)
    c = BarrierContact(pts, edges, dhat=0.05, friction=0.5)

    def moved(dx, dy):
        x = pts.copy()
        x[up] += [dx, dy]
        return x

    pressed, slid, parted = moved(0.0, -0.07), moved(0.1, -0.07), moved(0.1, 0.0)
    c.commit(pressed)  # the last converged step: in contact, no slip
    for lag_between in (None, parted):
        if lag_between is not None:
            c.commit(lag_between)
        c.begin_step(slid)
        friction = c.friction.gradient(slid)[up].sum(axis=0)
        normal = (c.gradient(slid) - c.friction.gradient(slid))[up].sum(axis=0)
        assert normal[1] < -1e-3  # pressed against the lower square
        # -gradient is the force: against the +x slide, of size mu * N.
        assert friction == pytest.approx([0.5 * -normal[1], 0.0], rel=1e-6, abs=1e-9)
