"""Self-contact of 2D boundaries: the IPC log barrier, a collision-free step and lagged friction.

Every boundary vertex is paired with every boundary edge it is not incident
to, across bodies and within one body (a lattice folding onto itself); with
``skip_neighbours`` also not with an edge one step along the boundary from it
that lies within ``dhat`` at rest (a curved side drawn as two segments through
its mid node, at a sharp corner). A pair
closer than ``dhat`` adds ``kappa * b(s, dhat^2)`` to the total potential, with
``s`` the squared unsigned point-edge distance and
``b(s, t) = -(s - t)^2 ln(s / t)``; this is ipctk's ``BarrierPotential`` on an
IPC-type ``NormalCollisions`` set (there a pair whose closest point is an edge
end becomes a weighted vertex-vertex collision with the same value). The
barrier alone cannot see a crossing, so the solver must cap every step with
:meth:`BarrierContact.max_step`.

Units follow the FEM (mm, N, MPa): ``dhat`` in mm and ``kappa`` in N/mm^3, so
that ``kappa * b`` (b in mm^4) is an energy in N mm.
"""

import contextlib

import ipctk
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import warp as wp
from scipy.spatial import cKDTree

from fem import _contact_kernels as _k
from fem.materials import DRAGON_SKIN_10_C10

_DEVICE = "cpu"


def barrier_stiffness(mu: float, dhat: float, thickness: float = 1.0, scale: float = 1.0) -> float:
    """Barrier stiffness ``kappa`` (N/mm^3) scaled by the material's shear modulus.

    ``kappa = scale * mu * thickness / dhat^2``: at a gap of ``dhat / 2`` a pair
    then pushes with ``4.33 * scale * mu * thickness * dhat`` (N), the force of a
    pressure of about ``scale * mu`` on a boundary edge of length ``2 dhat``.

    Args:
        mu: shear modulus of the softest body in contact, MPa (> 0).
        dhat: barrier activation distance, mm (> 0).
        thickness: out-of-plane thickness the FEM energy is integrated over, mm (> 0).
        scale: dimensionless multiplier (> 0).
    """
    for name, value in (("mu", mu), ("dhat", dhat), ("thickness", thickness), ("scale", scale)):
        if not value > 0:
            raise ValueError(f"barrier_stiffness: {name}={value!r} must be > 0")
    return scale * mu * thickness / dhat**2


class BarrierContact:
    """IPC barrier between all boundary vertices and non-incident boundary edges.

    Implements the solver's potential interface: ``energy``, ``gradient``,
    ``hessian`` (exact, or PSD-projected with ``project=True``), ``max_step``,
    ``update`` and ``commit``. Candidate pairs
    are rebuilt at every new configuration, so line-search trial states never
    miss a pair. With ``friction > 0`` the energy also holds lagged smoothed
    Coulomb friction (see :class:`Friction`).

    Args:
        rest_points: rest node positions, (n_nodes, 2), mm.
        boundary_edges: (k, 2) node ids of the boundary segments taking part.
        dhat: activation distance, mm; pairs closer than this repel. ``None``
            picks half the median boundary edge length (capped below the
            smallest rest gap). Must be below the smallest rest distance of a
            vertex to a non-incident edge, or the rest state would be loaded.
        kappa: barrier stiffness, N/mm^3; ``None`` =
            ``barrier_stiffness(mu, dhat)`` for Dragon Skin 10 (mu = 2 C10) at
            1 mm thickness. Pass :func:`barrier_stiffness` of your material.
        friction: Coulomb coefficient (0 = frictionless; the paper uses 1.0).
        slip_eps: slip length, mm, below which friction is a smooth stick
            (the ``f1`` mollifier); ``None`` = ``0.01 * dhat``.
        project: what :meth:`hessian` returns when not told: False (default),
            the exact Hessian, for far fewer Newton iterations while the
            elastic stiffness keeps the tangent positive definite (the solver
            asks for ``project=True`` when a step is not a descent direction);
            True, each pair's block projected to PSD.
        skip_neighbours: False (default) pairs a vertex with every edge it is
            not an end of. True leaves out a vertex and an edge one step along
            the boundary from it (an end of the edge is the vertex's neighbour)
            where they lie within ``dhat`` at rest, in the barrier and in the
            collision-free step; the rest gap that bounds ``dhat`` is then
            taken over the other pairs. For a boundary through the mid nodes of
            quadratic sides: at a sharp corner a short side's mid node sits
            closer to the next side's first segment than any real gap, and
            only a fold of the boundary there could close that gap.
        sweep: longest nodal move along x or y, mm, that :meth:`max_step`
            checks in one piece; ``None`` = a quarter of the larger side of the boundary's
            rest bounding box; ``inf`` checks every step in one piece.
    """

    def __init__(
        self,
        rest_points: np.ndarray,
        boundary_edges: np.ndarray,
        dhat: float | None = None,
        kappa: float | None = None,
        friction: float = 0.0,
        slip_eps: float | None = None,
        project: bool = False,
        skip_neighbours: bool = False,
        sweep: float | None = None,
    ):
        points = np.ascontiguousarray(rest_points, dtype=np.float64)
        edges = np.ascontiguousarray(boundary_edges, dtype=np.int64)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(f"rest_points: shape {points.shape}, expected (n_nodes, 2)")
        if edges.ndim != 2 or edges.shape[1] != 2 or len(edges) == 0:
            raise ValueError(f"boundary_edges: shape {edges.shape}, expected (k >= 1, 2)")
        if edges.min() < 0 or edges.max() >= len(points):
            raise ValueError(
                f"boundary_edges: node ids span [{edges.min()}, {edges.max()}], valid range [0, {len(points) - 1}]"
            )
        if np.any(edges[:, 0] == edges[:, 1]):
            raise ValueError("boundary_edges: an edge joins a node to itself")
        if kappa is not None and not kappa > 0:
            raise ValueError(f"kappa={kappa!r} must be > 0 (N/mm^3)")
        if not friction >= 0:
            raise ValueError(f"friction={friction!r} must be >= 0")
        if sweep is not None and not sweep > 0:
            raise ValueError(f"sweep={sweep!r} mm must be > 0 (or None for a quarter of the boundary's extent)")
        self._n = len(points)
        self._edges = edges
        self._verts = np.unique(edges)
        # (vertex, edge) keys v * len(edges) + e of the pairs left out, sorted. The rest gap is sought
        # without every pair one step apart; dhat then leaves out only those of them within it at rest.
        neighbours = _neighbour_pairs(edges, len(points)) if skip_neighbours else None
        lengths = np.linalg.norm(points[edges[:, 1]] - points[edges[:, 0]], axis=1)
        if lengths.min() <= 0:
            raise ValueError("boundary_edges: an edge has zero length at rest")
        extent = float(np.ptp(points[self._verts], axis=0).max())  # the boundary's larger side at rest
        gap = self._min_rest_gap(points, lengths, neighbours, extent)
        if dhat is None:
            dhat = min(0.5 * float(np.median(lengths)), 0.5 * gap)
        elif not 0 < dhat < gap:
            raise ValueError(
                f"dhat={dhat!r} mm: must lie in (0, {gap:.6g}), the smallest rest distance "
                "between a boundary vertex and a non-incident boundary edge"
                + (" more than one step along the boundary from it" if skip_neighbours else "")
            )
        self._dhat = float(dhat)
        if skip_neighbours:
            v, e = np.divmod(neighbours, len(edges))
            near = self._sq_distances(points, np.column_stack([v, edges[e]]).astype(np.int32)) < self._dhat**2
        self._skip = neighbours[near] if skip_neighbours else None
        self._kappa = float(barrier_stiffness(2 * DRAGON_SKIN_10_C10, self._dhat) if kappa is None else kappa)
        self._rest = points
        self._sweep = 0.25 * extent if sweep is None else float(sweep)
        self._ipc_mesh = ipctk.CollisionMesh.build_from_full_mesh(
            np.asfortranarray(points), np.asfortranarray(edges.astype(np.int32))
        )
        if skip_neighbours:
            self._ipc_mesh.can_collide = _skip_filter(self._ipc_mesh, edges, self._skip)
        self._project = bool(project)
        self._cache_key = None
        self._cache = None
        self._active_key = None
        self._active_pairs = None
        self.friction = None
        if friction > 0:
            self.friction = Friction(self, friction, 0.01 * self._dhat if slip_eps is None else slip_eps)

    @classmethod
    def from_mesh(cls, mesh, dhat=None, kappa=None, friction=0.0, slip_eps=None, project=False, parts=None,
                  mid_nodes=False, sweep=None):
        """Contact on a :class:`fem.mesh.Mesh`'s boundary.

        By default the boundary is the polygon of the element corners
        (`Mesh.boundary_sides`): for quadratic elements the mid-side nodes take
        no part, so a side is its chord, and the curved side may cross another
        by its sagitta, h^2 / (8 R) for a side of length h bent to radius R
        (up to 0.34 mm on the docking lattice's 0.95 mm beams at h = 0.8 mm).

        ``mid_nodes=True`` (quadratic meshes): the polyline through every
        boundary node (`Mesh.boundary_edges`, two segments per side), which
        divides that sagitta by four, with ``skip_neighbours=True``: the mid
        node of a short side at a sharp corner sits closer to the next side
        than any real gap, and that pair takes part neither in the barrier nor
        in the collision-free step.

        ``parts``: names in ``mesh.node_sets``; only boundary edges with both
        ends in their union take part (``None`` = the whole boundary).
        """
        curved = mid_nodes and mesh.order == 2
        edges = np.asarray(mesh.boundary_edges if curved else mesh.boundary_sides)
        if parts is not None:
            missing = [p for p in parts if p not in mesh.node_sets]
            if missing:
                raise ValueError(f"parts: {missing} not in mesh.node_sets {sorted(mesh.node_sets)}")
            nodes = np.unique(np.concatenate([np.asarray(mesh.node_sets[p]) for p in parts]))
            edges = edges[np.isin(edges, nodes).all(axis=1)]
        return cls(mesh.points, edges, dhat=dhat, kappa=kappa, friction=friction, slip_eps=slip_eps, project=project,
                   skip_neighbours=curved, sweep=sweep)

    # -- parameters --------------------------------------------------------

    @property
    def dhat(self) -> float:
        """Activation distance, mm."""
        return self._dhat

    @property
    def kappa(self) -> float:
        """Barrier stiffness, N/mm^3."""
        return self._kappa

    @property
    def sweep(self) -> float:
        """Longest nodal move along x or y (mm) that :meth:`max_step` checks in one piece (the constructor's
        ``sweep``)."""
        return self._sweep

    @property
    def boundary_edges(self) -> np.ndarray:
        """(k, 2) node ids of the edges in contact."""
        return self._edges

    # -- candidates --------------------------------------------------------

    def _candidates(self, x: np.ndarray, radius: float, skip: np.ndarray | None) -> np.ndarray:
        """(m, 3) [vertex, a, b] of pairs whose distance may be below ``radius``, but for those in ``skip``
        (sorted keys ``v * len(edges) + e``, or None)."""
        # A vertex within `radius` of an edge is within half its length plus
        # `radius` of its midpoint: one tree-tree query with the longest edge,
        # then the exact per-edge bound.
        a = x[self._edges[:, 0]]
        b = x[self._edges[:, 1]]
        mid = 0.5 * (a + b)
        reach = 0.5 * np.linalg.norm(b - a, axis=1) + radius
        hits = cKDTree(x[self._verts]).sparse_distance_matrix(cKDTree(mid), float(reach.max()), output_type="ndarray")
        v, e = self._verts[hits["i"]], hits["j"]
        keep = (hits["v"] <= reach[e]) & (v != self._edges[e, 0]) & (v != self._edges[e, 1])
        if skip is not None and len(skip):
            keys = v * len(self._edges) + e
            keep &= skip[np.minimum(np.searchsorted(skip, keys), len(skip) - 1)] != keys
        return np.column_stack([v[keep], self._edges[e[keep]]]).astype(np.int32)

    def _min_rest_gap(self, points: np.ndarray, lengths: np.ndarray, skip: np.ndarray | None, span: float) -> float:
        # Grow the search radius until some non-incident pair (not in `skip`) is found, or it passes twice
        # `span`, the boundary's larger side.
        radius = float(np.median(lengths))
        while True:
            pairs = self._candidates(points, radius, skip)
            if len(pairs):
                s = self._sq_distances(points, pairs)
                if s.size and np.sqrt(s.min()) <= radius:
                    return float(np.sqrt(s.min()))
            if radius > 2 * span:
                return np.inf
            radius *= 2.0

    def _sq_distances(self, x: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        out = wp.zeros(len(pairs), dtype=wp.float64, device=_DEVICE)
        if len(pairs):
            wp.launch(
                _k._pair_sq_distance, dim=len(pairs), device=_DEVICE,
                inputs=[_vec2(x), wp.array(pairs, dtype=wp.vec3i, device=_DEVICE)], outputs=[out],
            )
        return out.numpy()

    def _active(self, x: np.ndarray) -> np.ndarray:
        # Cached for the last x: the solver asks for the energy, the gradient and the friction's
        # lag at one state in turn (on a docking solve 443 of 783 candidate searches repeated the
        # one before). Read-only, so that no caller can change the cached pairs.
        key = x.tobytes()
        if self._active_key != key:
            pairs = self._candidates(x, self._dhat, self._skip)
            pairs.setflags(write=False)
            self._active_key, self._active_pairs = key, pairs
        return self._active_pairs

    # -- potential interface -----------------------------------------------

    def energy(self, x: np.ndarray) -> float:
        """Barrier (and friction) energy at node positions ``x`` (n_nodes, 2), N mm; inf on contact."""
        x = self._check(x)
        pairs = self._active(x)
        total = 0.0
        if len(pairs):
            out = wp.zeros(len(pairs), dtype=wp.float64, device=_DEVICE)
            wp.launch(
                _k._barrier_energy, dim=len(pairs), device=_DEVICE,
                inputs=[_vec2(x), wp.array(pairs, dtype=wp.vec3i, device=_DEVICE), self._dhat**2, self._kappa],
                outputs=[out],
            )
            total = float(np.sum(out.numpy()))
        if self.friction is not None:
            total += self.friction.energy(x)
        return total

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Gradient of :meth:`energy`, (n_nodes, 2), N."""
        x = self._check(x)
        g = self._derivatives(x, self._project)[1].copy()
        if self.friction is not None:
            g += self.friction.gradient(x)
        return g

    def hessian(self, x: np.ndarray, project: bool | None = None) -> sp.coo_matrix:
        """Hessian of :meth:`energy`, (2 n_nodes, 2 n_nodes), DOFs [x0, y0, x1, ...], N/mm.

        A COO matrix whose duplicate entries add up: the caller's own
        conversion (``.tocsr()``) sums them once.

        With ``project`` True each pair's 6x6 block is projected to PSD
        (negative eigenvalues clamped to zero); False gives the exact Hessian;
        None takes the constructor's choice. The exact Hessian makes
        Newton converge far faster when the elastic stiffness keeps the total
        positive definite (39 instead of 446 iterations on two pressed
        blocks, 118 instead of 885 on an 11k-DOF collapsing lattice), so a
        solver should use it first and ask for the projection when the step
        is not a descent direction.
        """
        x = self._check(x)
        pairs, _, blocks = self._derivatives(x, self._project if project is None else bool(project))
        if self.friction is not None:
            pairs = np.concatenate([pairs, self.friction._pairs])
            blocks = np.concatenate([blocks, self.friction._eval(x)[2]])
        return _assemble(pairs, blocks, self._n)

    def max_step(self, x: np.ndarray, dx: np.ndarray) -> float:
        """Largest fraction in (0, 1] of step ``dx`` along which no vertex crosses an edge.

        Conservative continuous collision detection of the linear trajectory
        ``x + t dx`` (ipctk's Tight-Inclusion CCD); ``x`` must be intersection-free.

        A step that moves a node further than :attr:`sweep` along x or y is checked in pieces of
        at most that length, in order, up to the first piece that is not collision-free. The
        fraction is the same (to the CCD's tolerance), but ipctk's broad phase then pairs each
        vertex only with the edges within one piece's reach. Newton steps can be long: one of
        332 mm came in the lower docking solve at 0.999999 times the default current. On the
        lower docking mesh a 300 mm step in one piece paired 2.0 million vertex-edge candidates
        and took 6 s; in 9 mm pieces it took 0.095 s.
        """
        x = self._check(x)
        dx = self._check(dx, "dx")
        reach = float(np.abs(dx).max())
        if not np.isfinite(reach):
            raise ValueError(f"dx: largest component {reach}, expected a finite step (mm)")
        pieces = max(1, int(np.ceil(reach / self._sweep)))
        m = self._ipc_mesh
        start, v0 = 0.0, np.asfortranarray(m.vertices(x))
        with self._ipc_threads():
            for k in range(1, pieces + 1):
                end = k / pieces
                v1 = np.asfortranarray(m.vertices(x + end * dx))
                t = ipctk.compute_collision_free_stepsize(m, v0, v1)
                if t < 1.0:
                    break
                start, v0 = end, v1
            else:
                return 1.0
        # A zero step would stall the solver silently; the smallest positive
        # double tells it the step is blocked while staying in (0, 1].
        return float(max(start + t * (end - start), np.finfo(np.float64).tiny))

    def update(self, x: np.ndarray) -> None:
        """An accepted iterate: nothing to refresh, the friction stays lagged at the last converged state.

        Refreshing the friction's normal forces and tangents at every iterate would move the energy
        under Newton; where contacts change quickly (a lattice snapping shut) Newton then chases it
        and stops at its iteration limit. Like IPC's lagged friction, :meth:`commit` refreshes it.
        """
        self._check(x)

    def commit(self, x: np.ndarray) -> bool:
        """A converged (sub)step at ``x``: lag the friction's normal forces and tangents there.

        Nodes that stay in contact keep their slip origin; one that came into contact in the step slips
        from where it did (`Friction.update`). Returns whether the lagged friction acts on any pair
        (before or now), so that its refresh may have moved the equilibrium.
        """
        x = self._check(x)
        if self.friction is None:
            return False
        before = len(self.friction._pairs)
        self.friction.update(x)
        return bool(before or len(self.friction._pairs))

    def begin_step(self, x: np.ndarray) -> None:
        """Start a load step at the converged state ``x``: carry each contact's slip into it.

        The solver calls it before every (sub)step. The friction return-maps its slip origins there
        (`Friction.begin_step`): a contact keeps the stick it had, and one that slid keeps resisting
        with mu lambda in the direction it slid. Two rules it replaces, each of which a test here
        catches: slip from where each contact began pushed a contact slid one way and back towards
        where it began (a block dragged 0.8 mm and back showed no friction on the way back), and slip
        from each step's start (IPC's ``x - x^t``) let a contact held below mu N creep a little in every
        step (``tests/fem/test_contact_solver.py``).
        """
        x = self._check(x)
        if self.friction is not None:
            self.friction.begin_step(x)

    # -- diagnostics -------------------------------------------------------

    def min_distance(self, x: np.ndarray) -> float:
        """Smallest vertex-edge distance below ``dhat`` at ``x`` (mm), or inf if none."""
        x = self._check(x)
        pairs = self._active(x)
        s = self._sq_distances(x, pairs)
        return float(np.sqrt(s.min())) if s.size else np.inf

    def has_intersections(self, x: np.ndarray) -> bool:
        """True if two boundary edges cross at ``x`` (ipctk's exact test)."""
        x = self._check(x)
        with self._ipc_threads():
            return bool(ipctk.has_intersections(self._ipc_mesh, np.asfortranarray(self._ipc_mesh.vertices(x))))

    # -- internals ---------------------------------------------------------

    @contextlib.contextmanager
    def _ipc_threads(self):
        """ipctk on this thread alone while a Python filter is set: the filter needs the GIL this thread holds."""
        if self._skip is None:
            yield
            return
        threads = ipctk.get_num_threads()
        ipctk.set_num_threads(1)
        try:
            yield
        finally:
            ipctk.set_num_threads(threads)

    def _check(self, x, name="x") -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self._n, 2):
            raise ValueError(f"{name}: shape {x.shape}, expected ({self._n}, 2)")
        return x

    def _derivatives(self, x: np.ndarray, project: bool):
        """(pairs, gradient (n, 2), blocks (m, 6, 6)) at ``x``, cached for the last x."""
        key = (x.tobytes(), project)
        if self._cache_key == key:
            return self._cache
        pairs = self._active(x)
        grad = wp.zeros(self._n, dtype=wp.vec2d, device=_DEVICE)
        blocks = np.zeros((0, 6, 6))
        if len(pairs):
            energy = wp.zeros(len(pairs), dtype=wp.float64, device=_DEVICE)
            hess = wp.zeros(len(pairs), dtype=_k.mat66d, device=_DEVICE)
            wp.launch(
                _k._barrier_derivatives, dim=len(pairs), device=_DEVICE,
                inputs=[
                    _vec2(x), wp.array(pairs, dtype=wp.vec3i, device=_DEVICE),
                    self._dhat**2, self._kappa, int(project),
                ],
                outputs=[energy, grad, hess],
            )
            e = energy.numpy()
            active = (e > 0) & np.isfinite(e)
            pairs, blocks = pairs[active], hess.numpy()[active]
        self._cache_key, self._cache = key, (pairs, grad.numpy(), blocks)
        return self._cache


class Friction:
    """Lagged smoothed Coulomb friction between the pairs of a :class:`BarrierContact`.

    ``D(x) = sum_k mu lambda_k f0(|T_k . (x - x_ref)|)``: ``lambda_k`` is the
    pair's normal force and ``T_k`` its slip map (unit tangent weighted by the
    closest-point coefficients), both frozen at the last :meth:`update` (which
    the solver calls through ``BarrierContact.commit`` at each converged step).
    ``f0`` is IPC's C1 mollifier (``f0' = f1``): slips below ``eps`` stick
    elastically, beyond it a pair resists with exactly ``mu lambda_k``.
    Usually built through ``BarrierContact(..., friction=mu)``.

    ``x_ref`` holds each node's slip origin, carried from step to step as an
    elastic-slip (penalty) friction law does, Abaqus' among them: at the start
    of each step (:meth:`begin_step`) it is return-mapped so that no pair's
    slip exceeds ``eps`` and none keeps a normal part. A contact held below mu N
    therefore sticks however many steps it is held, and one that slides keeps
    resisting with mu lambda from the first iterate of the next step. A node
    that comes into contact during a step slips from where it came within
    ``dhat`` on the straight path from the step's start (:func:`_onset`). The
    origins are per node, so a vertex sliding from one edge onto the next keeps
    its slip.

    Known limit: a load step is a jump, and where within it a contact formed is
    an estimate: the straight path puts it late when a gap closes early (a belt
    pulled onto a pulley 0.02 mm outside ``dhat``: 0.089-0.095 of the pull held
    at mu = 1 with 10 steps, closed form 0.050; 0.058-0.065 with the gap just
    outside ``dhat``). docs/docking.md, "Friction carried from step to step".

    Args:
        contact: the barrier whose pairs and normal forces are lagged.
        mu: Coulomb coefficient (> 0).
        eps: slip length, mm (> 0), below which friction acts as a stiff stick.
    """

    def __init__(self, contact: BarrierContact, mu: float, eps: float):
        if not mu > 0:
            raise ValueError(f"Friction: mu={mu!r} must be > 0")
        if not eps > 0:
            raise ValueError(f"Friction: eps={eps!r} mm must be > 0")
        self._contact = contact
        self.mu = float(mu)
        self.eps = float(eps)
        self._pairs = np.zeros((0, 3), dtype=np.int32)
        self._weight = np.zeros(0)
        self._basis = np.zeros((0, 6))
        self._x_ref = contact._rest.copy()
        self._x_start = contact._rest.copy()
        self._mapped_at = None
        self._touching = np.zeros(contact._n, dtype=bool)

    def begin_step(self, x: np.ndarray) -> None:
        """Start a load step at the converged state ``x``: lag there, and return-map the slip origins.

        A pair in contact at ``x`` keeps what it slid: its origin moves along the tangent only as far as
        leaves a slip of at most ``eps`` (Coulomb's slip, the part beyond the elastic stick), and its
        normal part is dropped, so that a tangent turning later does not read an approach as slip. A node
        out of contact forgets, and so does one not in contact at the last lag (the state a solve starts
        from). Called again at the same ``x`` (a step retried after a cut), it starts from the same origins.
        """
        retry = self._mapped_at is not None and np.array_equal(x, self._x_start)
        self._x_start = x.copy()
        self._lag(x)
        if retry:
            self._x_ref[:], self._touching[:] = self._mapped_at
            return
        touching = np.zeros(self._contact._n, dtype=bool)
        touching[self._pairs.ravel()] = True
        # Slip goes on for nodes in contact at the last lag too (at x, unless x is a start the solver
        # was handed); the others start here.
        carried = touching & self._touching
        self._x_ref[~carried] = x[~carried]
        if carried.any():
            self._x_ref += _return_map(x - self._x_ref, self._pairs, self._basis, self.eps)
        self._touching = touching
        self._mapped_at = (self._x_ref.copy(), touching.copy())

    def _lag(self, x: np.ndarray) -> None:
        c = self._contact
        pairs = c._active(x)
        weight = wp.zeros(len(pairs), dtype=wp.float64, device=_DEVICE)
        basis = wp.zeros(len(pairs), dtype=_k.vec6d, device=_DEVICE)
        if len(pairs):
            wp.launch(
                _k._friction_basis, dim=len(pairs), device=_DEVICE,
                inputs=[_vec2(x), wp.array(pairs, dtype=wp.vec3i, device=_DEVICE), c.dhat**2, c.kappa, self.mu],
                outputs=[weight, basis],
            )
        keep = weight.numpy() > 0
        self._pairs = pairs[keep]
        self._weight = weight.numpy()[keep]
        self._basis = basis.numpy()[keep]

    def update(self, x: np.ndarray) -> None:
        """Lag normal forces and tangents at ``x``; a node not in contact until now slips from where
        it came into contact on the straight path from the step's start to ``x`` (:func:`_onset`)."""
        c = self._contact
        self._lag(x)
        new = ~self._touching
        self._x_ref[new] = x[new]
        formed = self._pairs[new[self._pairs].any(axis=1)]
        if len(formed):
            s = np.ones(c._n)
            np.minimum.at(s, formed.ravel(), np.repeat(_onset(self._x_start, x, formed, c.dhat), 3))
            moved = new & (s < 1.0)
            self._x_ref[moved] = self._x_start[moved] + s[moved, None] * (x[moved] - self._x_start[moved])
        self._touching[:] = False
        self._touching[self._pairs.ravel()] = True

    def _eval(self, x):
        n = self._contact._n
        grad = wp.zeros(n, dtype=wp.vec2d, device=_DEVICE)
        m = len(self._pairs)
        if m == 0:
            return 0.0, grad.numpy(), np.zeros((0, 6, 6))
        energy = wp.zeros(m, dtype=wp.float64, device=_DEVICE)
        hess = wp.zeros(m, dtype=_k.mat66d, device=_DEVICE)
        wp.launch(
            _k._friction_derivatives, dim=m, device=_DEVICE,
            inputs=[
                _vec2(x), _vec2(self._x_ref), wp.array(self._pairs, dtype=wp.vec3i, device=_DEVICE),
                wp.array(self._weight, dtype=wp.float64, device=_DEVICE),
                wp.array(self._basis, dtype=_k.vec6d, device=_DEVICE), self.eps,
            ],
            outputs=[energy, grad, hess],
        )
        return float(np.sum(energy.numpy())), grad.numpy(), hess.numpy()

    def energy(self, x: np.ndarray) -> float:
        """Friction dissipation potential, N mm."""
        return self._eval(x)[0]

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Friction force (negated), (n_nodes, 2), N."""
        return self._eval(x)[1]

    def hessian(self, x: np.ndarray) -> sp.coo_matrix:
        """Friction Hessian (PSD by construction in 2D), N/mm, COO with duplicates."""
        return _assemble(self._pairs, self._eval(x)[2], self._contact._n)


def _return_map(d: np.ndarray, pairs: np.ndarray, basis: np.ndarray, eps: float, ridge: float = 1e-8) -> np.ndarray:
    """The least change ``Delta`` of the slip origins (n_nodes, 2) that leaves each pair's relative motion
    ``r = d_v - wa d_a - wb d_b`` (``d = x - x_ref``) tangential and at most ``eps`` long: ``r - P Delta =
    clip(t . r, -eps, eps) t``, with ``P`` the pairs' relative-motion rows and ``t`` their tangents.

    ``Delta = P^T (P P^T + ridge I)^-1 (r - r')``, a sparse solve over two rows per pair; pairs sharing
    nodes are met exactly where their rows are independent, and in the least-squares sense where not.
    """
    t = basis[:, 0:2]
    wa = -(basis[:, 2] * t[:, 0] + basis[:, 3] * t[:, 1])
    wb = -(basis[:, 4] * t[:, 0] + basis[:, 5] * t[:, 1])
    v, a, b = pairs[:, 0], pairs[:, 1], pairs[:, 2]
    r = d[v] - wa[:, None] * d[a] - wb[:, None] * d[b]
    s = r[:, 0] * t[:, 0] + r[:, 1] * t[:, 1]
    excess = (r - np.clip(s, -eps, eps)[:, None] * t).ravel()
    m, n = len(pairs), len(d)
    rows = np.broadcast_to(np.arange(2 * m).reshape(m, 2, 1), (m, 2, 3))
    cols = 2 * np.stack([v, a, b], axis=1)[:, None, :] + np.arange(2)[None, :, None]
    vals = np.broadcast_to(np.stack([np.ones(m), -wa, -wb], axis=1)[:, None, :], (m, 2, 3))
    p = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(2 * m, 2 * n))
    gram = (p @ p.T + ridge * sp.identity(2 * m)).tocsc()
    return (p.T @ spla.spsolve(gram, excess)).reshape(n, 2)


def _onset(x0: np.ndarray, x1: np.ndarray, pairs: np.ndarray, dhat: float, grid: int = 16,
           bisections: int = 30) -> np.ndarray:
    """Per pair [vertex, a, b], the first fraction s in [0, 1] of the straight path ``x0 + s (x1 - x0)`` at which
    the vertex comes within ``dhat`` of the segment a-b: 0 if it is at ``x0``, 1 if only at ``x1`` (or never).

    The first crossing on a grid of ``grid`` intervals, then bisection within it: a contact that forms and
    opens again between two grid points is missed (it then counts as forming at its crossing on the grid).
    Elementwise arithmetic only, so the result is the same bits on any CPU (models.portable)."""
    p0, a0, b0 = (x0[pairs[:, i]] for i in range(3))
    p1, a1, b1 = (x1[pairs[:, i]] for i in range(3))

    def within(s):
        s = s[:, None]
        p, a, b = p0 + s * (p1 - p0), a0 + s * (a1 - a0), b0 + s * (b1 - b0)
        e, w = b - a, p - a
        ee = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]
        alpha = np.clip((w[:, 0] * e[:, 0] + w[:, 1] * e[:, 1]) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        d = w - alpha[:, None] * e
        return d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= dhat * dhat

    m = len(pairs)
    lo, hi = np.zeros(m), np.ones(m)
    found = np.zeros(m, dtype=bool)
    if m:
        found = within(lo)
        hi[found] = 0.0
        for k in range(1, grid + 1):
            s = np.full(m, k / grid)
            hit = ~found & within(s)
            lo[hit], hi[hit] = (k - 1) / grid, s[hit]
            found |= hit
        todo = found & (hi > 0.0)
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            inside = within(mid)
            hi = np.where(todo & inside, mid, hi)
            lo = np.where(todo & ~inside, mid, lo)
    return hi


def _neighbour_pairs(edges: np.ndarray, n_nodes: int) -> np.ndarray:
    """Sorted keys v * len(edges) + e of the vertices one step along the boundary from each edge's ends.

    An edge (a, b) runs along the boundary from a to b, so they are the node before a and the node after b.
    """
    after = np.full(n_nodes, -1, np.int64)
    before = np.full(n_nodes, -1, np.int64)
    after[edges[:, 0]], before[edges[:, 1]] = edges[:, 1], edges[:, 0]
    e = np.arange(len(edges))
    v = np.concatenate([before[edges[:, 0]], after[edges[:, 1]]])
    e = np.concatenate([e, e])
    ok = (v >= 0) & (v != edges[e, 0]) & (v != edges[e, 1])
    return np.unique(v[ok] * len(edges) + e[ok])


def _skip_filter(mesh: "ipctk.CollisionMesh", edges: np.ndarray, skip: np.ndarray) -> "ipctk.CollisionFilter":
    """ipctk's filter that leaves out the vertex-edge pairs with keys `skip`.

    ipctk drops a vertex-edge pair when the filter rejects the vertex with both of the edge's ends
    (called as filter(vertex, end)); the ends of a vertex's skipped edges are its neighbour and the node
    beyond, and no other edge has both of them as ends.
    """
    v, e = np.divmod(skip, len(edges))
    reject: dict[int, set] = {}
    for vertex, ends in zip(v.tolist(), edges[e].tolist()):
        reject.setdefault(vertex, set()).update(ends)
    full = [mesh.to_full_vertex_id(i) for i in range(mesh.num_vertices)]
    return ipctk.CollisionFilter(lambda i, j: full[j] not in reject.get(full[i], ()))


def _vec2(x: np.ndarray) -> wp.array:
    return wp.array(np.ascontiguousarray(x, dtype=np.float64), dtype=wp.vec2d, device=_DEVICE)


def _assemble(pairs: np.ndarray, blocks: np.ndarray, n_nodes: int) -> sp.coo_matrix:
    """(m, 6, 6) pair blocks as one (2n, 2n) COO matrix, DOF 2*node + axis, duplicates unsummed."""
    size = 2 * n_nodes
    dofs = (2 * pairs[:, :, None].astype(np.int64) + np.arange(2)).reshape(len(pairs), 6)
    rows = np.broadcast_to(dofs[:, :, None], (len(pairs), 6, 6)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (len(pairs), 6, 6)).ravel()
    return sp.coo_matrix((blocks.reshape(-1), (rows, cols)), shape=(size, size))
