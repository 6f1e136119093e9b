"""Baselines for the paper's optimiser, at an equal evaluation budget on the same feasible set.

Every method sees the same objective through a `Budget`, which counts the
calls, stops the method at exactly `budget` evaluations and records the value
of each one in order. Every point a method evaluates is feasible:

- `cmaes` (the `cma` package) and `differential_evolution` (scipy) search the
  null-space coordinates `z` of the sums, `x = x0 + N z`, which keeps the
  equalities exactly. Bounds are handled by projection with a penalty: the
  objective is evaluated at the Euclidean projection `P(x)` of the point onto
  the feasible set, and the method is told `f(P(x)) + |x - P(x)|^2` (mm^2) so
  it does not drift outside; the value recorded is `f(P(x))`, the feasible
  design that was actually simulated.
- `uniform_sampling` draws designs uniformly from the feasible polytope, exactly:
  per group, a flat Dirichlet(1, ..., 1) on the smaller of two simplices that
  hold the group's set, `x = lower + (total - size lower) D`, rejected when a
  variable exceeds `upper`, or `x = upper - (size upper - total) D`, rejected
  when one falls below `lower` (rejection from a uniform law on a superset is
  uniform on the set; the second is the first for `upper - x`). The smaller
  simplex accepts at least a third of the draws for groups of up to 5
  variables, and a pinned group (a bound at `total / size`) is its one point,
  exactly; past `MAX_ATTEMPTS` draws for one group (large groups only) it
  raises. The groups are independent, so the product is uniform on the polytope.
- `nelder_mead` (scipy) is the local method: Nelder-Mead in null space from
  `X0` with the same projection and penalty, restarted from a uniform random
  design whenever it converges before the budget is spent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from optimizer.constraints import Constraints
from optimizer.evaluation import evaluate_one
from optimizer.random_search import check_seed

MAX_ATTEMPTS = 100_000
"""Most Dirichlet draws `sample_uniform` makes for one group before it raises."""


@dataclass(frozen=True)
class Trace:
    """The evaluations of one baseline run, in the order they were made."""

    values: np.ndarray
    """Objective of each evaluation (inf for a failed one)."""
    best_x: np.ndarray
    best_value: float

    def best_so_far(self) -> np.ndarray:
        return np.minimum.accumulate(self.values)


class _Exhausted(Exception):
    pass


class Budget:
    """Counts evaluations of `objective` at feasible points and stops at `budget`."""

    def __init__(self, objective: Callable, constraints: Constraints, budget: int):
        if budget < 1:
            raise ValueError(f"budget = {budget} is outside the valid range [1, inf)")
        self.objective, self.constraints, self.budget = objective, constraints, budget
        self.values: list[float] = []
        self.best_x, self.best_value = None, math.inf

    def __call__(self, x: np.ndarray) -> float:
        """Evaluate the feasible design `x`; a failure counts and ranks last (inf)."""
        if len(self.values) >= self.budget:
            raise _Exhausted
        value = evaluate_one(self.objective, x).value
        self.values.append(value)
        if value < self.best_value:
            self.best_x, self.best_value = np.array(x), value
        return value

    def penalised(self, x: np.ndarray) -> float:
        """`f(P(x)) + |x - P(x)|^2` for an `x` that satisfies the sums but maybe not the bounds."""
        p = self.constraints.project(x)
        value = self(p)
        return value + float(np.sum((x - p) ** 2)) if math.isfinite(value) else 1e300

    def trace(self) -> Trace:
        return Trace(np.array(self.values), self.best_x, self.best_value)


def cmaes(objective: Callable, constraints: Constraints, budget: int, seed: int = 0) -> Trace:
    """CMA-ES in null space from `X0`, step size `r_max / 3`, default population."""
    import cma

    check_seed(seed)
    box = Budget(objective, constraints, budget)
    x0, N = constraints.x0(), constraints.null_basis()
    # Every group pinned leaves one feasible point (r_max = 0); cma needs a step > 0, projection undoes it.
    sigma0 = constraints.r_max() / 3.0 or 1.0
    # cma treats seed 0 as "seed from the clock"; shift by one to stay seeded.
    es = cma.CMAEvolutionStrategy(np.zeros(N.shape[1]), sigma0,
                                  {"seed": seed + 1, "verbose": -9, "maxfevals": math.inf,
                                   "tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolstagnation": 10**9})
    try:
        while True:
            zs = es.ask()
            es.tell(zs, [box.penalised(x0 + N @ z) for z in zs])
            if es.stop():  # e.g. a collapsed step size: restart, keep the budget honest
                restart = np.zeros(N.shape[1]) if box.best_x is None else N.T @ (box.best_x - x0)
                es = cma.CMAEvolutionStrategy(restart, sigma0,
                                              {"seed": seed + 1 + len(box.values), "verbose": -9})
    except _Exhausted:
        pass
    return box.trace()


def differential_evolution(objective: Callable, constraints: Constraints, budget: int, seed: int = 0,
                           popsize: int = 3) -> Trace:
    """scipy's DE (best1bin, Latin hypercube init, no polishing) in null space.

    The box is the null-space bounding box of the polytope (from 2 LPs per
    coordinate); `popsize` x 6 members (18), so 256 evaluations are about 14
    generations. It is run again, seeded anew, if it stops early.
    """
    check_seed(seed)
    box = Budget(objective, constraints, budget)
    x0, N = constraints.x0(), constraints.null_basis()
    bounds = _null_space_box(constraints)
    try:
        for restart in range(budget):
            scipy.optimize.differential_evolution(
                lambda z: box.penalised(x0 + N @ z), bounds, popsize=popsize, maxiter=budget,
                tol=0, atol=0, polish=False, rng=np.random.default_rng([seed, restart]))
    except _Exhausted:
        pass
    return box.trace()


def uniform_sampling(objective: Callable, constraints: Constraints, budget: int, seed: int = 0) -> Trace:
    """`budget` designs drawn independently and uniformly from the feasible set."""
    check_seed(seed)
    box = Budget(objective, constraints, budget)
    rng = np.random.default_rng(seed)
    try:
        while True:
            box(sample_uniform(constraints, rng))
    except _Exhausted:
        pass
    return box.trace()


def nelder_mead(objective: Callable, constraints: Constraints, budget: int, seed: int = 0) -> Trace:
    """Nelder-Mead in null space from `X0`, initial simplex edge `r_max / 4`, with
    uniform random restarts until the budget is spent."""
    check_seed(seed)
    box = Budget(objective, constraints, budget)
    x0, N = constraints.x0(), constraints.null_basis()
    rng = np.random.default_rng(seed)
    d = N.shape[1]
    start = np.zeros(d)
    try:
        while True:
            simplex = np.vstack([start, start + constraints.r_max() / 4.0 * np.eye(d)])
            scipy.optimize.minimize(lambda z: box.penalised(x0 + N @ z), start, method="Nelder-Mead",
                                    options={"initial_simplex": simplex, "maxfev": budget,
                                             "xatol": 1e-8, "fatol": 1e-12})
            start = N.T @ (sample_uniform(constraints, rng) - x0)
    except _Exhausted:
        pass
    return box.trace()


def sample_uniform(constraints: Constraints, rng: np.random.Generator) -> np.ndarray:
    """One design drawn uniformly from the feasible polytope (see the module docstring)."""
    parts = []
    for g in constraints.groups:
        # Both spans are >= 0 for valid bounds, up to round-off; 0 is a pinned group.
        span_lower = max(g.total - g.size * g.lower, 0.0)
        span_upper = max(g.size * g.upper - g.total, 0.0)
        for _ in range(MAX_ATTEMPTS):
            d = rng.dirichlet(np.ones(g.size))
            if span_lower <= span_upper:
                x = g.lower + span_lower * d
                if np.all(x <= g.upper):
                    break
            else:
                x = g.upper - span_upper * d
                if np.all(x >= g.lower):
                    break
        else:
            raise ValueError(f"group {g.name!r} (size {g.size}, total = {g.total}, bounds [{g.lower}, {g.upper}]): "
                             f"no uniform draw fell inside the bounds in {MAX_ATTEMPTS} attempts (an acceptance "
                             f"rate below {1 / MAX_ATTEMPTS:g}); the sampler serves groups of a few variables")
        parts.append(g.repair(x))
    return np.concatenate(parts)


METHODS = {
    "cmaes": cmaes,
    "differential_evolution": differential_evolution,
    "uniform_sampling": uniform_sampling,
    "nelder_mead": nelder_mead,
}
"""Baselines by name: `f(objective, constraints, budget, seed) -> Trace`."""


def _null_space_box(constraints: Constraints) -> list[tuple[float, float]]:
    x0, N = constraints.x0(), constraints.null_basis()
    # x = x0 + N z within [lower, upper]: min and max of each z_k over that polytope.
    A_ub = np.vstack([N, -N])
    b_ub = np.concatenate([constraints.upper - x0, x0 - constraints.lower])
    out = []
    for k in range(N.shape[1]):
        c = np.zeros(N.shape[1])
        c[k] = 1.0
        lo = scipy.optimize.linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=(None, None)).fun
        hi = -scipy.optimize.linprog(-c, A_ub=A_ub, b_ub=b_ub, bounds=(None, None)).fun
        out.append((lo, hi))
    return out
