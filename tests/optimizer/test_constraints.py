"""Eq. 5 and r_max: closed forms against brute force."""

import numpy as np
import pytest

from optimizer.baselines import sample_uniform
from optimizer.constraints import TOLERANCE, Constraints, SumGroup, paper_constraints

BOUNDS = [
    {},  # the paper's: lower 3.5, upper implied by the sums (8 and 11)
    dict(h_lower=4.0, w_lower=4.0, h_upper=6.0, w_upper=6.5),
    dict(h_lower=3.5, w_lower=3.5, h_upper=5.5, w_upper=9.0),
    dict(h_lower=2.0, w_lower=1.0, h_upper=7.0, w_upper=5.2),
    dict(h_lower=5.0, w_lower=3.5),  # heights pinned at 5 mm: r_max from widths only
]


def test_eq5_has_18_equations_in_24_unknowns_and_x0_is_uniform():
    c = paper_constraints()
    A, b = c.system()
    assert A.shape == (18, 24) and b.shape == (18,)
    assert np.linalg.matrix_rank(A) == 18
    X0 = np.linalg.pinv(A) @ b
    np.testing.assert_allclose(A @ X0, b, atol=TOLERANCE)
    assert np.all(X0 >= -TOLERANCE)
    np.testing.assert_allclose(c.x0(), np.full(8, 5.0), atol=TOLERANCE)
    np.testing.assert_allclose(c.slack(c.x0()), X0, atol=TOLERANCE)


@pytest.mark.parametrize("bounds", BOUNDS + [dict(H=14.3, L=23.9, h_lower=3.1, w_lower=4.7)])
def test_x0_is_each_group_s_mean_exactly_and_holds_its_bounds(bounds):
    c = paper_constraints(**bounds)
    A, b = c.system()
    x0 = c.x0()
    np.testing.assert_allclose(c.slack(x0), np.linalg.pinv(A) @ b, rtol=0, atol=1e-12)  # it is A^+ b
    assert np.array_equal(x0, np.concatenate([np.full(g.size, g.total / g.size) for g in c.groups]))
    assert np.all(x0 >= c.lower) and np.all(x0 <= c.upper)  # exactly, also where a group is pinned


def test_x0_has_the_same_bits_whatever_blas_kernels_the_cpu_gets(older_blas_kernels, python_output):
    # Every candidate descends from X0: a log written on one CPU must resume on another.
    code = ("from optimizer.constraints import paper_constraints; "
            "print(paper_constraints(H=14.3, L=23.9, h_lower=3.1, w_lower=3.6).x0().tobytes().hex())")
    outputs = [python_output(code, extra) for extra in ({}, {"OPENBLAS_CORETYPE": older_blas_kernels})]
    assert len(outputs[0]) == 8 * 16 and outputs[0] == outputs[1], outputs


def test_default_upper_bounds_are_what_the_sums_imply():
    h, w = paper_constraints().groups
    assert (h.size, h.total, h.lower, h.upper) == (3, 15.0, 3.5, 8.0)
    assert (w.size, w.total, w.lower, w.upper) == (5, 25.0, 3.5, 11.0)


@pytest.mark.parametrize("bounds", BOUNDS)
def test_r_max_equals_the_vertex_enumeration_maximum(bounds):
    c = paper_constraints(**bounds)
    V = c.vertices()
    assert len(V) > 0 and all(c.contains(v, tol=1e-6) for v in np.clip(V, c.lower, c.upper))
    d = np.linalg.norm(V - c.x0(), axis=1)
    assert c.r_max() == pytest.approx(d.max(), rel=1e-12, abs=1e-12)
    assert c.r_max(squared=True) == pytest.approx(d.max() ** 2, rel=1e-12, abs=1e-12)


def test_r_max_of_the_paper_bounds():
    # (8, 3.5, 3.5) and (11, 3.5, 3.5, 3.5, 3.5) around 5 mm: 13.5 + 45 mm^2.
    assert paper_constraints().r_max(squared=True) == pytest.approx(58.5)


@pytest.mark.parametrize("bounds", BOUNDS[:4])
def test_projection_is_feasible_and_closest(bounds):
    c = paper_constraints(**bounds)
    V = c.vertices()
    rng = np.random.default_rng(1)
    for _ in range(200):
        y = rng.normal(5.0, 3.0, c.size)
        p = c.project(y)
        assert c.contains(p)
        # Variational inequality of the Euclidean projection onto a convex set.
        assert np.all((V - p) @ (y - p) <= 1e-7)
        np.testing.assert_allclose(c.project(p), p, atol=1e-12)


def test_null_basis_is_orthonormal_and_keeps_the_sums():
    c = paper_constraints()
    N = c.null_basis()
    assert N.shape == (8, 6)
    np.testing.assert_allclose(N.T @ N, np.eye(6), atol=1e-14)
    np.testing.assert_allclose(c.equality_matrix @ N, 0.0, atol=1e-14)


@pytest.mark.parametrize("kwargs, words", [
    (dict(h_lower=6.0), ["'h'", "lower = 6.0", "[0, 5.0]", "infeasible"]),
    (dict(w_lower=3.0, w_upper=4.0), ["'w'", "upper = 4.0", "[5.0, inf)", "infeasible"]),
    (dict(h_lower=4.0, h_upper=3.0), ["'h'", "upper = 3.0", "[5.0, inf)"]),
    (dict(w_lower=-1.0), ["'w'", "lower = -1.0", "[0, inf)"]),
])
def test_infeasible_bounds_are_rejected_with_the_input_value_and_range(kwargs, words):
    with pytest.raises(ValueError) as err:
        paper_constraints(**kwargs)
    for word in words:
        assert word in str(err.value)


def test_group_of_one_is_rejected():
    with pytest.raises(ValueError, match=r"size = 1 is outside the valid range \[2, inf\)"):
        Constraints((SumGroup("h", 1, 5.0, 3.5, 8.0),))


def test_contains_is_exact_on_bounds():
    c = paper_constraints()
    x = c.x0()
    assert c.contains(x)
    y = x.copy()
    y[0], y[1] = 3.5 - 1e-15, 6.5 + 1e-15
    assert not c.contains(y)
    z = x.copy()
    z[0] += 1e-8
    assert not c.contains(z)


@pytest.mark.parametrize("field", ["total", "lower", "upper"])
def test_a_bound_or_sum_that_is_not_finite_is_refused_naming_it(field):
    values = {"total": 15.0, "lower": 3.5, "upper": 8.0, field: float("inf")}
    with pytest.raises(ValueError, match=rf"group 'h': {field} = inf is outside the valid range: a finite"):
        SumGroup("h", 3, **values)



def test_a_bound_typed_as_the_groups_mean_is_the_mean_not_a_rounding_refusal():
    # 23.9 / 5 is 4.779999999999999 in floating point, so 5 x 4.78 > 23.9 by 4e-15.
    g = SumGroup("w", 5, 23.9, 4.78, 6.0)
    assert g.lower == 23.9 / 5
    c = Constraints((SumGroup("h", 3, 15.0, 3.5, 8.0), g))
    x = sample_uniform(c, np.random.default_rng(0))
    assert c.contains(x) and np.all(x[3:] == 23.9 / 5) and np.ptp(x[:3]) > 0
    # beyond the tolerance the bound is still infeasible, and named
    with pytest.raises(ValueError, match=r"lower = 4.78001 is outside the valid range"):
        SumGroup("w", 5, 23.9, 4.78001, 6.0)
    with pytest.raises(ValueError, match=r"upper = 4.77999 is outside the valid range"):
        SumGroup("w", 5, 23.9, 3.5, 4.77999)
