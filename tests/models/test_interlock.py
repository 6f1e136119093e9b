"""The lattice makes the male tab more compliant than the solid tab, by a factor the FEM gives."""

import pytest

from models.interlock import tab_stiffness_scale
from models.lattice import Design


@pytest.mark.parametrize("position", ["upper", "lower"])
def test_lattice_tab_is_softer_than_solid(position):
    r = tab_stiffness_scale(Design.uniform(), position)
    assert r["lattice_mm"] > r["solid_mm"] > 0
    assert 0 < r["scale"] < 1
