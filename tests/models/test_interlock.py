"""The lattice makes the male tab more compliant than the solid tab, by a factor the FEM gives."""

import pytest

from models.interlock import InterlockParams, tab_stiffness_scale
from models.lattice import Design, LatticeSpec
from models.mechanism import MechanismParams


@pytest.mark.parametrize("position", ["upper", "lower"])
def test_lattice_tab_is_softer_than_solid_by_a_factor_of_the_linear_regime(position):
    r = tab_stiffness_scale(Design.uniform(), position)
    assert r["lattice_mm"] > r["solid_mm"] > 0
    assert 0 < r["scale"] < 1
    # The factor is a ratio of linear compliances, as the MuJoCo tabs use it: half the load gives half of
    # each motion and the same factor (measured: 0.609 / 0.606 upper, 0.577 / 0.575 lower, 0.1 / 0.2 N).
    half = tab_stiffness_scale(Design.uniform(), position, InterlockParams(load=0.1))
    assert half["scale"] == pytest.approx(r["scale"], rel=0.01)
    assert half["lattice_mm"] == pytest.approx(r["lattice_mm"] / 2, rel=0.015)
    assert half["solid_mm"] == pytest.approx(r["solid_mm"] / 2, rel=0.015)


def test_thicker_beams_bring_the_tab_closer_to_solid_and_the_solid_reference_ignores_the_design():
    uniform = tab_stiffness_scale(Design.uniform(), "upper")
    thick = tab_stiffness_scale(Design.uniform(), "upper",
                                InterlockParams(mechanism=MechanismParams(lattice=LatticeSpec(t=1.3))))
    assert thick["lattice_mm"] < uniform["lattice_mm"] and thick["scale"] > uniform["scale"] + 0.03  # 0.662, 0.609
    other = tab_stiffness_scale(Design.parse("6,4,5:4,6,5,5,5"), "upper")
    assert other["solid_mm"] == uniform["solid_mm"] == thick["solid_mm"]  # the tab without voids: one body
