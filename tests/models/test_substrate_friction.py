"""Substrate friction (`models.docking_calibration.SubstrateFriction`): a penalty-regularised Coulomb law with
history, checked against finite differences and against the closed-form stick-slip of a block on a spring."""

import numpy as np
import pytest
from scipy import optimize

from models.docking_calibration import SubstrateFriction

EPS = 0.01


def _friction(n=3, mu=0.7, seed=0):
    rng = np.random.default_rng(seed)
    return SubstrateFriction(rng.normal(size=(n, 2)), rng.uniform(0.5, 2.0, n), mu, eps=EPS), rng


@pytest.mark.parametrize("scale", [0.3 * EPS, 20 * EPS], ids=["stick", "slip"])
def test_gradient_and_hessian_match_finite_differences(scale):
    f, rng = _friction()
    f.commit(f.x_c + rng.normal(scale=scale, size=f.x_c.shape))  # some stored stretch
    x = f.x_c + rng.normal(scale=scale / 3, size=f.x_c.shape)
    h = 1e-7 * EPS
    g = f.gradient(x)
    fd = [(f.energy(x.ravel() + h * e) - f.energy(x.ravel() - h * e)) / (2 * h) for e in np.eye(x.size)]
    assert g == pytest.approx(fd, rel=1e-5, abs=1e-9)
    hess = f.hessian(x).toarray()
    fdh = np.column_stack([(f.gradient(x.ravel() + h * e) - f.gradient(x.ravel() - h * e)) / (2 * h)
                           for e in np.eye(x.size)])
    assert hess == pytest.approx(fdh, rel=1e-4, abs=1e-6 * hess.max())


def test_a_block_on_a_spring_sticks_and_slips_as_coulomb_says():
    """A node of weight w on a spring K, pulled by F along x through 3w, 5w, 4w, 1w: Coulomb gives
    u = (F - w)/K while it slides forward, sticks while |F - K u| <= w, and u = (F + w)/K sliding back."""
    K, w = 1.0, 1.0
    f = SubstrateFriction(np.zeros((1, 2)), np.array([w]), 1.0, eps=EPS)
    u, got = np.zeros(2), []
    for F in (3.0, 5.0, 4.0, 1.0):
        load = np.array([F, 0.0])
        res = optimize.minimize(lambda x: 0.5 * K * x @ x - load @ x + f.energy(x), u, method="trust-exact",
                                jac=lambda x: K * x - load + f.gradient(x),
                                hess=lambda x: K * np.eye(2) + f.hessian(x).toarray(), options={"gtol": 1e-12})
        u = res.x
        f.commit(u[None])
        got.append(u[0])
    # Sliding: exact; sticking: within the slip length eps of the regularisation.
    assert got[0] == pytest.approx(2.0, abs=1e-9)
    assert got[1] == pytest.approx(4.0, abs=1e-9)
    assert got[2] == pytest.approx(4.0, abs=EPS)   # unloaded by w < 2 w: stuck
    assert got[3] == pytest.approx(2.0, abs=1e-9)  # unloaded by 4 w: slides back, friction now forward


def test_the_docking_specimen_shows_friction_hysteresis_and_none_without_it():
    """Through 0.2, 0.3, 0.2 A the frictionless tab is where it was at 0.2 A on the way up; on a table
    (mu = 1) the two readings at 0.2 A differ (measured 0.01-0.04 mm at the markers, quadratic model)."""
    from models import docking_calibration as dc

    def loop(mu):
        ph = dc.physics_of({"substrate_friction.mu": mu}, "upper", (5,) * 8, (0.2, 0.3, 0.2), 0.8, order=1)
        return dc.displacement_at(ph, dc._solve(ph)[3].markers)

    free, table = loop(0.0), loop(1.0)
    assert np.abs(free[2] - free[0]).max() < 1e-4
    assert np.linalg.norm(table[2] - table[0], axis=1).max() > 0.01


def test_levels_reached_by_unloading_are_labelled_as_such():
    from models.docking_calibration import level_labels

    assert level_labels((0.2, 0.3, 0.25, 0.3)) == ["0.2 A", "0.3 A", "0.25 A after 0.3 A", "0.3 A, reading 2"]
    # Every level its own label, so that the error metrics keep each reading of a marker apart.
    for loop in ((0.2, 0.3, 0.2, 0.3), (0.3, 0.2, 0.1, 0.2), (0.1, 0.1, 0.1)):
        assert len(set(level_labels(loop))) == len(loop), level_labels(loop)
    assert level_labels((0.3, 0.2, 0.1, 0.2))[3] == "0.2 A after 0.3 A, reading 2"
