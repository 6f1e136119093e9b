"""Mesh convergence of the docking objective (issue 4): default resolution against half the element size.

The issue's 2 % on the objective holds frictionless and short of the lower position's cascade; with the
paper's friction at 0.5 A it does not, and the last test records that as a strict expected failure.

Apart from the other docking tests so that the test runner can give these minutes of FEM a worker of
their own.
"""

import functools
from dataclasses import replace

import pytest

from models.docking import DockingParams, current_spread, marker_spread, simulate, summary
from models.lattice import Design

pytestmark = pytest.mark.heavy(seconds=470)

# Half the paper's mean marker error of its model against its specimen (0.2949 mm): a mesh error at the
# markers below it leaves a comparison with measured markers to the model, not to the mesh.
MARKER_TOLERANCE = 0.5 * 0.2949  # mm


@functools.cache
def _default_and_halved(position, params):
    """The uniform design solved at `params` and at half its element size, both converged, the refinement real."""
    default = _solved(position, params)
    fine = simulate(Design.uniform(), position, replace(params, mesh_size=params.mesh_size / 2))
    assert default.result.converged and fine.result.converged
    assert 2 * fine.mesh.n_nodes > 2.5 * 2 * default.mesh.n_nodes  # the refinement is real
    return default, fine


@functools.cache
def _solved(position, params):
    return simulate(Design.uniform(), position, params)


def test_upper_markers_move_less_than_half_the_papers_error_when_the_element_size_is_halved():
    """Issue 4's convergence check at the default resolution (quadratic triangles, 0.8 mm, contact through
    the mid nodes, the paper's self-contact friction 1.0, its slip carried from step to step: revision 5),
    measured 2026-12-21 on the uniform upper design at 0.5 A: at the markers the two meshes are 0.055 mm
    apart on average (revision 4, slip per load step: 0.065). The objective does not meet the issue's 2 %:
    12.011 / 12.456 mm^2 at 0.8 / 0.4 mm (3.7 %; revision 4 12.031 / 12.321, 2.4 %, and on 2026-12-20,
    with other last bits, 12.005 / 12.200 / 12.321 at 0.8 / 0.6 / 0.4 mm, 2.6 %), nor, in revision 4, with
    more load steps (2.4 % at 40; at 20, 11.980 / 12.007 / 12.762 at 0.8 / 0.4 / 0.2 mm).
    Meshes that resolve the lattice's re-entrant corners better land in another state, 1-1.3 mm away at
    the markers (measured with revision 3's friction): 17.12 at 0.3 mm, 16.19 at 0.8 mm graded to a
    quarter of it at the corners and the wires' patch ends (docs/docking.md). Both states are equilibria
    of every mesh (each persists when mapped onto the other meshes); the path through the snap picks one.
    With contact on the corner chords the objective met the 2 % (13.89 / 14.12) while bent beams sank up
    to 0.34 mm into each other.
    """
    default, fine = _default_and_halved("upper", DockingParams())
    assert marker_spread([default, fine]) < MARKER_TOLERANCE, marker_spread([default, fine])


def test_without_friction_the_upper_objective_changes_less_than_2_percent_when_the_element_size_is_halved():
    """On the default mesh and its half, what keeps the upper position's objective at 0.5 A from the
    issue's 2 % comes with friction. Frictionless, both ramps land in the same crushed state: 12.61 / 12.66
    mm^2 at 0.8 / 0.4 mm (0.4 %), 0.028 mm apart at the markers (0.055 with friction), and the 0.8 mm
    state mapped onto the 0.4 mm mesh finds the equilibrium 12.68 there. With the paper's friction 1.0
    (revision 3) the 0.4 mm mesh holds both 12.32 (its own ramp) and 12.65 (the 0.8 mm state mapped):
    where contacts stick depends on how they were reached. Friction does not make the second crushed
    state: frictionless, a mesh graded to a quarter at 0.4 mm lands in it (16.07). The lower position does
    not converge without friction either (7.8 %; docs/docking.md).
    """
    default, fine = _default_and_halved("upper", replace(DockingParams(), friction=0.0))
    assert abs(default.objective - fine.objective) < 0.02 * fine.objective, (default.objective, fine.objective)
    assert marker_spread([default, fine]) < 0.05, marker_spread([default, fine])


def test_lower_markers_move_less_than_half_the_papers_error_past_its_cascade():
    """The lower position at the default 0.5 A, where its lattice collapses cell on cell: 0.094 mm apart at
    the markers on average (revision 4: 0.058; with contact on the corner chords 0.22-0.26 mm). The
    objective: 16.749 / 17.288 mm^2 at 0.8 / 0.4 mm (3.2 %; revision 4 16.767 / 16.279, 2.9 %, and with
    other last bits 16.81 / 17.30 / 15.76 at 0.8 / 0.6 / 0.4 mm, 6.2 %, and 16.715 / 17.834, 6.7 %); see
    the last test for why one solve is not the number to compare.
    """
    default, fine = _default_and_halved("lower", DockingParams())
    assert summary(default)["snap_throughs"] >= 1 and summary(fine)["snap_throughs"] >= 1
    assert marker_spread([default, fine]) < MARKER_TOLERANCE, marker_spread([default, fine])


def test_lower_objective_changes_less_than_2_percent_through_its_first_snap():
    """The lower position at 0.4 A, past its first snap-through: 9.603 / 9.577 mm^2 at 0.8 / 0.4 mm (0.27 %;
    revision 4 9.559 / 9.547, 0.12 %), 0.030 mm apart at the markers (docs/docking.md).
    """
    default, fine = _default_and_halved("lower", replace(DockingParams(), current=0.4))
    # past a snap-through (Newton could not take a load step, continuation did), and the JSON says so
    assert summary(default)["snap_throughs"] >= 1 and summary(fine)["snap_throughs"] >= 1
    assert abs(default.objective - fine.objective) < 0.02 * fine.objective, (default.objective, fine.objective)
    assert marker_spread([default, fine]) < MARKER_TOLERANCE, marker_spread([default, fine])


def test_past_the_lower_cascade_a_millionth_of_the_current_moves_the_objective_a_thousand_times_more():
    """Why a pair of solves cannot make the 2 % check of the lower position at the default 0.5 A.

    At 0.3 A (no snap) a change of a millionth in the current moves the objective by about a millionth (the
    simulate CLI test), and so it does for the upper position at 0.5 A (5e-6). Past the lower's cascade
    it flips one of the solver's discrete choices (whether Newton or the continuation takes a load step
    of the collapse), and the collapse lands elsewhere in its crushed state. How far is itself a draw:
    the uniform lower design at 0.5 x (1 - 1e-6 / 1 / 1 + 1e-6) A on one 0.8 mm mesh gave 16.50 / 16.81 /
    16.82 mm^2 (1.9 %) and 16.717 / 16.715 / 16.605 (0.67 %) with the element gradients of OpenBLAS'
    Haswell and SkylakeX kernels, 16.741 / 16.715 / 16.822 (0.64 %) with them in closed form, and
    16.580 / 16.767 / 16.810 (1.4 %, markers 0.018 mm) with the geometry's arithmetic the same on every
    CPU too, and 16.561 / 16.749 / 16.778 (1.3 %, 0.019 mm) with revision 5's friction (docs/docking.md).
    Asserted: more than a thousand times the smooth branch's response, which is what makes single solves
    unfit for a 2 % comparison.
    """
    spread = current_spread(Design.uniform(), "lower", DockingParams(), changes=(-1e-6, 0.0, 1e-6),
                            solved=_solved("lower", DockingParams()))
    assert spread["relative_spread"] > 1e-3, spread
    # Eq. 4 sums squared residuals of 1-2 mm: 1.9 % of it were 0.04 mm at the markers (a mean over the
    # six) and 0.64 % 0.019 mm, against 1e-6 mm at 0.3 A; at most a seventh of the paper's model error
    assert 0.01 < spread["marker_spread_mm"] < 0.1, spread
    assert spread["states"] == [[0, 1, 2]]  # one state at the paper's resolution (models.docking.states)


@pytest.mark.xfail(strict=True, reason="issue 4's 2 % does not hold at 0.5 A with the paper's friction: "
                   "12.011 / 12.456 mm^2 upper (3.7 %), 16.749 / 17.288 lower (3.2 %); docs/docking.md")
@pytest.mark.parametrize("position", ["upper", "lower"])
def test_issue_4s_objective_changes_less_than_2_percent_at_its_current_when_the_element_size_is_halved(position):
    """Issue 4's own check, at the default model and current, kept as the known failure it is: the solves
    are the marker tests' above (cached), and if a change makes this pass, strict xfail says so, and the
    docs and the issue's note have to change with it."""
    default, fine = _default_and_halved(position, DockingParams())
    assert abs(default.objective - fine.objective) < 0.02 * fine.objective, (default.objective, fine.objective)
