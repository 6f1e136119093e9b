"""2D FEM pull-out of a docked tab: slack, then a holding force that rises and peaks."""

import numpy as np
import pytest

from models.pullout import PulloutParams, geometry, pullout


def test_geometry_leaves_the_clearance_and_the_tab_is_locked():
    g = geometry(PulloutParams())
    assert g["male"].distance(g["female"]) == pytest.approx(PulloutParams().gap, rel=0.05)
    # Dovetail: the tab's free end is wider than the slot's mouth, so pulling must deform it.
    male, female = g["male"], g["female"]
    assert not male.intersects(female)
    assert g["lock_height"] > 10.0


@pytest.fixture(scope="module")
def fem_pull():
    return pullout(PulloutParams(pull=0.9, steps=18))


def test_pullout_slack_then_holding_force(fem_pull):
    r = fem_pull
    assert r.converged, r.reason
    gap = r.params.gap
    assert np.all(np.abs(r.force[r.pull < gap]) < 1e-6)  # no contact while the clearance closes
    assert r.peak_force > 0.05  # N
    assert np.argmax(r.force) > np.argmax(r.pull > gap)


@pytest.fixture(scope="module")
def frictionless_pull():
    return pullout(PulloutParams(pull=0.9, steps=36, friction=0.0))


def test_a_frictionless_pull_stores_the_work_the_clamp_does(frictionless_pull):
    """Conservation: without friction the clamp's work along the pull, the integral of the force curve,
    is the potential the solve stores (strain energy plus the contact barrier) at every step. Measured
    with 36 steps: 0.219 N mm of work, at most 0.0028 N mm (1.3 %) from the potential, the trapezoid rule's
    error on a force curve that steps as contacts change."""
    r = frictionless_pull
    assert r.converged, r.reason
    work = np.concatenate([[0.0], np.cumsum(0.5 * (r.force[1:] + r.force[:-1]) * np.diff(r.pull))])
    stored = r.energy - r.energy[0]
    assert work[-1] > 0.1  # N mm: the tab was squeezed through the slot's mouth
    np.testing.assert_allclose(work, stored, atol=0.03 * work[-1])


def test_friction_on_the_dovetail_flanks_multiplies_the_holding_force(fem_pull, frictionless_pull):
    """The paper's silicone-on-silicone friction (1.0) holds the tab 5.8 times as hard as none (0.196 against
    0.034 N): the flanks press on each other as the tab is squeezed, and Coulomb's friction adds mu times
    that pressure along them."""
    assert fem_pull.peak_force > 3 * frictionless_pull.peak_force > 0.05
