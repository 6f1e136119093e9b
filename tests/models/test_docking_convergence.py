"""Mesh convergence of the docking objective (issue 4): default resolution against half the element size.

Apart from the other docking tests so that the test runner can give these minutes of FEM a worker of
their own.
"""

from dataclasses import replace

import pytest

from models.docking import DockingParams, current_spread, marker_spread, simulate, summary
from models.lattice import Design

pytestmark = pytest.mark.heavy

# Half the paper's mean marker error of its model against its specimen (0.2949 mm): a mesh error at the
# markers below it leaves a comparison with measured markers to the model, not to the mesh.
MARKER_TOLERANCE = 0.5 * 0.2949  # mm


def _default_and_halved(position, params):
    """The uniform design solved at `params` and at half its element size, both converged, the refinement real."""
    default = simulate(Design.uniform(), position, params)
    fine = simulate(Design.uniform(), position, replace(params, mesh_size=params.mesh_size / 2))
    assert default.result.converged and fine.result.converged
    assert 2 * fine.mesh.n_nodes > 2.5 * 2 * default.mesh.n_nodes  # the refinement is real
    return default, fine


def test_upper_objective_changes_less_than_2_percent_when_the_element_size_is_halved():
    """Issue 4's convergence check at the default resolution (quadratic triangles, 0.8 mm, the paper's
    self-contact friction 1.0): the uniform upper design gives 13.89 mm^2 at 0.8 mm and 14.12 at 0.4 (1.6 %);
    frictionless it gave 14.35 / 14.13 (1.5 %), smooth in the element size (14.37 / 14.37 / 14.36 at 0.78 /
    0.80 / 0.82 mm). Linear triangles met it nowhere affordable: their markers moved 10 % between 0.3 and
    0.2 mm. The lower position at the same 0.5 A does not meet it: see the next test and docs/docking.md.
    """
    default, fine = _default_and_halved("upper", DockingParams())
    assert abs(default.objective - fine.objective) < 0.02 * fine.objective, (default.objective, fine.objective)
    # At the markers the two meshes are 0.12 mm apart on average (0.17 at most)
    assert marker_spread([default, fine]) < MARKER_TOLERANCE


def test_lower_objective_changes_less_than_2_percent_through_its_first_snap():
    """The lower position at 0.4 A, past its first snap-through: 8.85 / 8.94 mm^2 at 0.8 / 0.4 mm (1.0 %).

    At the default 0.5 A its lattice collapses cell on cell and each mesh lands in its own crushed state
    (19.43 / 21.47 at 0.8 / 0.4 mm, 20.21 at 0.78 and 0.82): neither other continuations, displacement
    control nor resolved dynamics make that state unique. Tables and experiments: docs/docking.md.
    """
    default, fine = _default_and_halved("lower", replace(DockingParams(), current=0.4))
    # past a snap-through (Newton could not take a load step, continuation did), and the JSON says so
    assert summary(default)["snap_throughs"] >= 1 and summary(fine)["snap_throughs"] >= 1
    assert abs(default.objective - fine.objective) < 0.02 * fine.objective, (default.objective, fine.objective)
    assert marker_spread([default, fine]) < MARKER_TOLERANCE, marker_spread([default, fine])


def test_past_the_lower_cascade_a_millionth_of_the_current_moves_the_objective_by_percents():
    """Why the 2 % check cannot be made of the lower position at the default 0.5 A.

    The uniform lower design gives 20.06 / 19.43 / 19.44 mm^2 at 0.5 x (1 - 1e-6 / 1 / 1 + 1e-6) A on one
    0.8 mm mesh (3.2 %), and over relative changes from 1e-7 to 1e-3 two clusters, 19.43-19.46 and
    20.01-20.22 (docs/docking.md): the change flips whether Newton or the continuation takes a load step
    of the collapse, and it lands in another crushed state. At 0.3 A (no snap) the same change moves the
    objective by about a millionth (the simulate CLI test). A discretisation error below 2 % cannot be
    told from that scatter by a pair of solves, whatever the mesh; means of a hundred solves tell it
    (0.8 mm is 3.8 % below 0.4 mm there, docs/docking.md), at about 2 hours of CPU, not a test.
    """
    spread = current_spread(Design.uniform(), "lower", DockingParams(), changes=(-1e-6, 0.0, 1e-6))
    assert spread["relative_spread"] > 0.02, spread
    # Eq. 4 sums squared residuals of 1-2 mm: its 3 % are 0.055 mm at the markers (a mean over the six),
    # against 1e-6 mm at 0.3 A, and a fifth of the paper's model-against-specimen error
    assert 0.01 < spread["marker_spread_mm"] < 0.1, spread
    assert spread["states"] == [[0, 1, 2]]  # one state at the paper's resolution (models.docking.states)
