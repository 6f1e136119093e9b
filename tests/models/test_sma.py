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
    f = wire_forces(1.0, [20.0, 35.0], SMAParams(lead_resistance=2.0))
    assert f[1] > f[0]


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
