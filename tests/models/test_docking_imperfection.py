"""A wire out of its routing channel on one side: the paper's explanation of a reversed buckling.

The paper saw the top edge of its upper docking position buckle the other way on some specimens and traced
it to SMA wires that had left their channels. The model's upper position at 0.5 A has two crushed states
that differ in just that (docs/docking.md); a tilt of the upper wire, one anchor moved along the side,
should pick between them.
"""

import numpy as np
import pytest

from models.docking import DockingParams, simulate, summary
from models.lattice import Design
from models.mechanism import MechanismParams

pytestmark = pytest.mark.heavy(seconds=55)


def _markers(left: float, right: float) -> np.ndarray:
    """(6, 2) marker displacements of the uniform upper design at 0.5 A with the upper wire's anchors moved."""
    params = DockingParams(mechanism=MechanismParams(wire_offsets=((0.0, 0.0), (left, right))))
    sim = simulate(Design.uniform(), "upper", params)
    assert sim.result.converged
    return np.asarray(summary(sim)["marker_u_mm"])


def test_raising_one_anchor_of_the_upper_wire_picks_which_way_the_top_edge_buckles():
    """Default model, 0.8 mm. Measured 2026-12-18: with the upper wire's left anchor 0.3 mm up, the top
    markers move 3.37 / -3.09 mm in x (the state a mesh graded at the corners reaches with level wires);
    with its right anchor 0.3 mm up, 2.03 / -4.84 mm (the state the level wires reach on this mesh, 2.05 /
    -4.8). Each of the two picks its state on the uniform 0.4 mm and the graded 0.8 mm meshes as well, and
    the left anchor's on the uniform 0.2 mm mesh too, where the level wires' states differ; a tenth of a
    millimetre does not (docs/docking.md).
    """
    raised_left, raised_right = _markers(0.3, 0.0), _markers(0.0, 0.3)
    shift = raised_left[:, 0] - raised_right[:, 0]  # markers: the left side's three from the bottom, then the right's
    # The two states differ by a sway of the tab's top towards +x: both top markers 1.34 / 1.75 mm, the
    # middle row 0.57 / 0.95, the bottom row (below both wires) 0.10 / 0.30 mm.
    assert shift[2] > 1.0 and shift[5] > 1.0
    assert max(shift[0], shift[3]) < 0.5 * min(shift[2], shift[5])
