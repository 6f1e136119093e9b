"""Slip, lift and the env's slip penalty against exact kinematics: vertex states placed by hand, truth known.

The truth is the motion put into the MuJoCo state, not the metric's formula: a rigid rotation and
translation of both modules is no slip and no lift at any docking position; the male tab's vertices moved
by d along the pull-out axis (under a 30 degree turn of the pair, so that a frame error shows) are a slip
of d at that position, moved across the axis no slip, raised by h a lift of h. Module 1 shifted rigidly
against module 0 is a slip of the shift along each position's axis, and the env's penalty for it is
-slip_weight x the sum of max(slip, 0) / lock height, the lock height taken from the topology's tabs.
One tab's slip leaves its neighbours' readings at 0 (it had leaked into them as a quarter of it, through
slot frames that held the female module's own male tabs).
"""

import mujoco
import numpy as np
import pytest

from sim_env.env import PuzzleDockEnv
from sim_env.gait import GaitParams
from sim_env.metrics import slip
from sim_env.scene import MM, SceneParams, topology

DT = 1e-7
"""s: one physics step this short moves no vertex measurably (checked), so a step reads the placed state."""
SLIP_WEIGHT = 2.5
RIGID = [  # degrees, pivot (m), shift (m)
    (5.0, (0.031, -0.047), (0.0, 0.0)),
    (30.0, (-0.12, 0.08), (0.013, -0.021)),
    (-140.0, (0.2, 0.15), (-0.05, 0.004)),
]


@pytest.fixture(scope="module")
def env():
    params = GaitParams(scene=SceneParams(timestep=DT), settle=0.0, force_every=1)
    return PuzzleDockEnv(params=params, control_period=DT, slip_weight=SLIP_WEIGHT, task_weight=0.0,
                        energy_weight=0.0)


def _place(scene, data, degrees, pivot, shift, lift=0.0, tab=None, tab_move=(0.0, 0.0, 0.0)):
    """Put every vertex at its rest position, the male tab of position `tab` moved by `tab_move` (m, in
    the rest frame), then the whole lot turned by `degrees` about `pivot`, shifted by `shift` and raised
    by `lift`; velocities zero. The vertices are bodies on x, y, z slides whose qpos is the offset from rest."""
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pivot, shift = np.asarray(pivot), np.asarray(shift)
    data.qpos[:] = 0.0
    data.qvel[:] = 0.0
    for i, m in enumerate(scene.modules):
        xy, z = m.points.copy(), np.full(len(m.points), lift)
        if tab is not None and i == tab.male:
            xy[tab.tab] += tab_move[:2]
            z[tab.tab] += tab_move[2]
        data.qpos[scene.qadr[i][:, :2]] = (xy - pivot) @ rot.T + pivot + shift - m.points
        data.qpos[scene.qadr[i][:, 2]] = z
    mujoco.mj_forward(scene.model, data)


def _readings(scene, data):
    return np.array([slip(scene, data, p) for p in scene.positions])


@pytest.mark.parametrize("degrees, pivot, shift", RIGID)
def test_a_rigid_motion_of_the_pair_is_no_slip_and_no_lift(env, degrees, pivot, shift):
    sc = env.scene
    data = mujoco.MjData(sc.model)
    _place(sc, data, degrees, pivot, shift, lift=0.003)
    moved = sc.vertices(data, 0)[:, :2] - sc.modules[0].points
    assert np.abs(moved).max() > 0.01  # the state really moved (by cm)
    np.testing.assert_allclose(_readings(sc, data), 0.0, atol=1e-9)


def _others(scene, j):
    return [k for k in range(len(scene.positions)) if k != j]


@pytest.mark.parametrize("d", [1.5 * MM, -0.7 * MM])
def test_the_male_tab_moved_along_the_axis_slips_by_exactly_that(env, d):
    sc = env.scene
    data = mujoco.MjData(sc.model)
    for j, pos in enumerate(sc.positions):
        _place(sc, data, 30.0, (0.02, -0.03), (0.01, 0.005), tab=pos, tab_move=(*(d * pos.axis), 0.0))
        got = _readings(sc, data)
        assert got[j] == pytest.approx((d, 0.0), abs=1e-9), pos.name
        np.testing.assert_allclose(got[_others(sc, j)], 0.0, atol=1e-9, err_msg=pos.name)


def test_the_male_tab_moved_across_the_axis_is_no_slip_and_raised_is_lift(env):
    sc = env.scene
    data = mujoco.MjData(sc.model)
    for j, pos in enumerate(sc.positions):
        across = 2 * MM * np.array([-pos.axis[1], pos.axis[0]])
        _place(sc, data, 30.0, (0.02, -0.03), (0.01, 0.005), tab=pos, tab_move=(*across, 0.0))
        got = _readings(sc, data)
        assert got[j] == pytest.approx((0.0, 0.0), abs=1e-9), pos.name
        np.testing.assert_allclose(got[_others(sc, j)], 0.0, atol=1e-9, err_msg=pos.name)
        _place(sc, data, 30.0, (0.02, -0.03), (0.01, 0.005), tab=pos, tab_move=(0.0, 0.0, 1.2 * MM))
        got = _readings(sc, data)
        assert got[j] == pytest.approx((0.0, 1.2 * MM), abs=1e-9), pos.name
        np.testing.assert_allclose(got[_others(sc, j)], 0.0, atol=1e-9, err_msg=pos.name)


def test_one_tabs_slip_does_not_leak_into_its_neighbours(env):
    # A slot's frame is the female module's vertices within 45 mm, which reach the female's own male tabs
    # beside it; they are left out, else one tab's slip of d read as 0.25-0.30 d at its neighbours.
    sc = env.scene
    data = mujoco.MjData(sc.model)
    for j, pos in enumerate(sc.positions):
        _place(sc, data, 0.0, (0.0, 0.0), (0.0, 0.0), tab=pos, tab_move=(*(MM * pos.axis), 0.0))
        np.testing.assert_allclose(_readings(sc, data)[_others(sc, j)], 0.0, atol=1e-9, err_msg=pos.name)
        assert all(np.intersect1d(q.slot, pos.tab).size == 0 for q in sc.positions if 1 - q.male == pos.male)


def _lock_heights(scene):
    """The tabs' depth from the neck line's midpoint to the free end's (bottom corners') midpoint, m,
    read from the topology's features (the scene's planar outline of its first module, edge 0)."""
    feats = {f"{f.row}_{f.k}": f for f in topology(scene.params.topology).modules[0].features if f.slot == 0}
    return np.array([np.linalg.norm(feats[p.name].neck.mean(axis=0) - feats[p.name].bottom.mean(axis=0)) * MM
                     for p in scene.positions])


def test_lock_height_is_the_topology_tabs_depth_from_neck_to_free_end(env):
    lock = _lock_heights(env.scene)
    np.testing.assert_allclose([p.lock_height for p in env.scene.positions], lock, rtol=1e-12)
    assert np.all((0.015 < lock) & (lock < 0.022))  # about 18 mm: a tab, not a unit slip


@pytest.mark.parametrize("j, d", [(0, 1.5 * MM), (1, 1.5 * MM), (2, 1.5 * MM), (3, 1.5 * MM), (1, -0.5 * MM)])
def test_env_slip_penalty_is_weight_times_slip_over_lock_height(env, j, d):
    """Module 1 shifted rigidly against module 0 by v = +-d x axis of position j (the pair turned 30 deg on
    top). Both modules stay rigid, so every position's slip is the relative shift along its axis, +-v . axis
    (+ where module 1 is the male): d at position j, nearly d at the others (their axes are within 10 deg).
    """
    sc = env.scene
    lock = _lock_heights(sc)
    sign = np.array([1.0 if p.male == 1 else -1.0 for p in sc.positions])
    v = sign[j] * d * sc.positions[j].axis
    truth = sign * np.array([v @ p.axis for p in sc.positions])
    assert truth[j] == pytest.approx(d, abs=1e-15) and np.all(np.sign(truth) == np.sign(d))
    env.reset(seed=0)
    data = env.runner.data
    _place(sc, data, 30.0, (0.02, -0.03), (0.01, 0.005))
    a = np.radians(30.0)
    data.qpos[sc.qadr[1][:, :2]] += np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ v
    before = data.qpos.copy()
    _, reward, terminated, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert np.abs(data.qpos - before).max() < 1e-10  # the one physics step left the placed state as it was
    np.testing.assert_allclose(info["slip"], truth, atol=1e-9)
    expected = -SLIP_WEIGHT * np.sum(np.maximum(truth, 0.0) / lock)  # pushed in (d < 0): no penalty
    assert info["reward_slip"] == pytest.approx(expected, abs=1e-6)
    assert reward == pytest.approx(expected, abs=1e-6)  # the task and energy weights are 0
    assert not terminated
