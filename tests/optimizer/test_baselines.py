"""Baselines: exact budgets, feasible points only, seeded, an exactly uniform sampler, and known optima found."""

import contextlib
import math
import signal

import numpy as np
import pytest
import scipy.stats

from optimizer import baselines
from optimizer.baselines import METHODS, sample_uniform
from optimizer.constraints import Constraints, SumGroup, paper_constraints
from optimizer.objectives import PAPER_OPTIMUM, make_objective

C = paper_constraints()


class _Recorder:
    def __init__(self, kind):
        self.f = make_objective(kind)
        self.xs = []

    def __call__(self, x):
        self.xs.append(np.array(x))
        return self.f(x)


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("budget", [1, 37, 256])
def test_exact_budget_of_feasible_evaluations(method, budget):
    rec = _Recorder("rosenbrock")
    trace = METHODS[method](rec, C, budget, seed=0)
    assert len(rec.xs) == len(trace.values) == budget
    for x in rec.xs:
        assert np.all(x >= C.lower) and np.all(x <= C.upper)
        assert np.all(np.abs(C.equality_matrix @ x - C.totals) <= 1e-9)
    assert trace.best_value == trace.values.min() == rec.f(trace.best_x)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_baselines_are_reproducible_by_seed(method):
    f = make_objective("rastrigin")
    a, b, c = (METHODS[method](f, C, 64, seed=s) for s in (1, 1, 2))
    assert np.array_equal(a.values, b.values)
    assert not np.array_equal(a.values, c.values) or method == "nelder_mead"  # NM starts at X0


def test_nelder_mead_finds_the_quadratic_optimum():
    trace = METHODS["nelder_mead"](make_objective("quadratic"), C, 256, seed=0)
    assert np.linalg.norm(trace.best_x - np.array(PAPER_OPTIMUM)) < 1e-3


def test_nelder_mead_restarts_from_uniform_draws_not_from_x0():
    """Once a simplex has converged (here on |x - X0|^2, the optimum at X0 itself), the next starts at a
    uniform draw from the feasible set: points half of r_max and more from X0 get evaluated (7 in 3000
    evaluations, measured; restarts from X0 each time never go past 2.4 mm of r_max = 7.65)."""
    c = paper_constraints()
    x0, seen = c.x0(), []

    def distance_squared(x):
        seen.append(np.linalg.norm(x - x0))
        return float(np.sum((x - x0) ** 2))

    baselines.nelder_mead(distance_squared, c, 3000, seed=0)
    assert len(seen) == 3000 and sum(d > c.r_max() / 2 for d in seen) >= 3


def test_uniform_sampler_has_the_marginals_of_a_uniform_simplex():
    # With the paper's bounds the upper bounds do not cut the scaled simplices,
    # so (h1 - 3.5) / 4.5 ~ Beta(1, 2) and (w1 - 3.5) / 7.5 ~ Beta(1, 4).
    rng = np.random.default_rng(0)
    X = np.array([sample_uniform(C, rng) for _ in range(3000)])
    assert scipy.stats.kstest((X[:, 0] - 3.5) / 4.5, scipy.stats.beta(1, 2).cdf).pvalue > 0.01
    assert scipy.stats.kstest((X[:, 3] - 3.5) / 7.5, scipy.stats.beta(1, 4).cdf).pvalue > 0.01
    assert scipy.stats.kstest((X[:, 3] - 3.5) / 7.5, scipy.stats.beta(1, 3).cdf).pvalue < 1e-6


def test_uniform_sampler_is_uniform_when_upper_bounds_cut():
    # Heights in [4, 6] summing to 15 form a hexagon; its slice at h1 = t has
    # length 2 - |t - 5|, so P(h1 > 5.5) = int_5.5^6 (7 - t) dt / 3 = 0.625 / 3.
    c = paper_constraints(h_lower=4.0, h_upper=6.0, w_lower=4.0, w_upper=6.5)
    rng = np.random.default_rng(1)
    h1 = np.array([sample_uniform(c, rng)[0] for _ in range(4000)])
    expected = 0.625 / 3.0
    assert abs(np.mean(h1 > 5.5) - expected) < 4 * np.sqrt(expected * (1 - expected) / len(h1))
    assert abs(np.mean(h1 < 4.5) - expected) < 4 * np.sqrt(expected * (1 - expected) / len(h1))


@contextlib.contextmanager
def _within(seconds):
    """Fail, rather than hang, if the block runs longer than `seconds`."""
    def expire(*_):
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _irwin_hall_cdf(m, t):
    """P(U_1 + ... + U_m <= t) for independent U(0, 1)."""
    t = np.clip(t, 0.0, m)
    return sum((-1) ** k * math.comb(m, k) * np.where(t > k, t - k, 0.0) ** m for k in range(m + 1)) / math.factorial(m)


def _first_variable_cdf(g, x):
    # On {y in [0, 1]^n, sum y = s}, y = (x - lower) / (upper - lower), the slice at y_1 = a has the
    # volume of the Irwin-Hall density f_{n-1}(s - a): P(y_1 <= a) = (F(s) - F(s - a)) / (F(s) - F(s - 1)).
    width = g.upper - g.lower
    s, a, F = (g.total - g.size * g.lower) / width, (x - g.lower) / width, _irwin_hall_cdf
    return (F(g.size - 1, s) - F(g.size - 1, s - a)) / (F(g.size - 1, s) - F(g.size - 1, s - 1.0))


@pytest.mark.parametrize("bounds", [
    {},  # no upper bound cuts: a scaled simplex
    dict(h_lower=4.0, h_upper=6.0, w_lower=4.0, w_upper=6.5),  # cut, drawn from the lower simplex
    dict(h_upper=5.3, w_upper=5.1),  # near-pinned: the old sampler accepted 1 draw in ~1e5 for w
    dict(h_lower=4.0, h_upper=5.8, w_lower=4.0, w_upper=5.8),  # cut, drawn from the upper simplex
])
def test_uniform_sampler_has_the_exact_marginal_and_the_centroid_of_the_polytope(bounds):
    c = paper_constraints(**bounds)
    rng = np.random.default_rng(2)
    with _within(20.0):
        X = np.array([sample_uniform(c, rng) for _ in range(3000)])
    for g, s in zip(c.groups, c.slices):
        first = X[:, s.start]
        assert scipy.stats.kstest(first, lambda x: _first_variable_cdf(g, x)).pvalue > 0.01, g
        # The polytope is symmetric under permutations of a group, so its centroid is total / size.
        err = X[:, s].std(axis=0) / np.sqrt(len(X))
        assert np.all(np.abs(X[:, s].mean(axis=0) - g.total / g.size) < 4 * err), g


def test_the_marginal_check_tells_a_sampler_that_repairs_instead_of_rejecting():
    # The same simplex draws as the sampler's, put back into the bounds by `repair` instead of rejected:
    # the centroid stays total / size by symmetry, the marginal does not.
    c = paper_constraints(h_lower=4.0, h_upper=5.8, w_lower=4.0, w_upper=5.8)
    rng = np.random.default_rng(2)
    for g in c.groups:
        span = g.size * g.upper - g.total
        first = [g.repair(g.upper - span * rng.dirichlet(np.ones(g.size)))[0] for _ in range(3000)]
        assert scipy.stats.kstest(first, lambda x: _first_variable_cdf(g, x)).pvalue < 1e-6, g


@pytest.mark.parametrize("method", sorted(METHODS))
def test_a_pinned_group_is_its_one_point_and_every_baseline_finishes(method):
    # w_upper = 25 / 5 leaves the widths one point, 5 mm each; the heights stay free.
    c = paper_constraints(w_upper=5.0)
    with _within(30.0):
        x = sample_uniform(c, np.random.default_rng(0))
        rec = _Recorder("quadratic")
        trace = METHODS[method](rec, c, 32, seed=0)
    assert np.all(x[3:] == 5.0) and abs(x[:3].sum() - 15.0) <= 1e-9 and np.ptp(x[:3]) > 0
    assert len(trace.values) == len(rec.xs) == 32
    for x in rec.xs:
        assert np.all(x >= c.lower) and np.all(x <= c.upper)
        assert np.all(np.abs(c.equality_matrix @ x - c.totals) <= 1e-9)


def test_every_baseline_on_a_single_feasible_point_evaluates_it():
    c = paper_constraints(h_lower=5.0, w_upper=5.0)
    for method in sorted(METHODS):
        with _within(30.0):
            trace = METHODS[method](make_objective("quadratic"), c, 8, seed=0)
        assert len(trace.values) == 8 and np.allclose(trace.best_x, 5.0, rtol=0, atol=1e-9), method


def test_the_sampler_gives_up_on_a_group_it_cannot_draw_and_names_it(monkeypatch):
    # 60 variables in [0, 1] summing to 30: the smaller simplex holds the cube's slice ~1e-8 of the time.
    monkeypatch.setattr(baselines, "MAX_ATTEMPTS", 1000)
    c = Constraints((SumGroup("big", 60, 30.0, 0.0, 1.0),))
    with pytest.raises(ValueError, match=r"group 'big' \(size 60, total = 30.0, bounds \[0.0, 1.0\]\): no uniform "
                                         r"draw fell inside the bounds in 1000 attempts"):
        sample_uniform(c, np.random.default_rng(0))


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("seed", [-1, 1.0, True])
def test_a_seed_outside_the_integers_from_0_is_refused(method, seed):
    with pytest.raises(ValueError, match=rf"seed = {seed!r} is outside the valid range: integers in \[0, inf\)"):
        METHODS[method](make_objective("quadratic"), C, 4, seed=seed)


# CMA-ES and DE minimise: on the synthetic quadratic (optimum PAPER_OPTIMUM, value 0; f(X0) = 5.96) they end
# near the optimum. Measured at 512 evaluations, seeds 0-29: CMA-ES ends 0.0012-0.023 mm from it (seeds 0-4 at
# most 0.014), best value at most 5.3e-4; DE ends 0.0085-0.144 mm from it (seeds 0-4 at most 0.126), best at
# most 0.021; the best after 64 evaluations is at least 27 times the final one for both. Told to maximise (the
# objective handed to cma / scipy negated), CMA-ES ends 1.4-2.9 mm and DE 1.3-3.4 mm away, best 1.7-11.
# At 256 evaluations CMA-ES is still 0.06-0.23 mm away and DE 0.19-0.82 mm (seeds 0-9), hence the 512.
@pytest.mark.parametrize("method, distance, fraction", [("cmaes", 0.05, 1e-3),
                                                        ("differential_evolution", 0.3, 1e-2)])
def test_cmaes_and_de_find_the_quadratic_optimum(method, distance, fraction):
    f = make_objective("quadratic")
    f_x0 = f(C.x0())
    for seed in range(5):
        trace = METHODS[method](f, C, 512, seed=seed)
        assert np.linalg.norm(trace.best_x - np.array(PAPER_OPTIMUM)) < distance, seed
        assert trace.best_value < fraction * f_x0, seed
        # the best value is reached near the end, not at a lucky first draw
        assert trace.best_so_far()[63] > trace.best_value, seed


def test_de_beats_uniform_sampling_at_the_same_budget_on_every_seed():
    # DE is a search, not a sampler: measured at 512 evaluations, seeds 0-29, DE's best is 7e-5-0.021 and
    # uniform sampling's 0.58-2.0 (maximising, DE's best is 1.7-11).
    f = make_objective("quadratic")
    for seed in range(5):
        de = METHODS["differential_evolution"](f, C, 512, seed=seed)
        uniform = METHODS["uniform_sampling"](f, C, 512, seed=seed)
        assert de.best_value < 0.1 * uniform.best_value, seed
