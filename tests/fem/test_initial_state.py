"""Starting a solve from a given state (`solve(initial=...)`) and mapping a state between meshes (`transfer`).

A structure with several equilibria at one load keeps the one it starts next to; a structure with one
reaches it from a state of another mesh; a state that overlaps a contact on the new mesh is resolved.
"""

import numpy as np
import pytest
from wall_potential import Wall  # tests/fem/wall_potential.py

from fem import (Displacement, ElasticModel, Fixed, LoadError, NeoHookean, NodalForce, SolverOptions, interpolate,
                 rectangle_mesh, solve, transfer)

LENGTH, HEIGHT = 20.0, 1.0


def _clamped_strip(compression=1.0, push=1e-5):
    """A 20 x 1 mm strip, clamped at both ends, shortened by `compression` mm (5 %, about six times its
    buckling strain), with a small upward force at the middle of its top that picks the ramp's branch."""
    mesh = rectangle_mesh(LENGTH, HEIGHT, 40, 2).quadratic()
    p = mesh.points
    left, right = np.flatnonzero(p[:, 0] < 1e-9), np.flatnonzero(p[:, 0] > LENGTH - 1e-9)
    top_middle = np.flatnonzero(np.isclose(p[:, 0], LENGTH / 2) & np.isclose(p[:, 1], HEIGHT))
    loads = [Fixed(left), Displacement(right, (-compression, 0.0)), NodalForce(top_middle, (0.0, push))]
    return mesh, ElasticModel(mesh, NeoHookean(), thickness=1.0), loads


def _middle_deflection(mesh, u):
    return float(u[np.isclose(mesh.points[:, 0], LENGTH / 2), 1].mean())


def test_a_mirrored_buckled_state_stays_on_its_own_branch():
    mesh, model, loads = _clamped_strip()
    up = solve(model, loads, options=SolverOptions(steps=10))
    assert up.converged, up.reason
    w_up = _middle_deflection(mesh, up.displacement)
    assert w_up > 1.0, "the ramp buckles the strip upward, toward the small force"
    # The same state mirrored about the strip's mid-line: the other buckled equilibrium, to within the
    # force (which now pushes against it) and the mesh (whose diagonals do not mirror).
    mirrored = np.column_stack([mesh.points[:, 0], HEIGHT - mesh.points[:, 1]])
    u_down = interpolate(mesh, up.displacement, mirrored, 1e-9) * np.array([1.0, -1.0])
    down = solve(model, loads, options=SolverOptions(steps=10), initial=(1.0, u_down))
    assert down.converged, down.reason
    assert np.array_equal(down.times, [1.0, 1.0]), "the given state, then its equilibrium, both at full load"
    np.testing.assert_array_equal(down.displacements[0], u_down)
    w_down = _middle_deflection(mesh, down.displacement)
    assert w_down < 0, "started next to the downward equilibrium, the solve keeps it"
    assert -w_down == pytest.approx(w_up, rel=0.01)
    assert down.newton_iterations > 0 and len(down.iterations) == 1


def _cantilever(nx, ny):
    mesh = rectangle_mesh(LENGTH, 2.0, nx, ny).quadratic()
    p = mesh.points
    tip = np.flatnonzero(p[:, 0] > LENGTH - 1e-9)
    loads = [Fixed(np.flatnonzero(p[:, 0] < 1e-9)), NodalForce(tip, (0.0, -0.01 / len(tip)))]
    return mesh, ElasticModel(mesh, NeoHookean(), thickness=1.0), loads


def test_a_state_mapped_from_a_coarser_mesh_reaches_the_fine_mesh_equilibrium():
    coarse_mesh, coarse_model, coarse_loads = _cantilever(10, 1)
    fine_mesh, fine_model, fine_loads = _cantilever(20, 2)
    coarse = solve(coarse_model, coarse_loads, options=SolverOptions(steps=10))
    fine = solve(fine_model, fine_loads, options=SolverOptions(steps=10))
    assert coarse.converged and fine.converged
    tip = np.flatnonzero(np.isclose(fine_mesh.points[:, 0], LENGTH))
    assert -fine.displacement[tip, 1].mean() > 10.0, "a large deflection, over half the length"
    # From the coarse mesh's state at full load, and from its state half way up the ramp.
    for k in (-1, 5):
        t0 = float(coarse.times[k])
        u0 = transfer(coarse_mesh, coarse.displacements[k], fine_mesh.points, 1e-9)
        mapped = solve(fine_model, fine_loads, options=SolverOptions(steps=5), initial=(t0, u0))
        assert mapped.converged, mapped.reason
        assert mapped.times[0] == t0 and mapped.times[-1] == 1.0
        np.testing.assert_allclose(mapped.displacement, fine.displacement, atol=1e-6 * np.abs(fine.displacement).max())


def test_transfer_is_exact_for_affine_fields_and_puts_boundary_nodes_on_the_source_chords():
    coarse = rectangle_mesh(4.0, 2.0, 4, 2).quadratic()
    fine = rectangle_mesh(4.0, 2.0, 8, 4).quadratic()
    affine = coarse.points @ np.array([[0.3, -0.1], [0.2, 0.5]]) + np.array([1.0, -2.0])
    np.testing.assert_allclose(transfer(coarse, affine, fine.points, 1e-9),
                               fine.points @ np.array([[0.3, -0.1], [0.2, 0.5]]) + np.array([1.0, -2.0]), atol=1e-12)
    # A bending field, quadratic in x: the mid-side nodes bulge off the chords between the corners.
    bend = np.column_stack([np.zeros(coarse.n_nodes), 0.2 * coarse.points[:, 0] ** 2])
    x_coarse = coarse.points + bend
    x_fine = fine.points + transfer(coarse, bend, fine.points, 1e-9)
    chords = x_coarse[coarse.boundary_sides]  # (k, 2 ends, 2)
    for x in x_fine[fine.nodes("boundary")]:
        a, b = chords[:, 0], chords[:, 1]
        s = np.clip(np.einsum("kd,kd->k", x - a, b - a) / np.einsum("kd,kd->k", b - a, b - a), 0, 1)
        assert np.linalg.norm(a + s[:, None] * (b - a) - x, axis=1).min() < 1e-12
    # interpolate follows the quadratic field instead, off the chords.
    x_p2 = fine.points + interpolate(coarse, bend, fine.points, 1e-9)
    assert np.abs(x_p2 - x_fine).max() > 1e-3


def test_a_start_state_that_overlaps_a_contact_is_resolved_to_the_equilibrium_next_to_it():
    mesh, model, loads = _cantilever(10, 1)
    free = solve(model, loads, options=SolverOptions(steps=10)).displacement
    # A wall 1 mm above the lowest point the free cantilever bends to: its state is 1 mm inside it.
    level = (mesh.points[:, 1] + free[:, 1]).min() + 1.0
    ramp = solve(model, loads, potentials=[Wall(level, dhat=0.1, kappa=0.05)], options=SolverOptions(steps=10))
    assert ramp.converged, ramp.reason
    assert (ramp.positions[:, 1] - level).min() < 0.1, "the beam rests on the wall"
    assert not np.isfinite(Wall(level, dhat=0.1, kappa=0.05).energy(mesh.points + free))
    mapped = solve(model, loads, potentials=[Wall(level, dhat=0.1, kappa=0.05)], initial=(1.0, free))
    assert mapped.converged, mapped.reason
    assert (mapped.positions[:, 1] > level).all()
    np.testing.assert_allclose(mapped.displacement, ramp.displacement, atol=1e-6 * np.abs(ramp.displacement).max())


@pytest.mark.parametrize("initial, match", [
    ((1.5, None), r"initial state: t = 1.5; valid: \[0, 1\]"),
    ((1.0, np.zeros((3, 2))), r"initial state: displacement of shape \(3, 2\); valid: finite, \(\d+, 2\)"),
    ((1.0, np.full((405, 2), np.nan)), r"initial state: displacement of shape \(405, 2\); valid: finite"),
])
def test_a_bad_initial_state_names_itself_its_value_and_the_valid_range(initial, match):
    mesh, model, loads = _clamped_strip()
    assert mesh.n_nodes == 405
    with pytest.raises(LoadError, match=match):
        solve(model, loads, initial=initial)
