"""Contact inside the quasi-static solver: no interpenetration, balanced forces, a collapsing lattice."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from fem import Displacement, ElasticModel, Fixed, NeoHookean, NodalForce, SolverOptions, mesh_polygon, solve
from fem.loads import Path
from fem.contact import BarrierContact, barrier_stiffness

MATERIAL = NeoHookean()  # Dragon Skin 10, incompressible, plane stress
MU = 2 * MATERIAL.c10


def _crossings(mesh, x):
    """Pairs of non-adjacent deformed boundary edges that touch or cross."""
    edges = mesh.boundary_edges
    segs = [LineString(x[e]) for e in edges]
    tree = shapely.STRtree(segs)
    left, right = tree.query(segs, predicate="intersects")
    bad = [(i, j) for i, j in zip(left, right) if i < j and not set(edges[i]) & set(edges[j])]
    return bad


def _vertices_inside_triangles(mesh, x):
    """(vertex, triangle) pairs with the vertex strictly inside a deformed triangle it is not a node of."""
    tris = [Polygon(x[t]) for t in mesh.triangles]
    tree = shapely.STRtree(tris)
    pts = [Point(p) for p in x]
    vi, ti = tree.query(pts, predicate="within")
    return [(v, t) for v, t in zip(vi, ti) if v not in mesh.triangles[t]]


def _assert_intersection_free(mesh, result):
    for u in result.displacements:
        x = mesh.points + u
        assert not _crossings(mesh, x)
        assert not _vertices_inside_triangles(mesh, x)


def _stacked_blocks(h=0.2, gap=0.1):
    lower = box(0.0, 0.0, 4.0, 1.0)
    upper = box(1.0, 1.0 + gap, 3.0, 2.0 + gap)
    return mesh_polygon(lower.union(upper), h), gap


def test_pressed_blocks_never_interpenetrate_and_forces_balance():
    mesh, gap = _stacked_blocks()
    p = mesh.points
    bottom = np.flatnonzero(p[:, 1] < 1e-9)
    top = np.flatnonzero(p[:, 1] > p[:, 1].max() - 1e-9)
    press = 0.3  # mm: closes the 0.1 mm gap, then squeezes both blocks
    dhat = 0.05
    contact = BarrierContact.from_mesh(mesh, dhat=dhat, kappa=barrier_stiffness(MU, dhat))
    res = solve(ElasticModel(mesh, MATERIAL), [Fixed(bottom), Displacement(top, (0.0, -press))],
                potentials=[contact], options=SolverOptions(steps=4))
    assert res.converged, res.reason
    _assert_intersection_free(mesh, res)
    x = res.positions
    gap_now = contact.min_distance(x)
    assert 0 < gap_now < dhat, "the blocks are in contact, held apart only by the barrier"
    r_bottom = res.reactions[-1][bottom].sum(axis=0)
    r_top = res.reactions[-1][top].sum(axis=0)
    load = -r_top[1]
    assert load > 0.05, "a real compressive load goes through the contact"
    # Newton's third law through the contact: what the press pushes, the support carries.
    assert r_bottom[1] == pytest.approx(load, rel=1e-6)
    assert abs(r_bottom[0] + r_top[0]) <= 1e-6 * load
    # The contact force on the upper block equals the load too.
    upper = p[:, 1] > 1.0 + gap / 2
    assert -contact.gradient(x)[upper, 1].sum() == pytest.approx(load, rel=1e-6)
    print(f"pressed blocks: {mesh.n_nodes} nodes, Newton {res.newton_iterations}, load {load:.4f} N, "
          f"gap {gap_now:.2e} mm")


def _lattice(h=0.12):
    """A 4 x 3 mm block with two rows of slots (0.25 mm high) that close under compression."""
    outline = box(0.0, 0.0, 4.0, 3.0)
    slots = [box(x0, y0, x0 + 1.3, y0 + 0.25) for y0 in (0.9, 1.85) for x0 in (0.5, 2.2)]
    holes = [Point(2.0, 1.42).buffer(0.2, quad_segs=3)]
    return mesh_polygon(outline.difference(shapely.union_all(slots + holes)), h)


def _pressed_lattice(top_shift, friction=0.0):
    """The lattice on a fixed base, its top moved by `top_shift` (mm) with self-contact:
    (mesh, contact, result, loads)."""
    mesh = _lattice()
    p = mesh.points
    loads = [Fixed(np.flatnonzero(p[:, 1] < 1e-9)), Displacement(np.flatnonzero(p[:, 1] > 3.0 - 1e-9), top_shift)]
    contact = BarrierContact.from_mesh(mesh, dhat=0.05, kappa=barrier_stiffness(MU, 0.05, scale=0.1),
                                       friction=friction)
    res = solve(ElasticModel(mesh, MATERIAL), loads, potentials=[contact],
                options=SolverOptions(steps=6, max_iterations=80))
    return mesh, contact, res, loads


def test_lattice_collapsing_under_compression_stays_intersection_free():
    mesh, contact, res, loads = _pressed_lattice((0.0, -0.9))
    assert res.converged, res.reason
    _assert_intersection_free(mesh, res)
    x = res.positions
    # The slots (0.25 mm high, 0.5 mm in total) closed: faces are within the barrier band.
    assert contact.min_distance(x) < contact.dhat / 2
    assert contact.energy(x) > 0
    # Without the barrier the same compression pushes the slot faces through each other.
    free = solve(ElasticModel(mesh, MATERIAL), loads, options=SolverOptions(steps=6, max_iterations=80))
    assert free.converged, free.reason  # so that the crossings below are of an equilibrium
    assert _crossings(mesh, free.positions), "the case must need contact to stay intersection-free"
    print(f"lattice: {mesh.n_nodes} nodes, {len(mesh.boundary_edges)} boundary edges, Newton "
          f"{res.newton_iterations} {list(res.iterations)}, min gap {contact.min_distance(x):.2e} mm")


def test_lattice_sheared_shut_with_the_papers_friction_converges():
    # Slots closing under compression and shear with mu = 1.0 (the paper's self-contact friction):
    # with the friction's normal forces refreshed at every Newton iterate, the energy moved under
    # Newton and the solve stopped at its iteration limit; lagged at converged states, it converges.
    mesh, contact, res, _ = _pressed_lattice((0.3, -0.9), friction=1.0)
    assert res.converged, res.reason
    _assert_intersection_free(mesh, res)
    assert len(contact.friction._pairs) > 0, "the closed slots must be held by friction"
    print(f"sheared lattice mu=1: Newton {res.newton_iterations}, unsettled lags {res.stats['unsettled_lags']}")


def _soft_block_over_a_stiff_one(mu):
    """A soft 2 x 1 mm block 0.1 mm above a stiff 4 x 1 mm one (50 x its C10), friction `mu`, dhat 0.05 mm.
    Returns (mesh, model, a fresh contact factory, the stiff block's bottom nodes, the soft block's top ones)."""
    lower, upper = box(0.0, 0.0, 4.0, 1.0), box(1.0, 1.1, 3.0, 2.1)
    mesh = mesh_polygon(lower.union(upper), 0.2, regions={"lower": lower, "upper": upper})
    p = mesh.points
    bottom = np.flatnonzero(p[:, 1] < 1e-9)
    top = np.flatnonzero(p[:, 1] > p[:, 1].max() - 1e-9)
    model = ElasticModel(mesh, {"lower": NeoHookean(c10=50 * MATERIAL.c10), "upper": MATERIAL})
    dhat = 0.05

    def contact():
        return BarrierContact.from_mesh(mesh, dhat=dhat, kappa=barrier_stiffness(MU, dhat), friction=mu)

    return mesh, model, contact, bottom, top


def _dragged_blocks(mu, back=False):
    """A soft block pressed onto a stiff one by its top edge, then dragged sideways until it slides
    (`back`: pressed, dragged 0.8 mm and back to where it was pressed, in 12 steps)."""
    mesh, model, make_contact, bottom, top = _soft_block_over_a_stiff_one(mu)
    contact = make_contact()
    if back:
        loads = [Fixed(bottom), Displacement(top, (0.0, -0.25), components=(1,), ramp=Path((1.0, 1.0, 1.0))),
                 Displacement(top, (0.8, 0.0), components=(0,), ramp=Path((0.0, 1.0, 0.0)))]
    else:
        loads = [Fixed(bottom), Displacement(top, (0.8, -0.25))]
    res = solve(model, loads, potentials=[contact], options=SolverOptions(steps=12 if back else 6))
    return mesh, res, top


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_sliding_contact_transmits_coulomb_friction(mu):
    mesh, res, top = _dragged_blocks(mu)
    assert res.converged, res.reason
    _assert_intersection_free(mesh, res)
    r = res.reactions[-1][top].sum(axis=0)
    normal, tangential = -r[1], r[0]
    assert normal > 0.1
    # Sliding: the drag (0.8 mm) far exceeds the stick slip; the interface of the
    # stiff block stays nearly flat, so the tangential load is mu times the normal one.
    assert tangential / normal == pytest.approx(mu, abs=0.05 * 0.3)
    print(f"drag mu={mu}: Newton {res.newton_iterations}, tangential/normal {tangential / normal:.4f}")


def test_friction_resists_the_slip_of_each_step_not_the_way_back_to_where_contact_began():
    # Dragged 0.8 mm and back to where it was pressed: on the way back the block's shear unwinds
    # (about 0.5 mm, twice its elastic shear under mu N) and then the interface slides back, so the
    # drag needs mu N the other way. With slip measured from where each contact began, the interface
    # was still 0.3 mm ahead of it at the end and friction pushed the block back instead of resisting
    # it (tangential/normal +0.003). The tolerance is twice the forward test's: sliding back, the
    # block's other corner leads, and its contact normal's tilt adds about 0.016 N/N either way.
    mu = 0.3
    mesh, res, top = _dragged_blocks(mu, back=True)
    assert res.converged, res.reason
    _assert_intersection_free(mesh, res)
    r = [res.reactions[k][top].sum(axis=0) for k in range(len(res.times))]
    ratio = np.array([x / max(-y, 1e-12) for x, y in r])
    forward = ratio[np.isclose(res.times, 0.5)][0]  # sliding out, mid-drag
    assert forward == pytest.approx(mu, abs=0.1 * mu)
    assert -r[-1][1] > 0.1
    assert ratio[-1] == pytest.approx(-mu, abs=0.1 * mu)


def _block_sheared_and_held(mu, steps, share=0.5):
    """The soft block of `_dragged_blocks` pressed 0.25 mm onto the stiff one (reached at t = 1/4, then held),
    then pushed sideways by `share` of mu times the normal force it was pressed with (reached at t = 1/2,
    then held to t = 1). Returns (result, the slip of the contact's middle: the soft block's bottom node
    at x = 2 less the stiff block's top node below it, mm, per recorded step)."""
    mesh, model, contact, bottom, top = _soft_block_over_a_stiff_one(mu)
    p = mesh.points
    press = [Fixed(bottom), Displacement(top, (0.0, -0.25), components=(1,), ramp=Path((1.0, 1.0, 1.0, 1.0)))]

    def run(loads, steps):
        return solve(model, loads, potentials=[contact()], options=SolverOptions(steps=steps))

    pressed = run(press, 4)
    normal = -pressed.reactions[-1][top].sum(axis=0)[1]
    res = run(press + [NodalForce(top, (share * mu * normal / len(top), 0.0), ramp=Path((0.0, 1.0, 1.0, 1.0)))], steps)
    middle = np.flatnonzero(np.isclose(p[:, 1], 1.1) & np.isclose(p[:, 0], 2.0))
    below = np.flatnonzero(np.isclose(p[:, 1], 1.0) & np.isclose(p[:, 0], 2.0))
    assert len(middle) == len(below) == 1
    return res, res.displacements[:, middle[0], 0] - res.displacements[:, below[0], 0]


@pytest.mark.parametrize("steps", [8, 32])
def test_friction_holds_a_block_under_a_constant_push_below_mu_n_without_creep(steps):
    """Coulomb: a contact pushed sideways by less than mu N sticks, however long the push is held. Held from
    t = 1/2 to 1 in 4 or 16 load steps, the contact's middle slides less than the friction's slip length eps
    (0.5 um). With each step's slip measured afresh from the step's start (IPC's x - x^t), every step had to
    mobilise the friction again and the block crept 0.2 um per held step: 0.8 um in 4, 4.2 um in 16."""
    res, slip = _block_sheared_and_held(0.3, steps)
    assert res.converged, res.reason
    held = np.flatnonzero(res.times >= 0.5 - 1e-12)
    eps = 0.01 * 0.05  # BarrierContact's default slip length: 1 % of dhat
    assert abs(slip[held[0]]) > 10 * eps  # the push moved the contact: its middle slid 22-50 um until it stuck
    assert np.abs(slip[held] - slip[held[0]]).max() < eps, (slip[held] - slip[held[0]])


def _belt_over_a_pulley(mu, h=0.3, radius=3.0, gap=0.05, belt=0.3, leg=1.5, strain=0.1, steps=10):
    """A soft belt laid over a fixed pulley (a ring of `radius`), `gap` mm off it: half a turn of
    contact and two straight legs hanging down. The left leg's end is pulled down by a force that
    stretches the belt by about `strain`; the right leg's end is held. Returns (result, pull, held
    end's reaction down, the tension's radius over the contact's)."""
    def disc(r):  # a polygon of sides about h
        return Point(0, 0).buffer(r, quad_segs=int(np.ceil(np.pi * r / 2 / h)))

    inner, outer = radius + gap, radius + gap + belt
    ring = disc(radius).difference(Point(0, 0).buffer(radius - 0.4, quad_segs=64))
    arc = Point(0, 0).buffer(outer, quad_segs=128).difference(disc(inner)).intersection(box(-outer, 0, outer, outer))
    strap = shapely.union_all([arc, box(inner, -leg, outer, 0), box(-outer, -leg, -inner, 0)])
    mesh = mesh_polygon(shapely.MultiPolygon([ring, strap]), h, regions={"ring": ring, "belt": strap})
    p, nodes = mesh.points, mesh.node_sets["belt"]
    ends = nodes[p[nodes, 1] < -leg + 1e-9]
    pulled, held = ends[p[ends, 0] < 0], ends[p[ends, 0] > 0]
    pull = strain * 6 * MATERIAL.c10 * belt  # N, on a belt 1 mm thick: E = 6 C10 for Neo-Hookean
    dhat = 0.03
    contact = BarrierContact.from_mesh(mesh, dhat=dhat, kappa=barrier_stiffness(MU, dhat), friction=mu)
    res = solve(ElasticModel(mesh, MATERIAL),
                [Fixed(mesh.node_sets["ring"]), Fixed(held), NodalForce(pulled, (0.0, -pull / len(pulled)))],
                potentials=[contact], options=SolverOptions(steps=steps))
    return res, pull, -res.reactions[-1][held].sum(axis=0)[1], (inner + belt / 2) / inner


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_a_belt_over_a_pulley_holds_the_capstan_ratio(mu):
    """Euler-Eytelwein: a belt slipping over half a turn of a pulley holds T_held = T_pulled exp(-mu pi).
    A belt of finite thickness carries its tension at its mid-line, radius rho, against friction at the
    contact, radius R: rho dT = mu T R dtheta, so exp(-mu pi R / rho) (0.407 at mu = 0.3). The contact is
    a polygon of 0.3 mm sides, each vertex of the belt sliding over the ring's kinks; the ratio is within
    2 % of the closed form (and was at 0.6, 0.3 and 0.15 mm, with linear and quadratic triangles,
    docs/docking.md). At the paper's mu = 1 it is not, on any slip rule tried: see docs/docking.md, "Friction
    carried from step to step"."""
    res, pull, held, stretch = _belt_over_a_pulley(mu)
    assert res.converged, res.reason
    assert held > 0.2 * pull
    assert held / pull == pytest.approx(np.exp(-mu * np.pi / stretch), rel=0.02), (held / pull, mu)
