"""Baselines: exact budgets, feasible points only, seeded, and an exactly uniform sampler."""

import numpy as np
import pytest
import scipy.stats

from optimizer.baselines import METHODS, sample_uniform
from optimizer.constraints import paper_constraints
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
