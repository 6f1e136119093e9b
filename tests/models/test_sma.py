"""SMA force model: the paper's linear law, the current divider, the thermal lag."""

import numpy as np
import pytest

from models.errors import ParameterError
from models.sma import SMAParams, thermal_step, wire_currents, wire_forces


def test_single_wire_follows_the_linear_law():
    assert wire_forces(0.5, [30.0])[0] == pytest.approx(0.18 * 0.5 * 30.0)


def test_parallel_wires_without_leads_pull_equally_and_share_the_current_inversely_to_length():
    lengths = np.array([20.0, 35.0])
    i = wire_currents(1.0, lengths)
    assert i.sum() == pytest.approx(1.0)
    assert i[0] / i[1] == pytest.approx(35.0 / 20.0)
    f = wire_forces(1.0, lengths)
    assert f[0] == pytest.approx(f[1])
    # k I / sum(1/L): the closed form of the equal force
    assert f[0] == pytest.approx(0.18 * 1.0 / (1 / 20 + 1 / 35))


def test_lead_resistance_makes_the_longer_wire_pull_harder():
    # Branch k conducts 1 / (r L_k + R_lead) of the total 1 / (r L_j + R_lead) summed: Ohm's law in parallel.
    r, lead, lengths = 0.05, 2.0, np.array([20.0, 35.0])
    f = wire_forces(1.0, lengths, SMAParams(resistance_per_length=r, lead_resistance=lead))
    g = 1 / (r * lengths + lead)
    np.testing.assert_allclose(f, 0.18 * 1.0 * g / g.sum() * lengths, rtol=1e-14)
    assert f[1] > f[0]


def test_a_gain_scales_its_wires_conductance_so_the_stronger_wire_takes_more_current():
    # gains (1.2, 0.8) on equal wires: currents I g_k / sum(g), so F = k I L g_k / sum(g) = (1.62, 1.08) N
    f = wire_forces(0.5, [30.0, 30.0], gains=(1.2, 0.8))
    np.testing.assert_allclose(f, 0.18 * 0.5 * 30.0 * np.array([1.2, 0.8]) / 2.0, rtol=1e-14)
    # with unequal lengths the gain multiplies the branch's conductance 1 / (r L_k)
    lengths, gains = np.array([20.0, 35.0]), np.array([1.1, 0.7])
    g = gains / (0.05 * lengths)
    np.testing.assert_allclose(wire_currents(1.0, lengths, gains=gains), g / g.sum(), rtol=1e-14)


def test_thermal_lag_is_the_exact_first_order_response():
    p = SMAParams(tau_heat=0.5, tau_cool=2.0)
    a = thermal_step(np.zeros(1), np.ones(1), 0.5, p)
    assert a[0] == pytest.approx(1 - np.exp(-1))
    # two half steps equal one full step (exactness, not Euler)
    half = thermal_step(thermal_step(np.zeros(1), np.ones(1), 0.25, p), np.ones(1), 0.25, p)
    assert half[0] == pytest.approx(a[0])
    cooled = thermal_step(np.ones(1), np.zeros(1), 2.0, p)
    assert cooled[0] == pytest.approx(np.exp(-1))


def test_bad_input_names_the_parameter():
    with pytest.raises(ParameterError, match="wire lengths"):
        wire_forces(1.0, [10.0, -1.0])
    with pytest.raises(ParameterError, match="current = -0.1"):
        wire_forces(-0.1, [10.0])
    with pytest.raises(ParameterError, match="k = 0"):
        SMAParams(k=0.0)
    with pytest.raises(ParameterError, match="wire lengths"):
        wire_forces(1.0, [10.0, float("nan")])
    with pytest.raises(ParameterError, match=r"gains = \[1.0, -1.0\] is invalid; valid range: one or 2"):
        wire_currents(1.0, [10.0, 20.0], gains=(1.0, -1.0))  # had given currents 3 and -2 A
    with pytest.raises(ParameterError, match="gains"):
        wire_currents(1.0, [10.0, 20.0], gains=(1.0, 1.0, 1.0))
