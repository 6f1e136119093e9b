"""The limbs' SMA wires: each end a material point of the flex at the documented place, the force k I L along
the wire, equal and opposite at its ends (no net force, no net moment on the module). And the scene's
friction cone."""

import mujoco
import numpy as np
import pytest

from sim_env.actuation import Actuator, WireParams, limb_wires
from sim_env.scene import MM, SceneParams, build_pair


@pytest.fixture(scope="module")
def scene():
    return build_pair(SceneParams())


def _documented_ends(m, k, p=WireParams()):
    """The chord of limb k moved toward the module centre by `inset`, cut to its middle `span` (mm)."""
    centre = m.corners.mean(axis=0) / MM
    c0, c1 = m.corners[k] / MM, m.corners[(k + 1) % len(m.corners)] / MM
    q0, q1 = (c + p.inset * (centre - c) for c in (c0, c1))
    qm = (q0 + q1) / 2
    return qm + p.span * (q0 - qm), qm + p.span * (q1 - qm)


def test_each_wire_end_is_the_documented_point_of_the_flex(scene):
    # The ends had been the mass-weighted centroid of the vertices within 20 mm: on the coarse interior mesh
    # 1-3 vertices, up to 16.8 mm off the end and up to 14.6 degrees off the edge (a review's measurement).
    for w in limb_wires(scene):
        m = scene.modules[w.module]
        for ids, lam, e in zip(w.ends, w.weights, _documented_ends(m, w.slot)):
            assert len(ids) == 3 and np.all(lam >= 0) and lam.sum() == pytest.approx(1.0, abs=1e-15)
            at = m.points[ids].T @ lam / MM
            if w.slot == m.docked_slot:  # the docked limb's inner end falls in a slot: the nearest material
                assert np.linalg.norm(at - e) < 10.0
            else:
                np.testing.assert_allclose(at, e, atol=1e-9)


def test_a_wire_pulls_its_ends_together_with_k_i_l_and_no_net_force_or_moment(scene):
    act = Actuator(scene)
    data = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, data)
    act.activation[:] = 0.0
    k = act.index(0, 1)
    act.activation[k] = 1.0
    act.apply(data)
    w = act.wires[k]
    m = scene.modules[0]
    adr = scene.dofadr[0]
    f = np.column_stack([data.qfrc_applied[adr[:, 0]], data.qfrc_applied[adr[:, 1]]])
    assert np.abs(data.qfrc_applied).sum() == pytest.approx(np.abs(f).sum(), rel=1e-12)  # this module only
    tension = WireParams().sma.k * WireParams().sma.max_current * w.length_mm  # k I L, N (one wire, no divider)
    a, b = (m.points[ids].T @ lam for ids, lam in zip(w.ends, w.weights))
    u = (b - a) / np.linalg.norm(b - a)
    np.testing.assert_allclose(f[w.ends[0]].sum(axis=0), tension * u, rtol=1e-12)  # end 0 pulled toward end 1
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    moment = (m.points[:, 0] * f[:, 1] - m.points[:, 1] * f[:, 0]).sum()
    assert abs(moment) < 1e-12


def test_the_friction_cone_is_a_choice_the_model_carries_and_a_bad_one_is_refused():
    from models.errors import ParameterError

    assert build_pair(SceneParams(cone="pyramidal")).model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert build_pair(SceneParams()).model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC  # Coulomb's isotropic cone
    assert build_pair(SceneParams(impratio=10.0)).model.opt.impratio == 10.0
    with pytest.raises(ParameterError, match="impratio = 0"):
        SceneParams(impratio=0.0)
    with pytest.raises(ParameterError, match="cone = 'round' is invalid; valid range: 'elliptic' or 'pyramidal'"):
        SceneParams(cone="round")
