"""MuJoCo's pull-out force of a docked tab against the 2D FEM's on the same geometry (within 25%)."""

import pytest

from models.pullout import PulloutParams, pullout
from sim_env.pullout import pull
from sim_env.scene import SceneParams

TOLERANCE = 0.25  # issue 7


def test_mujoco_pullout_matches_fem():
    test = PulloutParams(pull=0.9, steps=18)
    fem = pullout(test)
    assert fem.converged, fem.reason
    mj = pull(SceneParams(), test)
    assert not mj.held
    assert mj.force == pytest.approx(fem.peak_force, rel=TOLERANCE)
