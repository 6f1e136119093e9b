"""Docked modules in MuJoCo: rest, a gait cycle, idle modules, determinism (short runs)."""

from dataclasses import replace

import numpy as np
import pytest

from sim_env.gait import GaitParams, Runner, run, slip_series
from sim_env.metrics import penetrations
from sim_env.scene import build_pair


@pytest.fixture(scope="module")
def scene():
    return build_pair(GaitParams().scene)


def test_docked_pair_rests_docked_without_interpenetration(scene):
    r = Runner(GaitParams(), scene)
    assert penetrations(scene, r.data) == 0
    r.advance(4.0, 0)
    s, lift, _ = r.measure()
    heights = np.array([p.lock_height for p in scene.positions])
    assert np.all(np.abs(s) < 0.01 * heights)
    assert np.all(np.abs(lift) < 2 * scene.z0)
    assert penetrations(scene, r.data) == 0


def _contraction(r):
    out = []
    for w in r.actuator.wires:
        v = r.scene.vertices(r.data, w.module)[:, :2]
        a, b = v[w.ends[0]].T @ w.weights[0], v[w.ends[1]].T @ w.weights[1]
        out.append(np.linalg.norm(b - a))
    return np.array(out)


def test_rotation_cycle_bends_each_commanded_limb_and_they_return(scene):
    p = GaitParams(scenario="single")
    r = Runner(p, scene)
    r.advance(0.2, 0)
    rest = _contraction(r)
    free = [k for k in range(4) if k != scene.modules[0].docked_slot]
    ids = [r.actuator.index(0, k) for k in free]
    hold = p.period / len(p.gait)
    for state in p.gait:
        before = _contraction(r)
        r.advance(hold, state)
        shortening = before - _contraction(r)
        limb = state.bit_length() - 1
        if limb in free:
            # The limb heated now shortens the most of the module's free limbs (the others cool), by > 0.5 mm.
            assert ids[int(np.argmax(shortening[ids]))] == r.actuator.index(0, limb)
            assert shortening[r.actuator.index(0, limb)] > 5e-4
        else:
            # The docked limb's state: nothing heats, so nothing is newly shortened.
            assert r.actuator.activation[r.actuator.index(0, limb)] == 0.0
    r.advance(6 * p.wires.sma.tau_cool, 0)
    assert np.abs(rest - _contraction(r)).max() < 2e-4  # back within 0.2 mm


def test_docked_limb_and_passive_module_stay_idle(scene):
    r = Runner(GaitParams(scenario="single"), scene)
    docked = r.actuator.index(0, scene.modules[0].docked_slot)
    passive = [i for i, w in enumerate(r.actuator.wires) if w.module == 1]
    assert not r.mask(0b1111)[docked] and not r.mask(0b1111)[passive].any()


def test_idle_module_does_not_drift(scene):
    r = Runner(GaitParams(), scene)
    r.advance(0.2, 0)
    before = [scene.vertices(r.data, i).copy() for i in range(2)]
    r.advance(4.0, 0)
    for i in range(2):
        assert np.abs(scene.vertices(r.data, i) - before[i]).max() < 5e-5  # 0.05 mm


def test_same_seed_same_slip_series_other_seed_differs(scene):
    p = GaitParams(cycles=1, settle=0.1, period=2.0, scenario="single")
    a, b = run(p, scene), run(p, scene)
    c = run(replace(p, seed=1), scene)
    np.testing.assert_array_equal(a.slip, b.slip)
    assert not np.array_equal(a.slip, c.slip)


def test_slip_series_is_cycles_by_positions():
    s = slip_series({"cycles": 1, "period": 1.0, "scenario": "single"})
    assert s.shape == (1, 4)
    np.testing.assert_array_equal(s, slip_series({"period": 1.0, "scenario": "single", "cycles": 1}))
    with pytest.raises(ValueError, match="effects"):
        slip_series({"wind": 3})


def test_softer_tabs_are_their_own_flex_and_rest_docked():
    from sim_env.gait import design_params

    p, info = design_params()
    assert 0 < info["used"] < 1
    sc = build_pair(p.scene)
    assert sc.model.nflex == 4  # two modules, each with its tabs apart
    r = Runner(p, sc)
    r.advance(3.0, 0)
    s, _, _ = r.measure()
    assert all(abs(x) < 0.01 * q.lock_height for x, q in zip(s, sc.positions))
    assert penetrations(sc, r.data) == 0


def test_a_hold_of_an_odd_number_of_steps_heats_the_wires_for_that_long_exactly(scene):
    # The lag is updated every force_every (2) steps; the last update of a 51-step hold covers one step.
    from models.sma import thermal_step

    r = Runner(GaitParams(), scene)
    dt = scene.model.opt.timestep
    on = np.full(len(r.actuator.wires), r.params.wires.current)
    r.drive(51 * dt, on)
    exact = thermal_step(np.zeros_like(on), on / r.params.wires.sma.max_current, 51 * dt, r.params.wires.sma)
    np.testing.assert_allclose(r.actuator.activation, exact, rtol=1e-12)
    assert r.steps == 51 and r.time == pytest.approx(51 * dt)


def test_the_gait_keeps_its_period_where_a_state_s_hold_is_not_whole_steps(scene):
    # 1 s / 4 states = 12.5 steps of 20 ms: holds of 12 and 13 steps in turn, 50 a cycle.
    res = run(GaitParams(cycles=3, period=1.0, settle=0.5), scene)
    assert res.sim_seconds == pytest.approx(0.5 + 3 * 1.0)
    with pytest.raises(ValueError, match=r"period = 0.01 is invalid; valid range: \[4 x timestep = 0.08"):
        GaitParams(period=0.01)
