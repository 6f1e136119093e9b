"""IPC barrier contact: derivatives, agreement with ipctk, collision-free steps, friction."""

import ipctk
import numpy as np
import pytest

from fem.contact import BarrierContact, _onset, barrier_stiffness

# Relative agreement with ipctk: round-off of float64 sums of O(100) barrier terms (seen: 1e-13).
_MATCH = 1e-10
# Relative error of central differences with step 1e-7 mm on O(1) coordinates (seen: 6e-10).
_FD = 1e-7


def _loop(corners, n):
    """Closed CCW polyline through ``corners`` with ``n`` segments per side."""
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        pts.append(a + t * (b - a))
    pts = np.concatenate(pts)
    m = len(pts)
    return pts, np.column_stack([np.arange(m), (np.arange(m) + 1) % m])


def _boxes(gap, n=8, shift=0.3):
    """Two unit squares, the second above the first by ``gap`` and shifted right."""
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p1, e1 = _loop(sq, n)
    p2, e2 = _loop(sq + [shift, 1.0 + gap], n)
    return np.vstack([p1, p2]), np.vstack([e1, e2 + len(p1)]), len(p1)


def _comb():
    """One body shaped like a U whose arms' inner faces are 0.2 apart: self-contact."""
    corners = np.array([[0, 0], [3, 0], [3, 2], [1.6, 2], [1.6, 0.5], [1.4, 0.5], [1.4, 2], [0, 2]], float)
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        k = max(1, int(round(np.linalg.norm(b - a) / 0.1)))
        t = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
        pts.append(a + t * (b - a))
    pts = np.concatenate(pts)
    m = len(pts)
    return pts, np.column_stack([np.arange(m), (np.arange(m) + 1) % m])


def _squeezed_comb(rng, close):
    """Comb with its right arm moved left by ``close`` (no crossing) and jittered."""
    pts, edges = _comb()
    x = pts.copy()
    x[pts[:, 0] > 1.5, 0] -= close * np.clip(pts[pts[:, 0] > 1.5, 1] / 2.0, 0, 1)
    x += rng.normal(scale=0.003, size=x.shape)
    return pts, edges, x


def _ipctk(points, edges, x, dhat, kappa):
    mesh = ipctk.CollisionMesh.build_from_full_mesh(np.asfortranarray(points),
                                                    np.asfortranarray(edges.astype(np.int32)))
    xv = np.asfortranarray(mesh.vertices(x))
    col = ipctk.NormalCollisions()
    col.build(mesh, xv, dhat)
    pot = ipctk.BarrierPotential(dhat, kappa)
    grad = mesh.to_full_dof(pot.gradient(col, mesh, xv))
    hess = mesh.to_full_dof(pot.hessian(col, mesh, xv, project_hessian_to_psd=ipctk.PSDProjectionMethod.CLAMP))
    return pot(col, mesh, xv), grad.reshape(-1, 2), hess, len(col)


def _configs():
    rng = np.random.default_rng(7)
    out = []
    for k in range(3):
        pts, edges, n1 = _boxes(0.2)
        x = pts + rng.normal(scale=0.01, size=pts.shape)
        x[n1:, 1] -= 0.2 - 0.01 - 0.01 * k  # 0.01-0.03 apart, dhat 0.05
        out.append((pts, edges, x, 0.05))
    pts, edges, x = _squeezed_comb(rng, 0.18)
    out.append((pts, edges, x, 0.05))
    return out


@pytest.mark.parametrize("case", range(4))
def test_energy_gradient_and_hessian_match_ipctk(case):
    pts, edges, x, dhat = _configs()[case]
    kappa = 3.7
    c = BarrierContact(pts, edges, dhat=dhat, kappa=kappa)
    e_ref, g_ref, h_ref, n_col = _ipctk(pts, edges, x, dhat, kappa)
    assert n_col >= 5, "configuration must have active contacts"
    assert e_ref > 0
    assert c.energy(x) == pytest.approx(e_ref, rel=_MATCH)
    g = c.gradient(x)
    assert np.abs(g - g_ref).max() <= _MATCH * np.abs(g_ref).max()
    h = c.hessian(x, project=True)
    assert abs(h - h_ref).max() <= _MATCH * abs(h_ref).max()


def _fd_gradient(f, x, h):
    g = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        g[i] = (f(xp) - f(xm)) / (2 * h)
    return g


def _single_pair(kind):
    """A vertex (node 0 on a short edge 0-3) near edge 1-2, closest to its end a, its end b, or its interior."""
    p = {"a": [-0.02, 0.03], "b": [1.03, 0.02], "edge": [0.4, 0.03]}[kind]
    pts = np.array([p, [0.0, 0.0], [1.0, 0.0], [p[0] - 0.3, p[1] + 0.5]])
    return pts, np.array([[1, 2], [0, 3]])


@pytest.mark.parametrize("kind", ["a", "b", "edge"])
def test_gradient_and_hessian_match_finite_differences_per_distance_type(kind):
    pts, edges = _single_pair(kind)
    c = BarrierContact(pts + [[0.0, 0.1], [0, 0], [0, 0], [0, 0.1]], edges, dhat=0.06, kappa=2.0)
    x = pts
    assert 0 < c.min_distance(x) < c.dhat
    g = c.gradient(x)
    g_fd = _fd_gradient(c.energy, x, 1e-7)
    assert np.abs(g - g_fd).max() <= _FD * np.abs(g).max()
    H = c.hessian(x, project=False).toarray()
    H_fd = np.stack([_fd_gradient(lambda y, i=i: c.gradient(y).ravel()[i], x, 1e-7).ravel() for i in range(x.size)])
    assert np.abs(H - H_fd).max() <= _FD * np.abs(H).max()
    assert np.allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())


def test_gradient_and_hessian_match_finite_differences_on_self_contact():
    pts, edges, x, dhat = _configs()[3]
    c = BarrierContact(pts, edges, dhat=dhat, kappa=1.0)
    rng = np.random.default_rng(3)
    v = rng.normal(size=x.shape)
    h = 1e-7
    slope = (c.energy(x + h * v) - c.energy(x - h * v)) / (2 * h)
    assert slope == pytest.approx(np.sum(c.gradient(x) * v), rel=_FD)
    Hv = c.hessian(x, project=False) @ v.ravel()
    Hv_fd = ((c.gradient(x + h * v) - c.gradient(x - h * v)) / (2 * h)).ravel()
    assert np.abs(Hv - Hv_fd).max() <= _FD * np.abs(Hv).max()


def test_projected_hessian_is_psd_and_changes_only_indefinite_blocks():
    pts, edges, x, dhat = _configs()[0]
    c = BarrierContact(pts, edges, dhat=dhat, kappa=1.0)
    H = c.hessian(x, project=True).toarray()
    Hraw = c.hessian(x, project=False).toarray()
    scale = np.abs(Hraw).max()
    assert np.array_equal(c.hessian(x).toarray(), Hraw), "exact unless asked (the solver asks on non-descent)"
    projecting = BarrierContact(pts, edges, dhat=dhat, kappa=1.0, project=True)
    assert np.array_equal(projecting.hessian(x).toarray(), H)
    assert np.linalg.eigvalsh(Hraw).min() < -1e-6 * scale, "raw barrier Hessian is indefinite here"
    assert np.linalg.eigvalsh(H).min() >= -1e-10 * scale
    assert np.allclose(H, H.T, atol=1e-12 * scale)


def test_no_energy_beyond_dhat_and_infinite_at_contact():
    pts, edges, n1 = _boxes(0.2)
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    x = pts.copy()
    x[n1:, 1] -= 0.2 - 0.0501
    assert c.energy(x) == 0.0
    assert not c.gradient(x).any()
    assert c.hessian(x).nnz == 0
    x[n1:, 1] -= 0.0501
    assert c.energy(x) == np.inf


def test_pairs_follow_the_state_through_the_cache_of_the_last_one():
    # The active pairs are cached for the last state asked: alternating states, one array changed in
    # place between them, must give each state's own energy and gradient, as a fresh contact does.
    pts, edges, n1 = _boxes(0.2)
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    far, near = pts.copy(), pts.copy()
    near[n1:, 1] -= 0.2 - 0.02
    x = far.copy()
    for state in (near, far, near, near, far):
        x[:] = state
        fresh = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
        assert c.energy(x) == fresh.energy(state)
        assert np.array_equal(c.gradient(x), fresh.gradient(state))
    assert c.energy(near) > 0 and c.energy(far) == 0.0


def _first_crossing(x0, x1, edges, verts, t_max):
    """Exact earliest time in [0, t_max] a vertex lies on a non-incident edge, or None."""
    v, e = np.meshgrid(verts, np.arange(len(edges)), indexing="ij")
    v, e = v.ravel(), e.ravel()
    keep = (v != edges[e, 0]) & (v != edges[e, 1])
    v, a, b = v[keep], edges[e[keep], 0], edges[e[keep], 1]
    u0, du = x0[b] - x0[a], (x1[b] - x0[b]) - (x1[a] - x0[a])
    w0, dw = x0[v] - x0[a], (x1[v] - x0[v]) - (x1[a] - x0[a])

    def cross(p, q):
        return p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]

    # cross(b - a, p - a) = c2 t^2 + c1 t + c0 vanishes when the vertex is on the edge's line.
    c2, c1, c0 = cross(du, dw), cross(u0, dw) + cross(du, w0), cross(u0, w0)
    disc = c1**2 - 4 * c2 * c0
    real = disc >= 0
    sq = np.sqrt(np.where(real, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        quad = np.abs(c2) > 1e-14 * (np.abs(c1) + np.abs(c0))
        roots = [np.where(quad, (-c1 - sq) / (2 * c2), -c0 / c1), np.where(quad, (-c1 + sq) / (2 * c2), np.nan)]
    first = None
    for t in roots:
        ok = real & np.isfinite(t) & (t >= 0) & (t <= t_max)
        with np.errstate(invalid="ignore"):  # where there is no root (t inf or nan) `ok` is already False
            u, w = u0 + t[:, None] * du, w0 + t[:, None] * dw
            alpha = np.sum(u * w, axis=1) / np.sum(u * u, axis=1)
        ok &= (alpha >= -1e-12) & (alpha <= 1 + 1e-12)
        if ok.any():
            first = min(t[ok].min(), first if first is not None else np.inf)
    return first


def test_max_step_never_lets_a_vertex_cross_an_edge():
    rng = np.random.default_rng(11)
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    blocked = 0
    for trial in range(12):
        p1, e1 = _loop(sq, 3)
        p2, e2 = _loop(sq * 0.6 + [rng.uniform(-0.3, 0.7), 1.1], 3)
        pts, edges = np.vstack([p1, p2]), np.vstack([e1, e2 + len(p1)])
        c = BarrierContact(pts, edges, dhat=0.02, kappa=1.0)
        dx = rng.normal(scale=0.1, size=pts.shape)
        dx[len(p1):] += [rng.uniform(-0.5, 0.5), -rng.uniform(0.3, 2.5)]
        verts = np.unique(edges)
        t = c.max_step(pts, dx)
        assert 0 < t <= 1
        assert _first_crossing(pts, pts + dx, edges, verts, t) is None
        assert not c.has_intersections(pts + t * dx)
        hit = _first_crossing(pts, pts + dx, edges, verts, 1.0)
        if hit is not None:
            blocked += 1
            assert t < hit
    assert blocked >= 6, "most trajectories must cross without the step limit"


def test_max_step_stops_a_body_folding_through_itself():
    pts, edges = _comb()
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    verts = np.unique(edges)
    rng = np.random.default_rng(2)
    arm = pts[:, 0] > 1.5
    for trial in range(4):
        dx = rng.normal(scale=0.02, size=pts.shape)
        dx[arm, 0] -= rng.uniform(0.3, 0.6) * np.clip(pts[arm, 1] / 2.0, 0, 1)  # right arm swings through the left
        t = c.max_step(pts, dx)
        hit = _first_crossing(pts, pts + dx, edges, verts, 1.0)
        assert hit is not None
        assert t < hit
        assert not c.has_intersections(pts + t * dx)


def test_max_step_is_one_for_a_free_step():
    pts, edges, n1 = _boxes(0.5)
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    dx = np.zeros_like(pts)
    dx[n1:, 1] = -0.2
    assert c.max_step(pts, dx) == 1.0


def test_a_long_step_is_checked_in_pieces_and_stops_where_the_first_crossing_is():
    # The upper square falls 8 mm onto the lower one from 5 mm above it, turned and drifting sideways: its
    # lowest corner meets the lower square's top at 5 / 8 of the step, in the fourth of five 1.75 mm pieces.
    pts, edges, n1 = _boxes(5.0)
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    assert c.sweep == pytest.approx(0.25 * 7.0)  # a quarter of the 7 mm height of the two
    dx = np.zeros_like(pts)
    dx[n1:] = [0.4, -8.0]
    verts = np.unique(edges)
    hit = _first_crossing(pts, pts + dx, edges, verts, 1.0)
    assert hit == pytest.approx(5.0 / 8.0)
    t = c.max_step(pts, dx)
    whole = BarrierContact(pts, edges, dhat=0.05, kappa=1.0, sweep=np.inf).max_step(pts, dx)
    # ipctk stops a vertex 1e-4 mm short of an edge (its CCD's minimum separation) over the 8 mm fall.
    assert hit - 2e-4 / 8.0 < t < hit
    assert t == pytest.approx(whole, rel=1e-6)
    assert _first_crossing(pts, pts + dx, edges, verts, t) is None
    # Moving away as far: every piece is free.
    assert c.max_step(pts, -dx) == 1.0
    with pytest.raises(ValueError, match="sweep=0"):
        BarrierContact(pts, edges, dhat=0.05, sweep=0)


def test_default_dhat_and_stiffness():
    pts, edges, _ = _boxes(0.5, n=10)
    c = BarrierContact(pts, edges, kappa=barrier_stiffness(mu=0.1556, dhat=0.05))
    assert c.dhat == pytest.approx(0.05)  # half the 0.1 mm edge
    assert c.kappa == pytest.approx(0.1556 / 0.05**2)
    tight, edges2, _ = _boxes(0.04, n=10)
    default = BarrierContact(tight, edges2)
    assert default.dhat == pytest.approx(0.02)  # half the rest gap
    assert default.kappa == pytest.approx(barrier_stiffness(2 * 0.0778, 0.02))  # Dragon Skin 10, 1 mm


def test_bad_input_names_the_argument():
    pts, edges, _ = _boxes(0.04, n=10)
    with pytest.raises(ValueError, match="dhat=0.05"):
        BarrierContact(pts, edges, dhat=0.05)
    with pytest.raises(ValueError, match="kappa"):
        BarrierContact(pts, edges, kappa=-1.0)
    with pytest.raises(ValueError, match="boundary_edges"):
        BarrierContact(pts, edges + len(pts))
    c = BarrierContact(pts, edges)
    with pytest.raises(ValueError, match="x: shape"):
        c.energy(pts[:-1])
    with pytest.raises(ValueError, match="dx: largest component nan"):
        c.max_step(pts, np.full_like(pts, np.nan))
    with pytest.raises(ValueError, match="mu"):
        barrier_stiffness(mu=0.0, dhat=0.1)


def test_friction_derivatives_match_finite_differences():
    pts, edges, x, dhat = _configs()[0]
    c = BarrierContact(pts, edges, dhat=dhat, kappa=1.0, friction=1.0, slip_eps=0.01)
    c.begin_step(x)
    rng = np.random.default_rng(5)
    # Slips both inside and beyond the stick zone.
    y = x + rng.normal(scale=0.006, size=x.shape)
    f = c.friction
    assert f.energy(y) > 0
    v = rng.normal(size=x.shape)
    h = 1e-7
    slope = (f.energy(y + h * v) - f.energy(y - h * v)) / (2 * h)
    assert slope == pytest.approx(np.sum(f.gradient(y) * v), rel=_FD)
    Hv = f.hessian(y) @ v.ravel()
    Hv_fd = ((f.gradient(y + h * v) - f.gradient(y - h * v)) / (2 * h)).ravel()
    assert np.abs(Hv - Hv_fd).max() <= _FD * np.abs(Hv).max()


def _newton_rigid(c, x, force, moving, tol):
    """Minimise c.energy - force . x over translations of the nodes ``moving`` (damped Newton)."""
    P = np.kron(np.ones((len(moving), 1)), np.eye(2))
    dofs = (2 * moving[:, None] + np.arange(2)).ravel()

    x_in = x.copy()

    def total(y):
        return c.energy(y) - np.sum(force * (y - x_in))

    for it in range(100):
        g = P.T @ (c.gradient(x) - force).ravel()[dofs]
        if np.abs(g).max() < tol:
            return x, it
        K = P.T @ c.hessian(x).toarray()[np.ix_(dofs, dofs)] @ P
        dx = np.zeros_like(x)
        dx[moving] = -np.linalg.solve(K + 1e-9 * np.trace(K) * np.eye(2), g)
        t = c.max_step(x, dx)
        e0 = total(x)
        while total(x + t * dx) > e0 + 1e-14 * abs(e0):
            t *= 0.5
        x = x + t * dx
    raise AssertionError("Newton did not converge")


def _press_and_push(normal, tangential, mu, eps):
    """A small free triangle pressed onto a fixed edge, then pushed sideways: translations only."""
    pts = np.array([[-5.0, 0.0], [5.0, 0.0], [0.0, 0.04], [0.0, 1.0], [-1.0, 1.0]])
    edges = np.array([[0, 1], [2, 3], [3, 4], [4, 2]])
    moving = np.array([2, 3, 4])
    force = np.zeros_like(pts)
    force[moving] = [0.0, -normal / 3]
    x = pts.copy()
    x[moving, 1] -= 0.02  # inside the barrier band, so the press has a stiffness
    press = BarrierContact(pts, edges, dhat=0.03, kappa=100.0)
    x, _ = _newton_rigid(press, x, force, moving, 1e-12)
    c = BarrierContact(pts, edges, dhat=0.03, kappa=100.0, friction=mu, slip_eps=eps)
    c.begin_step(x)
    x_start = x.copy()
    force[moving, 0] = tangential / 3
    for _lag in range(3):
        x, _ = _newton_rigid(c, x, force, moving, 1e-12)
        c.commit(x)
    return x, x[2] - x_start[2], c


def test_friction_sticks_below_coulomb_limit_with_the_mollifier_slip():
    mu, eps, N = 1.0, 1e-3, 0.5
    for F in (0.1, 0.3, 0.45):
        _, slip, c = _press_and_push(N, F, mu, eps)
        # f1(y) = F / (mu N) at equilibrium => y = eps (1 - sqrt(1 - F / (mu N))).
        assert slip[0] == pytest.approx(eps * (1 - np.sqrt(1 - F / (mu * N))), rel=1e-6)
        assert abs(slip[1]) < 1e-9


def test_friction_resists_sliding_with_exactly_mu_times_the_normal_force():
    mu, eps, N = 0.7, 1e-3, 0.5
    x0, _, c = _press_and_push(N, 0.0, mu, eps)  # pressed, lagged at equilibrium: lambda = N
    shift = np.zeros_like(x0)
    shift[2:, 0] = 1.0
    slips = np.array([0.01, 0.1, 1.0])
    work = np.array([c.friction.energy(x0 + u * shift) for u in slips])
    # Beyond the stick zone the dissipation grows as mu N |u| (+ eps / 3 - eps).
    assert np.allclose(np.diff(work) / np.diff(slips), mu * N, rtol=1e-9)


def test_a_new_step_carries_each_contacts_stick_and_its_slide():
    """Return mapping (`Friction.begin_step`): a stuck contact keeps its stick force into the next step, so
    the state stays in balance under the same push; one slid far past ``eps`` starts the next step resisting
    with mu N in the direction it slid, not from zero (IPC's per-step slip started both from zero)."""
    mu, eps, N, F = 1.0, 1e-3, 0.5, 0.3
    x, slip, c = _press_and_push(N, F, mu, eps)
    assert 0 < slip[0] < eps
    moving = np.array([2, 3, 4])
    held = -c.friction.gradient(x)[moving].sum(axis=0)  # the friction force
    assert held[0] == pytest.approx(-F, rel=1e-6)  # balances the push
    c.begin_step(x)
    assert -c.friction.gradient(x)[moving].sum(axis=0) == pytest.approx(held, rel=1e-9, abs=1e-12)
    slid = x.copy()
    slid[moving, 0] += 0.1
    c.begin_step(slid)
    resisting = -c.friction.gradient(slid)[moving].sum(axis=0)
    assert resisting[0] == pytest.approx(-mu * N, rel=1e-3)
    back = slid.copy()
    back[moving, 0] -= 2.5 * eps  # the way back: the stick unwinds over 2 eps, then resists the other way
    assert -c.friction.gradient(back)[moving].sum(axis=0)[0] == pytest.approx(mu * N, rel=1e-3)


def test_a_state_handed_in_contact_starts_without_a_slip_history():
    """A solve handed a state already in contact (`fem.solve(initial=...)`, a state mapped from another mesh)
    starts its friction from that state: slid 0.1 mm from rest, the triangle is not pushed back towards it."""
    pts = np.array([[-5.0, 0.0], [5.0, 0.0], [0.0, 0.04], [0.0, 1.0], [-1.0, 1.0]])
    edges = np.array([[0, 1], [2, 3], [3, 4], [4, 2]])
    moving = np.array([2, 3, 4])
    x = pts.copy()
    x[moving] += [0.1, -0.02]
    c = BarrierContact(pts, edges, dhat=0.03, kappa=100.0, friction=1.0, slip_eps=1e-3)
    c.begin_step(x)
    assert len(c.friction._pairs) > 0
    assert np.abs(c.friction.gradient(x)).max() == 0.0
    c.commit(x)
    c.begin_step(x)  # in contact at its last lag now: carried, and still unstressed
    assert np.abs(c.friction.gradient(x)).max() == 0.0


def test_a_contact_formed_while_sliding_slips_from_where_it_formed():
    """A triangle moved in one step from 0.1 mm above an edge to 0.01 mm, 0.3 mm sideways: its vertex comes
    within dhat = 0.03 mm at 7/9 of the straight path (`_onset`), and slides 0.3 * 2/9 = 0.067 mm after, far
    past eps, so the lag finds it resisting with mu lambda at once. Slipping from where the lag first found it
    (the end of the step), it did not resist at all."""
    pts = np.array([[-5.0, 0.0], [5.0, 0.0], [0.0, 0.1], [0.0, 1.0], [-1.0, 1.0]])
    edges = np.array([[0, 1], [2, 3], [3, 4], [4, 2]])
    moving = np.array([2, 3, 4])
    c = BarrierContact(pts, edges, dhat=0.03, kappa=100.0, friction=0.5, slip_eps=1e-3)
    c.begin_step(pts)
    assert len(c.friction._pairs) == 0
    x = pts.copy()
    x[moving] += [0.3, -0.09]
    assert _onset(pts, x, np.array([[2, 0, 1]]), 0.03) == pytest.approx([7 / 9], abs=1e-9)
    c.commit(x)
    force = -c.friction.gradient(x)[moving].sum(axis=0)
    assert force[0] == pytest.approx(-c.friction._weight.sum(), rel=1e-9)  # -mu lambda: full slip
    assert force[0] < 0


def test_from_mesh_restricts_contact_to_named_parts():
    from shapely.geometry import box

    from fem import mesh_polygon

    lower, upper = box(0.0, 0.0, 2.0, 1.0), box(0.5, 1.1, 1.5, 2.1)
    mesh = mesh_polygon(lower.union(upper), 0.25, regions={"lower": lower, "upper": upper})
    x = mesh.points.copy()
    x[x[:, 1] > 1.05, 1] -= 0.08  # 0.02 mm apart
    both = BarrierContact.from_mesh(mesh, dhat=0.05)
    only_upper = BarrierContact.from_mesh(mesh, dhat=0.05, parts=["upper"])
    assert both.energy(x) > 0
    assert only_upper.energy(x) == 0.0
    assert set(np.unique(only_upper.boundary_edges)) <= set(mesh.node_sets["upper"])
    with pytest.raises(ValueError, match="parts"):
        BarrierContact.from_mesh(mesh, parts=["shell"])


def test_skipping_neighbours_leaves_out_only_the_pairs_one_step_apart_that_start_within_dhat():
    """An open chain with a short bevel at a corner, as a curved side's two segments make it.

    Node 3, the bevel's mid node, lies 0.035 from the edge (1, 2) before it, and nodes 2 and 4 as close to
    the bevel's far halves: closer than dhat = 0.05, which the plain barrier therefore refuses. With
    ``skip_neighbours`` those pairs neither repel nor stop a step through them. A pair one step apart that
    starts farther off still repels, and a pair farther along still stops a step.
    """
    pts = np.array([[0.0, 0.0], [0.5, 0.0], [0.95, 0.0], [0.975, 0.025], [1.0, 0.05], [1.0, 0.5]])
    edges = np.column_stack([np.arange(5), np.arange(1, 6)])
    with pytest.raises(ValueError, match="dhat"):
        BarrierContact(pts, edges, dhat=0.05, kappa=1.0)
    c = BarrierContact(pts, edges, dhat=0.05, kappa=1.0, skip_neighbours=True)
    assert c.energy(pts) == 0.0
    through = np.zeros_like(pts)
    through[3] = (-0.06, -0.04)  # the bevel's mid node through the edge (1, 2)
    assert c.max_step(pts, through) == 1.0
    folded = pts.copy()
    folded[0] = (0.7, 0.03)  # node 0 folded back over the edge (1, 2), one step on, 0.5 off at rest
    assert c.energy(folded) > 0
    beyond = np.zeros_like(pts)
    beyond[4] = (-0.15, -0.1)  # node 4 through the edge (1, 2), two steps on
    assert c.max_step(pts, beyond) < 0.6


def test_contact_through_the_mid_nodes_of_quadratic_sides():
    """``mid_nodes=True``: the polyline through every boundary node of a quadratic mesh, neighbours skipped.

    It follows a bent side closer than the chords do: a strip bent so that its lower edge is a circle of
    radius R = 1, elements of h = 0.5; the chords stand off that circle by h^2 / (8 R) = 0.031, the half-sides
    by about a quarter of it.
    """
    from shapely.geometry import box

    from fem import mesh_polygon

    mesh = mesh_polygon(box(0.0, 0.0, 3.0, 0.5), 0.5).quadratic()
    chords, curved = BarrierContact.from_mesh(mesh), BarrierContact.from_mesh(mesh, mid_nodes=True)
    np.testing.assert_array_equal(curved.boundary_edges, mesh.boundary_edges)
    np.testing.assert_array_equal(chords.boundary_edges, mesh.boundary_sides)
    assert len(curved.boundary_edges) == 2 * len(chords.boundary_edges)
    r = 1.0 + mesh.points[:, 1]  # the lower edge onto the unit circle, the strip's length along it
    bent = np.column_stack([r * np.sin(mesh.points[:, 0]), r * np.cos(mesh.points[:, 0])])

    def stand_off(edges):  # largest distance inside the unit circle of the midpoint of a lower-edge segment
        lower = edges[(mesh.points[edges, 1] < 1e-9).all(axis=1)]
        return float((1.0 - np.linalg.norm(0.5 * (bent[lower[:, 0]] + bent[lower[:, 1]]), axis=1)).max())

    h = np.diff(np.sort(mesh.points[mesh.points[:, 1] < 1e-9][:, 0])).max() * 2  # the longest lower side
    assert stand_off(chords.boundary_edges) == pytest.approx(h**2 / 8, rel=0.05)
    assert stand_off(curved.boundary_edges) == pytest.approx(h**2 / 32, rel=0.05)
    # a linear mesh has no mid nodes: the same corner polygon either way
    linear = mesh_polygon(box(0.0, 0.0, 3.0, 0.5), 0.5)
    np.testing.assert_array_equal(BarrierContact.from_mesh(linear, mid_nodes=True).boundary_edges,
                                  linear.boundary_sides)
