"""Each hidden effect's physics on its own, against a closed form, apart from the calibration engine.

The calibration tests hide an effect with `synthesize` and find it with `DockingMarkerModel`; both go
through the same effect code, so a wrong effect would be "recovered" at its true value. These check what
each effect does to the model's inputs.
"""

import numpy as np
import pytest

from fem.materials import DRAGON_SKIN_10_C10
from models.docking_calibration import PLANE_STRAIN_NU, _material, camera, physics_of
from models.sma import wire_forces

DESIGN = (5, 5, 5, 5, 5, 5, 5, 5)


def _physics(**values):
    return physics_of(values, "upper", DESIGN, (0.2, 0.3), 1.0)


def test_the_camera_effects_are_a_rotation_a_scale_and_an_offset_of_what_the_camera_sees():
    u = np.array([[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(camera({"camera_rotation.angle_deg": 90.0}, u), [[0.0, 1.0], [-2.0, 0.0]],
                               atol=1e-15)  # counter-clockwise
    np.testing.assert_allclose(camera({"camera_scale.s": 0.02}, u), 1.02 * u, rtol=1e-15)
    np.testing.assert_allclose(camera({"camera_offset.dx_mm": 0.1, "camera_offset.dy_mm": -0.2}, u),
                               u + [0.1, -0.2], rtol=1e-15)
    np.testing.assert_array_equal(camera({}, u), u)


def test_plane_strain_is_the_compressible_law_of_the_stated_poisson_ratio_and_the_same_shear_modulus():
    mat = _material(_physics(**{"plane_strain.on": 1.0}))
    mu = 2 * mat.c10
    bulk = 2.0 / mat.d1
    assert mat.plane == "strain" and mu == pytest.approx(2 * DRAGON_SKIN_10_C10, rel=1e-15)
    # nu = (3K - 2mu) / (2 (3K + mu)), the isotropic small-strain relation
    assert (3 * bulk - 2 * mu) / (2 * (3 * bulk + mu)) == pytest.approx(PLANE_STRAIN_NU, rel=1e-12)
    off = _material(_physics())
    assert off.plane == "stress" and off.d1 == 0.0 and 2 * off.c10 == pytest.approx(mu, rel=1e-15)


def test_stiffening_is_yeohs_c20_on_the_default_material():
    mat = _material(_physics(**{"stiffening.c20_mpa": 0.05}))
    assert type(mat).__name__ == "Yeoh" and mat.c20 == 0.05 and mat.c10 == DRAGON_SKIN_10_C10 and mat.d1 == 0.0


def test_a_positive_wire_imbalance_makes_the_lower_wire_the_stronger_by_the_gains_1_plus_and_minus_d():
    ph = _physics(**{"wire_imbalance.d": 0.1})
    assert ph.imbalance == 0.1
    # the model's wire gains (1 + d, 1 - d), equal wires: forces in the ratio 1.1 / 0.9 (test_sma's closed form)
    f = wire_forces(1.0, [25.0, 25.0], gains=(1 + ph.imbalance, 1 - ph.imbalance))
    assert f[0] / f[1] == pytest.approx(1.1 / 0.9, rel=1e-14)


def test_gravity_is_given_in_g_and_each_effect_sets_its_own_field_only():
    base = _physics()
    ph = _physics(**{"gravity.gx_g": 0.5, "gravity.gy_g": -1.0})
    assert ph.gravity == (0.5, -1.0)
    assert ph == _physics(**{"gravity.gx_g": 0.5, "gravity.gy_g": -1.0}) and ph != base
    from dataclasses import replace

    assert replace(ph, gravity=base.gravity) == base  # nothing else moved
