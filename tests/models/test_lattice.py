"""The re-entrant honeycomb array: constraints of Eq. 5, one valid region, beam widths, locality."""

import numpy as np
import pytest
from shapely.geometry import box

from models.errors import ParameterError
from models.lattice import (Design, DesignError, LatticeSpec, cell_holes, centrelines, check_design,
                            lattice_region, row_edges)

SPEC = LatticeSpec()


def test_uniform_design_is_accepted_and_is_five_mm_everywhere():
    d = Design.uniform()
    assert d.vector.tolist() == [5.0] * 8
    check_design(d)
    assert str(d) == "5,5,5:5,5,5,5,5" and Design.parse(str(d)) == d


@pytest.mark.parametrize("text, constraint, values", [
    ("5,5,6:5,5,5,5,5", "sum of heights", "= 16 mm"),
    ("5,5,5:5,5,5,5,6", "sum of widths", "= 26 mm"),
    ("3,6,6:5,5,5,5,5", "bounds of heights", "h1 = 3 mm is outside [3.5, 8]"),
    ("5,5,5:3,5.5,5.5,5.5,5.5", "bounds of widths", "w1 = 3 mm is outside [3.5, 11]"),
    ("5,5:5,5,5,5,5", "shape", "2 heights"),
])
def test_violations_name_the_constraint_and_values(text, constraint, values):
    with pytest.raises(DesignError) as err:
        check_design(Design.parse(text))
    assert err.value.constraint == constraint
    assert values in str(err.value)


def test_beams_that_would_overlap_are_rejected():
    thick = LatticeSpec(t=1.8)
    with pytest.raises(DesignError) as err:
        check_design(Design.parse("8,3.5,3.5:3.5,3.5,3.5,3.5,11"), thick)
    assert err.value.constraint == "overlapping beams" and "cell (row 1, column 1)" in str(err.value)


def test_every_design_inside_the_eq5_bounds_is_buildable():
    """The re-entrant depth is bounded by the cell width, so the extreme vertices of Eq. 5 all build."""
    for text in ("8,3.5,3.5:3.5,3.5,3.5,3.5,11", "3.5,3.5,8:11,3.5,3.5,3.5,3.5", "3.5,8,3.5:3.5,3.5,11,3.5,3.5"):
        check_design(Design.parse(text))
        assert lattice_region(Design.parse(text)).geom_type == "Polygon"


def test_lattice_is_one_valid_region_with_a_void_per_cell_and_gap():
    region = lattice_region(Design.uniform())
    assert region.geom_type == "Polygon" and region.is_valid
    # 15 bow-tie cells + 4 x 3 diamonds between columns are closed voids; 2 x 3 edge wedges are open.
    assert len(region.interiors) == 15 + 12
    assert len(cell_holes(Design.uniform())) == 15 + 12 + 6
    assert region.area + sum(h.area for h in cell_holes(Design.uniform())) == pytest.approx(SPEC.L * SPEC.H)


@pytest.mark.parametrize("text", ["5,5,5:5,5,5,5,5", "4,5,6:4.5,6,5,5,4.5", "6,5,4:9,4,4,4,4"])
def test_every_beam_is_at_least_t_wide(text):
    """Every centre-line point has material within t/2 all round, except where the box clips it."""
    d = Design.parse(text)
    region = lattice_region(d)
    eroded = region.buffer(-SPEC.t / 2 * (1 - 1e-3))
    inner = box(0, 0, SPEC.L, SPEC.H).buffer(-SPEC.t / 2)
    for line in centrelines(d).geoms:
        probe = line.intersection(inner)
        for s in np.linspace(0, 1, 40):
            p = probe.interpolate(s, normalized=True) if not probe.is_empty else None
            if p is not None:
                assert eroded.buffer(1e-6).contains(p)


def test_changing_one_width_moves_only_its_columns():
    a = Design.parse("5,5,5:5,5,5,5,5")
    b = Design.parse("5,5,5:6,4,5,5,5")  # column 1 wider, column 2 narrower
    diff = lattice_region(a).symmetric_difference(lattice_region(b))
    x0, _, x1, _ = diff.bounds
    # columns 3-5 (x > 10) untouched beyond the beam junction at x = 10 (a mitred corner, within 1.5 t)
    assert x0 >= 0.0 - 1e-9 and x1 <= 10.0 + 1.5 * SPEC.t
    assert diff.area > 1.0


def test_changing_one_height_moves_only_its_rows():
    a = Design.parse("5,5,5:5,5,5,5,5")
    b = Design.parse("5,5.5,4.5:5,5,5,5,5")  # rows 2 and 3 change, row 1 (y < 5) does not
    diff = lattice_region(a).symmetric_difference(lattice_region(b))
    assert diff.bounds[1] >= 5.0 - SPEC.t / 2 - 1e-9
    assert diff.area > 1.0
    np.testing.assert_allclose(row_edges(b), [0, 5, 10.5, 15])


def test_bounds_no_design_can_meet_are_refused():
    # Three heights of at least 6 mm cannot sum to 15 mm: no design would pass Eq. 5.
    with pytest.raises(ParameterError, match=r"h_bounds = \(6, 8\) is invalid; valid range: bounds that 3 variables"):
        LatticeSpec(h_bounds=(6, 8))
    with pytest.raises(ParameterError, match="w_bounds"):
        LatticeSpec(w_bounds=(3.5, 4.5))  # five widths of at most 4.5 mm fall short of 25 mm
    # A bound equal to total / size up to a rounding is the pinned group, not a refusal:
    # 5 x 4.78 = 23.900000000000002 > 23.9 in floating point.
    spec = LatticeSpec(L=23.9, w_bounds=(4.78, 11.0))
    check_design(Design((5.0, 5.0, 5.0), (4.78,) * 5), spec)
    with pytest.raises(ParameterError, match="w_bounds"):
        LatticeSpec(L=23.9, w_bounds=(4.7801, 11.0))
