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
