"""Quasi-static load stepping: Newton with a backtracking line search on the total potential.

The total potential at pseudo-time t is

    Pi(x) = E(x) - f(t) . u + sum_wires F(t) l(x) + sum_p p.energy(x) [+ (x - x~)' M (x - x~) / (2 h^2)],

with E the strain energy (Warp kernels), f the dead loads, the SMA wires'
constant tension times their length, the extra potentials (e.g. the contact
barrier) and, optionally, an inertia term that makes each step an
incremental potential of implicit Euler. A step starts from the secant
predictor along the last two converged states (the tangent predictor of
the prescribed motion when there is no history, or the last state), if it
neither inverts nor collides. Each Newton step solves with the
exact tangent; when that is not a descent direction (past a bifurcation) it
is re-solved with every element's stress derivative projected to PSD. The
line search starts at the largest collision-free fraction the potentials
allow and rejects any state with an inverted element. A step that fails is
cut in half, a few times, before the solve gives up and reports why.

Units: mm, N, MPa, s, tonne.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fem.assembly import ElasticModel
from fem.loads import Load, LoadError, build_loads
from fem.result import Result

# Relative size of the energy change treated as round-off in the line search.
_TOLERANCE = 64 * np.finfo(np.float64).eps
# A linear solve whose relative residual exceeds this is treated as a failed factorisation.
_SOLVE_RTOL = 1e-6

LINEAR_SOLVERS = ("qdldl", "splu")

log = logging.getLogger(__name__)


class Potential(Protocol):
    """An extra energy term, evaluated at the current node positions x (n, 2), mm.

    energy (N mm), gradient (n, 2) N, hessian (2n, 2n) in DOF order [x0, y0, x1, ...];
    max_step: the largest collision-free fraction in (0, 1] of a step dx (n, 2);
    update: called after each accepted iterate and each converged step, and
        with the last converged state when a failed step is cut. It must not
        change `energy`: the solver reuses the potential of an accepted trial
        state as the next line search's reference (history that moves the
        energy belongs in `commit` or `begin_step`).
    commit (optional): called with the state of each converged (sub)step, for
        history that only a converged step may change (a friction's stuck
        force); iterates of a step see the history of the step before. It
        returns True when it refreshed lagged state that may move the
        equilibrium (IPC's lagged friction); the solver then checks the
        residual and solves the same load again (`lag_iterations`).
    begin_step (optional): called with the converged state each (sub)step starts
        from, before its first iterate: history is carried into the step there
        (a friction's slip origins are return-mapped to it).
    `hessian` returns a PSD matrix, or takes a keyword `project` and returns
    its PSD projection when `project=True`: the solver asks for that in its
    non-descent fallback, together with the projected elastic blocks.
    """

    def energy(self, x: np.ndarray) -> float: ...
    def gradient(self, x: np.ndarray) -> np.ndarray: ...
    def hessian(self, x: np.ndarray) -> sp.spmatrix: ...
    def max_step(self, x: np.ndarray, dx: np.ndarray) -> float: ...
    def update(self, x: np.ndarray) -> None: ...


@dataclass(frozen=True)
class SolverOptions:
    """Settings of `solve`.

    steps: load steps, equal in pseudo-time, over t in [0, 1].
    max_iterations: Newton iterations per (sub)step.
    rtol: convergence when the unknowns' residual norm (N) is below rtol times
        the force scale at that load: the larger of the internal forces
        (reactions included) and the applied loads, or a round-off floor.
    max_cuts: how many times a failing step may be halved.
    linear_solver: "qdldl" (LDL', symbolic analysis reused) or "splu".
    time_step: s per load step; adds the inertia term (lumped mass) when set.
    projection: "auto" (exact tangent, PSD projection when not a descent
        direction), "always" or "never".
    stabilize: when Newton has not converged a step in `stabilize_after`
        iterations, reach its load by viscous (proximal) continuation instead
        (see `relax`): for snap-through past a limit point, where
        load-controlled Newton has no nearby equilibrium to converge to.
    stabilize_damping: the continuation's first damping rho M as a fraction
        of the tangent's mean diagonal.
    stabilize_iterations: most iterations of one continuation.
    line_search_min: smallest step fraction tried before giving up.
    collision_safety: fraction of the collision-free step taken when it is < 1.
    lag_iterations: most re-solves of a converged (sub)step after a potential
        refreshed its lagged state there (see Potential.commit).
    lag_rtol: the refreshed lag is settled when it leaves a residual below
        lag_rtol times the force scale (the lag converges linearly, so rtol
        would take many re-solves for digits no one reads).
    max_seconds: wall-clock budget of the solve, s (None: none). Past it the
        solve stops at its next Newton or continuation iteration and returns
        the steps converged so far with `converged = False` and the reason
        "time budget", so that a caller that stopped waiting (an optimizer's
        timeout) does not leave the solve running.
    """

    steps: int = 10
    max_iterations: int = 40
    rtol: float = 1e-9
    max_cuts: int = 8
    linear_solver: str = "qdldl"
    time_step: float | None = None
    projection: str = "auto"
    stabilize: bool = False
    stabilize_after: int = 6
    stabilize_damping: float = 1e-6
    stabilize_iterations: int = 300
    line_search_min: float = 1e-8
    collision_safety: float = 0.9
    lag_iterations: int = 4
    lag_rtol: float = 1e-4
    max_seconds: float | None = None

    def __post_init__(self):
        for name in ("steps", "max_iterations", "max_cuts", "stabilize_after", "stabilize_iterations",
                     "lag_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"SolverOptions.{name} = {value!r} is outside the valid range: an integer")
        checks = [
            ("steps", self.steps, self.steps >= 1, "[1, inf)"),
            ("max_iterations", self.max_iterations, self.max_iterations >= 1, "[1, inf)"),
            ("rtol", self.rtol, 0 < self.rtol < 1, "(0, 1)"),
            ("max_cuts", self.max_cuts, self.max_cuts >= 0, "[0, inf)"),
            ("linear_solver", self.linear_solver, self.linear_solver in LINEAR_SOLVERS, str(LINEAR_SOLVERS)),
            ("time_step", self.time_step, self.time_step is None or 0 < self.time_step < np.inf,
             "None or (0, inf) s"),
            ("stabilize_after", self.stabilize_after, self.stabilize_after >= 1, "[1, inf)"),
            ("stabilize_damping", self.stabilize_damping, 0 < self.stabilize_damping < np.inf, "(0, inf)"),
            ("stabilize_iterations", self.stabilize_iterations, self.stabilize_iterations >= 1, "[1, inf)"),
            ("projection", self.projection, self.projection in ("auto", "always", "never"),
             "('auto', 'always', 'never')"),
            ("line_search_min", self.line_search_min, 0 < self.line_search_min < 1, "(0, 1)"),
            ("collision_safety", self.collision_safety, 0 < self.collision_safety <= 1, "(0, 1]"),
            ("lag_iterations", self.lag_iterations, self.lag_iterations >= 0, "[0, inf)"),
            ("lag_rtol", self.lag_rtol, 0 < self.lag_rtol < 1, "(0, 1)"),
            ("max_seconds", self.max_seconds, self.max_seconds is None or self.max_seconds > 0,
             "None or (0, inf) s"),
        ]
        for name, value, ok, rng in checks:
            if not ok:
                raise ValueError(f"SolverOptions.{name} = {value!r} is outside the valid range {rng}")


class _Factorization:
    # Sparse symmetric solves. qdldl takes the upper triangle in CSC, which for a
    # symmetric matrix has the arrays of the lower triangle in CSR; the mask that
    # cuts it is kept per pattern, and so is qdldl's symbolic analysis. (Keeping the
    # analysis of the union of the contact patterns seen, with explicit zeros, was
    # measured on the uniform upper docking solve: 42 analyses instead of 70, but
    # the union's fill doubled the time in the linear solves, 22 s against 10-14 s.)
    def __init__(self, kind: str):
        self.kind = kind
        self._solver = None
        self._source = None  # the pattern analysed last: indices, indptr, upper-triangle cut
        self._indptr = None
        self._cut = None

    def solve(self, a: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
        if self.kind == "splu":
            lu = spla.splu(a.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            return lu.solve(b)
        same = self._source is not None and (self._source is a.indices or (
            len(self._source) == len(a.indices) and np.array_equal(self._indptr, a.indptr)
            and np.array_equal(self._source, a.indices)))
        if same:
            # The same pattern again: new values only, symbolic analysis kept.
            mask, upper = self._cut
            upper.data = a.data[mask]
            self._solver.update(upper, upper=True)
            return self._solver.solve(b)
        rows = np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))
        mask = a.indices <= rows
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[mask], minlength=a.shape[0]))])
        upper = sp.csc_matrix((a.data[mask], a.indices[mask], indptr.astype(a.indptr.dtype)), shape=a.shape)
        self._solver = qdldl.Solver(upper, upper=True)
        self._source, self._indptr, self._cut = a.indices, a.indptr, (mask, upper)
        return self._solver.solve(b)


class _Reducer:
    # Maps the fixed full pattern (elastic entries, then fixed extra entries
    # such as the wires') to the pattern of P' H P once; each call is then one
    # bincount. Each node DOF maps to at most one unknown, so P' H P just sums
    # the entries that land on the same pair of unknowns.
    def __init__(self, pattern: sp.csr_matrix, dof_map: np.ndarray, n: int, extra_rows: np.ndarray,
                 extra_cols: np.ndarray):
        rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
        r = dof_map[np.concatenate([rows, extra_rows])]
        c = dof_map[np.concatenate([pattern.indices, extra_cols])]
        keep = (r >= 0) & (c >= 0)
        uniq, inv = np.unique(r[keep] * n + c[keep], return_inverse=True)
        self.keep = np.flatnonzero(keep)
        self.target = inv.ravel()
        rr, cc = uniq // n, uniq % n
        self.indices = cc.astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rr, minlength=n))]).astype(np.int32)
        self.n = n
        self.n_extra = len(extra_rows)
        self.dof_map = dof_map
        self.diag = np.flatnonzero(pattern.indices == rows)
        self.diag_rows = rows[self.diag]

    def __call__(self, data: np.ndarray, extra: np.ndarray | None = None) -> sp.csr_matrix:
        if self.n_extra:
            data = np.concatenate([data, np.zeros(self.n_extra) if extra is None else extra])
        vals = np.bincount(self.target, weights=data[self.keep], minlength=len(self.indices))
        return sp.csr_matrix((vals, self.indices, self.indptr), shape=(self.n, self.n))

    def restrict(self, h: sp.spmatrix) -> sp.csr_matrix:
        # P' H P of a matrix with its own pattern.
        h = sp.coo_matrix(h)
        r, c = self.dof_map[h.row], self.dof_map[h.col]
        keep = (r >= 0) & (c >= 0)
        return sp.csr_matrix((h.data[keep], (r[keep], c[keep])), shape=(self.n, self.n))


def solve(model: ElasticModel, loads: Sequence[Load], potentials: Sequence[Potential] = (),
          options: SolverOptions = SolverOptions(), initial: tuple[float, np.ndarray] | None = None) -> Result:
    """Solve the quasi-static load ramp t = 0 -> 1 in `options.steps` steps.

    model: mesh, materials and thickness. loads: constraints and loads (`fem.loads`).
    potentials: extra energy terms of the `Potential` protocol (e.g. contact).
    initial: (t0, u0), a state to start from instead of the rest state at t = 0: the displacement
        u0 (n, 2) mm at the load t0 in [0, 1], e.g. a solution mapped from another mesh
        (`fem.transfer`), as Abaqus' *MAP SOLUTION. The solve first finds the equilibrium at t0
        nearest it (`start_from`: u0 may overlap a contact or invert an element of this mesh), then
        ramps t0 -> 1 in `options.steps` steps (none when t0 = 1). The Result then starts with the
        given state and that equilibrium, both at t0. Constrained DOFs take their prescribed values
        at t0, and a rigid patch the mean of u0 over it.
    Returns a `Result` holding the converged steps; a load the structure cannot
    carry gives `converged = False` with the reason, never an exception.
    Raises `LoadError` (a ValueError) for loads that do not fit the mesh.
    """
    t_begin = time.perf_counter()

    def out_of_time():
        return options.max_seconds is not None and time.perf_counter() - t_begin > options.max_seconds

    mesh = model.mesh
    ls = build_loads(mesh, loads, model.thickness, model.element_mass, model.area * model.thickness)
    red = ls.reduction
    if red.n_unknowns == 0:
        raise LoadError("loads constrain every DOF; valid: at least one free DOF")
    trip = ls.wire_terms(mesh.points, 1.0, mesh)[2]
    wire_rows, wire_cols = (trip[0], trip[1]) if trip is not None else (np.zeros(0, int), np.zeros(0, int))
    reducer = _Reducer(model.pattern, red.dof_map, red.n_unknowns, wire_rows, wire_cols)
    factor = _Factorization(options.linear_solver)
    # A potential whose hessian takes `project=` is asked for its PSD projection
    # when the elastic blocks are projected (the non-descent fallback).
    projectable_potentials = [("project" in inspect.signature(p.hessian).parameters) for p in potentials]
    mass = np.repeat(model.lumped_mass, 2)
    mass_free = red.restrict(mass)
    x0 = mesh.points
    area = np.abs(model.area).sum()
    size = np.sqrt(area)
    # Residuals below this (N) are round-off for this mesh and material.
    atol = 1e3 * np.finfo(np.float64).eps * model.shear_modulus * model.thickness * size
    # The energy's round-off is that of its terms, not of their sum: each element's strain energy density
    # sums terms of the shear modulus' size that cancel near the rest state (I1 - 2, ln J), so its last
    # bits are of mu times the volume (N mm) however small the energy itself. A potential this close to
    # rest (e.g. under gravity alone) otherwise ranked trial states by round-off and stalled at |g| 1e-8 N.
    energy_scale = model.shear_modulus * model.thickness * area
    stats = {"assembly_seconds": 0.0, "linear_solve_seconds": 0.0, "line_search_seconds": 0.0,
             "cuts": 0, "projected_steps": 0, "stabilized_steps": 0, "unsettled_lags": 0,
             "linear_solver": options.linear_solver}

    def state(q, t):
        u = red.displacement(q, t)
        return x0 + u, u

    def potential(q, t, inertia):
        x, u = state(q, t)
        e_el = model.energy(x)
        if not np.isfinite(e_el):
            return np.inf, e_el
        total = e_el - _dot(ls.external_force(t), u.ravel()) + ls.wire_terms(x, t, mesh)[0]
        total += sum(p.energy(x) for p in potentials)
        if inertia is not None:
            xt, h = inertia
            d = (x - xt).ravel()
            total += 0.5 * _dot(d, mass * d) / h**2
        return total, e_el

    def full_gradient(x, u, t, inertia, project):
        t0 = time.perf_counter()
        e_el, g_el, h_el = model.assemble(x, project=project)
        g = g_el.ravel() - ls.external_force(t)
        e_w, g_w, trip = ls.wire_terms(x, t, mesh)
        g += g_w
        data = h_el.data
        if inertia is not None:
            xt, h = inertia
            g += mass * (x - xt).ravel() / h**2
            data = data.copy()
            data[reducer.diag] += mass[reducer.diag_rows] / h**2
        k = reducer(data, None if trip is None else trip[2])
        for p, projectable in zip(potentials, projectable_potentials):
            g += np.asarray(p.gradient(x)).ravel()
            hp = p.hessian(x, project=True) if project and projectable else p.hessian(x)
            k = k + reducer.restrict(hp)
        stats["assembly_seconds"] += time.perf_counter() - t0
        return e_el, g, k

    def tangent(q, t_prev, t):
        # Tangent predictor for a change of the prescribed displacements: the
        # unknowns follow the boundary to first order, instead of starting the
        # step from a state distorted next to the moved nodes.
        du = red.prescribed_at(t) - red.prescribed_at(t_prev)
        if not du.any():
            return None
        x, _ = state(q, t_prev)
        t0 = time.perf_counter()
        _, _, h_full = model.assemble(x)
        k = reducer(h_full.data)
        rhs = red.restrict(h_full @ du - (ls.external_force(t) - ls.external_force(t_prev)))
        stats["assembly_seconds"] += time.perf_counter() - t0
        dq, _ = _direction(k, rhs, factor, stats)
        return None if dq is None else q + dq

    def admissible(q_from, t_prev, q_to, t):
        # A start state must be reachable without inverting or (with contact) colliding.
        x_to = state(q_to, t)[0]
        if not np.isfinite(model.energy(x_to)):
            return False
        if potentials:
            x_from = state(q_from, t_prev)[0]
            return min(float(p.max_step(x_from, x_to - x_from)) for p in potentials) >= 1.0
        return True

    def start(q, t, t_prev, history):
        # First iterate of a step: the secant predictor along the last two
        # converged states (for large rotations far closer than the last
        # state, from which a Newton step stretches what should rotate), else
        # the tangent predictor, else the last state; None if none is admissible.
        spent = 0
        if history is not None:
            q_old, t_old = history
            guess = q + (t - t_prev) / (t_prev - t_old) * (q - q_old)
            if admissible(q, t_prev, guess, t):
                return guess, spent
        guess = tangent(q, t_prev, t)
        if guess is not None:
            spent = 1
            if admissible(q, t_prev, guess, t):
                return guess, spent
        return (q, spent) if admissible(q, t_prev, q, t) else (None, spent)

    def residual(g, t, rtol=None):
        # The unknowns' residual, its norm, and whether it is converged (then kept for the reactions).
        gr = red.restrict(g)
        gnorm = _norm(gr)
        # Force scale: the loads, or the internal forces including reactions.
        ref = max(_norm(g + ls.external_force(t)), _norm(ls.external_force(t)), atol)
        done = gnorm <= max((options.rtol if rtol is None else rtol) * ref, atol)
        if done:
            converged_gradient[0] = g
        return gr, gnorm, done

    def collision_cap(x, dq):
        # The first trial fraction of a step: 1, or a safe fraction of the potentials' collision-free one.
        if not potentials:
            return 1.0
        a_max = min(float(p.max_step(x, (red.prolongation @ dq).reshape(-1, 2))) for p in potentials)
        return options.collision_safety * a_max if a_max < 1 else 1.0

    def line_search(q, dq, slope, t, inertia, alpha, e_el, pi0=None):
        # Backtracking from `alpha` on the total potential: (the fraction taken or None, whether any
        # trial state had finite energy, the potential where the search ends: at q + alpha dq when a
        # fraction was taken, else at q). pi0: the potential at q when known (the last search's
        # accepted trial, since no potential's `update` changes its energy).
        t0 = time.perf_counter()
        if pi0 is None:
            pi0, _ = potential(q, t, inertia)
        roundoff = _TOLERANCE * max(abs(pi0), abs(e_el), energy_scale)
        # When the predicted decrease is below the round-off of the energy,
        # the energy cannot rank trial states: Newton is in its quadratic
        # range, so take the step unless it inverts an element.
        blind = -slope <= roundoff
        any_finite = False
        while alpha >= options.line_search_min:
            pi, e_trial = potential(q + alpha * dq, t, inertia)
            if np.isfinite(e_trial):
                any_finite = True
                if blind or pi <= pi0 + 1e-4 * alpha * slope + roundoff:
                    break
            alpha *= 0.5
        stats["line_search_seconds"] += time.perf_counter() - t0
        if alpha < options.line_search_min:
            return None, any_finite, pi0
        return alpha, any_finite, pi

    def newton(q, t, inertia, t_prev, history, limit=None):
        # Returns (q, iterations, reason or None); at most `limit` iterations (default max_iterations).
        limit = options.max_iterations if limit is None else limit
        q_start, spent = start(q, t, t_prev, history)
        if q_start is None:
            return q, spent, "contact" if potentials and np.isfinite(model.energy(state(q, t)[0])) \
                else "inverted element"
        q = q_start
        pi_q = None  # the potential at q, once a line search has found it
        for it in range(1, limit + 1):
            if out_of_time():
                return q, spent + it - 1, "time budget"
            x, u = state(q, t)
            e_el, g, k = full_gradient(x, u, t, inertia, options.projection == "always")
            gr, gnorm, done = residual(g, t)
            if done:
                return q, spent + it - 1, None
            dq, slope = _direction(k, gr, factor, stats)
            if slope is None or slope >= 0:
                if options.projection != "auto":
                    return q, spent + it, "no descent" if slope is not None else "singular matrix"
                stats["projected_steps"] += 1
                e_el, g, k = full_gradient(x, u, t, inertia, True)
                dq, slope = _direction(k, gr, factor, stats)
                if slope is None:
                    return q, spent + it, "singular matrix"
                if slope >= 0:
                    return q, spent + it, "no descent"
            cap = collision_cap(x, dq)
            if cap <= 0:
                return q, spent + it, "contact"
            alpha, any_finite, pi_q = line_search(q, dq, slope, t, inertia, cap, e_el, pi_q)
            if alpha is None:
                return q, spent + it, "line search" if any_finite else "inverted element"
            log.debug("t %.4f it %d |g| %.3e slope %.3e alpha %.3g", t, it, gnorm, slope, alpha)
            q = q + alpha * dq
            xn, _ = state(q, t)
            for p in potentials:
                p.update(xn)
        x, u = state(q, t)
        if residual(full_gradient(x, u, t, inertia, False)[1], t)[2]:
            return q, spent + limit, None
        return q, spent + limit, "iteration limit"

    def relax(q, t, t_prev, history):
        # Pseudo-transient continuation at the fixed load t, for a step Newton cannot take (the
        # structure snapping through past a limit point, where load control has no equilibrium
        # near the last one): Newton steps on the tangent plus a mass-proportional damping,
        # (K + rho M) dq = -g, each accepted only if it lowers the energy and collides with nothing.
        # rho falls after every full step and rises after a cut one (Levenberg-Marquardt), so the
        # damping holds back the structure while it travels and vanishes as it settles, where the
        # iteration becomes Newton's. As Abaqus' *STATIC, STABILIZE the path is a damped one, but
        # nothing of the damping is left in the end state: the plain residual must converge.
        q, spent = start(q, t, t_prev, history)
        if q is None:
            return None, spent, "contact"
        rho = None
        pi_q = None
        for it in range(1, options.stabilize_iterations + 1):
            if out_of_time():
                return q, spent + it - 1, "time budget"
            x, u = state(q, t)
            e_el, g, k = full_gradient(x, u, t, None, False)
            gr, gnorm, done = residual(g, t)
            if done:
                stats["stabilized_steps"] += 1
                return q, spent + it - 1, None
            if rho is None:
                rho = stiffness_per_mass(k, options.stabilize_damping)
            while True:
                dq, slope = _direction(k + sp.diags(rho * mass_free, format="csr"), gr, factor, stats)
                # A direction that is not a descent, or that moves a node by more than a tenth of the
                # body (a nearly singular system), gets more damping.
                if slope is not None and slope < 0 and np.abs(red.prolongation @ dq).max() < 0.1 * size:
                    break
                rho *= 10.0
                if not np.isfinite(rho):
                    return q, spent + it, "no descent"
            cap = collision_cap(x, dq)
            alpha = None
            if cap > 0:
                alpha, _, pi_q = line_search(q, dq, slope, t, None, cap, e_el, pi_q)
            if alpha is None:
                rho *= 10.0
                continue
            log.debug("relax t %.4f it %d |g| %.3e rho %.3e alpha %.3g", t, it, gnorm, rho, alpha)
            q = q + alpha * dq
            xn = state(q, t)[0]
            for p in potentials:
                p.update(xn)
            # Levenberg-Marquardt control: less damping after a full step (or one only a contact
            # capped), more after one the energy had to cut.
            rho = rho / 3.0 if alpha == cap else rho * 3.0
        return q, spent + options.stabilize_iterations, "iteration limit"

    def stiffness_per_mass(k, fraction=1.0):
        # `fraction` of the tangent's mean diagonal per mean lumped mass of the unknowns, 1/s^2: the
        # scale of a mass-proportional damping (relax) or tether (start_from) against the stiffness.
        return fraction * float(np.mean(np.abs(k.diagonal()))) / float(np.mean(mass_free))

    def settle(q, t, inertia):
        # A converged (sub)step commits the potentials' history. One that reports lagged state
        # (IPC's friction: normal forces and tangents frozen at the last converged state) may have
        # moved the equilibrium: Newton solves the same load again under the new lag, until the
        # residual is below lag_rtol, lag_iterations times at most (the lag converges linearly, by
        # a factor of 4-5 per round on a block dragged with friction). A re-solve that fails keeps
        # the state before it. Returns (q, iterations); the reactions come from the last lag.
        spent = 0
        for round_ in range(options.lag_iterations + 1):
            x, u = state(q, t)
            # A list, not a generator: every potential commits, whatever the first one says.
            if not any([bool(p.commit(x)) for p in potentials if hasattr(p, "commit")]):
                return q, spent
            g = full_gradient(x, u, t, inertia, False)[1]
            settled = residual(g, t, options.lag_rtol)[2]
            converged_gradient[0] = g
            if settled:
                return q, spent
            if round_ == options.lag_iterations:
                break
            q_lag, it, why = newton(q.copy(), t, inertia, t, None)
            spent += it
            if why is not None:
                break
            q = q_lag
        stats["unsettled_lags"] += 1
        return q, spent

    times, disps, energies, strain, reactions, iters = [], [], [], [], [], []

    def record(q, t, balanced=True):
        # Reactions from the gradient of the converged iterate (with the inertia term, if any); none
        # for a state out of balance (a mapped initial one).
        x, u = state(q, t)
        pi, e_el = potential(q, t, None)
        if not balanced:
            g = np.zeros(x.size)
        elif converged_gradient[0] is not None:
            g = converged_gradient[0].copy()
        else:
            g = full_gradient(x, u, t, None, False)[1]
        g[red.dof_map >= 0] = 0.0
        times.append(t)
        disps.append(u)
        energies.append(pi)
        strain.append(e_el)
        reactions.append(g.reshape(-1, 2))

    def attempt(q, t_cur, t_next, history, velocity):
        # One (sub)step from the converged state q at t_cur to the load t_next (the same load: the
        # initial state's equilibrium). Returns (q, iterations, reason or None, whether continued,
        # the inertia term or None).
        x_prev, _ = state(q, t_cur)
        inertia = None
        if options.time_step is not None and t_next > t_cur:
            h = options.time_step * (t_next - t_cur) / dt
            inertia = (x_prev + h * velocity, h)
        stabilizing = options.stabilize and inertia is None
        q_new, spent, why = newton(q.copy(), t_next, inertia, t_cur, history,
                                   options.stabilize_after if stabilizing else None)
        relaxed = False
        if why is not None and stabilizing:
            # Back to the last converged state, then reach the load by continuation.
            for p in potentials:
                p.update(x_prev)
            q_new, it, why = relax(q.copy(), t_next, t_cur, history)
            spent += it
            relaxed = why is None
        if why is None:
            q_new, it = settle(q_new, t_next, inertia)
            spent += it
        return q_new, spent, why, relaxed, inertia

    def start_from(q_map, t):
        # The equilibrium at the load t nearest the state q_map. A state mapped from another mesh may
        # overlap a contact or invert an element: it is then a target, not a start. From an
        # admissible state (q_map itself, when it is) Newton minimises the potential plus a tether
        # k |x - x_map|^2 / 2 per lumped mass (the inertia term with x~ = x_map), whose stiffness
        # starts at 100x the tangent's mean diagonal and falls tenfold per solve to 1e-3 of it; the
        # last solve has none. Collision-free line searches keep every iterate admissible, and the
        # stiff tether keeps the path next to q_map. Returns (q, iterations, reason or None).
        x_map = state(q_map, t)[0]
        rest = np.zeros_like(q_map)
        # The first admissible of: q_map, the rest state under the loads' prescribed motion at t, and the
        # tangent predictor of that motion. Admissible: no element inverted, and nothing collides on the
        # straight path from the undeformed body (the barrier's distance is unsigned, so a finite energy
        # alone does not rule out an overlap).
        q = None
        for candidate in (lambda: q_map, lambda: rest, lambda: tangent(rest, 0.0, t)):
            c = candidate()
            if c is not None and admissible(rest, 0.0, c, t):
                q = c
                break
        if q is None:
            raise LoadError(f"initial state at t = {t}: no admissible start near it (it inverts an element or "
                            "overlaps a contact, and so do the rest state and the tangent predictor at that load); "
                            "valid: a state with positive element areas and no overlap")
        x, u = state(q, t)
        for p in potentials:
            p.update(x)
            if hasattr(p, "begin_step"):
                p.begin_step(x)
        record(q_map, t, balanced=False)
        ratio = stiffness_per_mass(full_gradient(x, u, t, None, False)[2])
        spent = 0
        for stiffness in 10.0 ** np.arange(2, -4, -1):
            # A tethered solve is a means, not an end: one that stops short (a stiff tether pulling
            # into a contact converges slowly) hands its last iterate, admissible as all are, on.
            q, it, _ = newton(q.copy(), t, (x_map, 1.0 / np.sqrt(stiffness * ratio)), t, None)
            spent += it
            x = state(q, t)[0]
            for p in potentials:
                p.update(x)
            log.debug("start: tether %.0e, %d iterations, %.3g mm from the given state", stiffness, it,
                      np.abs(x - x_map).max())
        q_new, it, why, _, _ = attempt(q, t, t, None, np.zeros_like(x0))
        log.debug("start: free, %d iterations, %.3g mm from the given state", it,
                  np.abs(state(q_new, t)[0] - x_map).max())
        return q_new, spent + it, why

    converged_gradient = [None]
    velocity = np.zeros_like(x0)
    history = None
    reason, failed_time = None, None
    if initial is None:
        t_cur, q = 0.0, np.zeros(red.n_unknowns)
        record(q, t_cur)
    else:
        t_cur, q_map = _initial_unknowns(initial, red, mesh.n_nodes)
        q, spent, why = start_from(q_map, t_cur)
        if why is None:
            iters.append(spent)
            record(q, t_cur)
        else:
            reason, failed_time = why, t_cur
    t_start = t_cur
    dt = (1.0 - t_start) / options.steps
    sub = dt
    for k in range(1, options.steps + 1 if t_start < 1.0 and reason is None else 1):
        t_target = t_start + k * dt if k < options.steps else 1.0
        spent, cuts = 0, 0
        while t_cur < t_target - 1e-14 and reason is None:
            t_next = min(t_cur + sub, t_target)
            x_prev, _ = state(q, t_cur)
            # Friction carries each contact's slip into the step, return-mapped to at most its slip
            # length, so that it resists this step's motion with the stick it had, not from zero.
            for p in potentials:
                if hasattr(p, "begin_step"):
                    p.begin_step(x_prev)
            q_new, it, why, relaxed, inertia = attempt(q, t_cur, t_next, history, velocity)
            spent += it
            if why is None:
                if inertia is not None:
                    velocity = (state(q_new, t_next)[0] - x_prev) / inertia[1]
                # After a continuation the secant through the snap would point the wrong way.
                history = None if relaxed else (q, t_cur)
                q, t_cur = q_new, t_next
                for p in potentials:
                    p.update(state(q, t_cur)[0])
                if not relaxed:  # a continued step keeps the step size it was tried at
                    sub = min(2 * sub, dt)
            else:
                # Back to the last converged state (history changes only in `commit`).
                for p in potentials:
                    p.update(x_prev)
                if why == "time budget":
                    reason, failed_time = why, t_next
                elif cuts < options.max_cuts:
                    cuts += 1
                    stats["cuts"] += 1
                    sub = 0.5 * (t_next - t_cur)
                else:
                    reason, failed_time = why, t_next
        if reason is not None:
            break
        t_cur = t_target
        iters.append(spent)
        record(q, t_target)
    return Result(mesh, np.array(times), np.array(disps), np.array(energies), np.array(strain),
                  np.array(reactions), np.array(iters, dtype=np.int64), reason is None, reason, failed_time, stats)


def _initial_unknowns(initial, red, n_nodes: int) -> tuple[float, np.ndarray]:
    """The load fraction and the unknowns q of an initial state (t0, u0): u0's mean over each unknown's DOFs."""
    t0, u0 = initial
    t0 = float(t0)
    if not 0.0 <= t0 <= 1.0:
        raise LoadError(f"initial state: t = {t0}; valid: [0, 1]")
    u0 = np.asarray(u0, dtype=np.float64)
    if u0.shape != (n_nodes, 2) or not np.all(np.isfinite(u0)):
        raise LoadError(f"initial state: displacement of shape {u0.shape}; valid: finite, ({n_nodes}, 2)")
    du = u0.ravel() - red.prescribed_at(t0)
    return t0, red.restrict(du) / red.restrict(np.ones_like(du))


def _direction(k: sp.csr_matrix, gr: np.ndarray, factor: _Factorization, stats: dict):
    # Newton direction and its slope g.dq; slope None when the tangent cannot be factorised.
    t0 = time.perf_counter()
    try:
        dq = factor.solve(k, -gr)
    except (RuntimeError, ValueError):
        stats["linear_solve_seconds"] += time.perf_counter() - t0
        return None, None
    stats["linear_solve_seconds"] += time.perf_counter() - t0
    # LDL' without pivoting on a singular or badly indefinite tangent returns
    # garbage rather than failing: check the residual of the solve.
    if not np.all(np.isfinite(dq)) or _norm(k @ dq + gr) > _SOLVE_RTOL * _norm(gr):
        return None, None
    return dq, _dot(gr, dq)


# Vector reductions without BLAS: on a shared machine OpenBLAS' threads make a
# 10k-element dot product cost 0.1-3 ms instead of 10 us.
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.einsum("i,i", a, b))


def _norm(a: np.ndarray) -> float:
    return float(np.sqrt(np.einsum("i,i", a, a)))
