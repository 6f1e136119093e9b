"""Closed forms: homogeneous large stretches of incompressible Neo-Hookean, Mooney-Rivlin and Yeoh, a plate under
its own weight."""

import numpy as np
import pytest

from fem import (BodyForce, Displacement, EdgeTraction, ElasticModel, Fixed, MooneyRivlin, NeoHookean, SolverOptions,
                 Yeoh, rectangle_mesh, solve)

LENGTH, HEIGHT, THICKNESS = 10.0, 4.0, 2.0
OPTIONS = SolverOptions(steps=4, rtol=1e-10)
EXACT = 1e-8  # every case but the last is homogeneous, which linear triangles hold: what is left is the solver's rtol


def _strip():
    mesh = rectangle_mesh(LENGTH, HEIGHT, 10, 4)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, LENGTH))
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, HEIGHT))
    return mesh, left, right, bottom, top


def _nominal_stress_x(res, nodes, area):
    return res.reactions[-1][nodes, 0].sum() / area


@pytest.mark.parametrize("stretch", [1.5, 2.0, 3.0])
def test_uniaxial_tension_incompressible_plane_stress(stretch):
    mesh, left, right, bottom, _ = _strip()
    mat = NeoHookean()
    loads = [Fixed(left, (0,)), Fixed(bottom[:1], (1,)), Displacement(right, ((stretch - 1) * LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    mu = 2 * mat.c10
    p = _nominal_stress_x(res, right, HEIGHT * THICKNESS)
    assert p == pytest.approx(mu * (stretch - stretch**-2), rel=EXACT)
    # free lateral contraction of an incompressible sheet: lambda2 = lambda^-1/2
    width = np.ptp(mesh.points[:, 1] + res.displacement[:, 1])
    assert width / HEIGHT == pytest.approx(stretch**-0.5, rel=EXACT)


def test_dragon_skin_reference_value():
    # TECH_NOTES: 0.2723 MPa at stretch 2 for C10 = 0.0778 MPa.
    mesh, left, right, bottom, _ = _strip()
    loads = [Fixed(left, (0,)), Fixed(bottom[:1], (1,)), Displacement(right, (LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, NeoHookean(), THICKNESS), loads, options=OPTIONS)
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(0.2723, rel=5e-4)


@pytest.mark.parametrize("stretch", [1.5, 2.5])
def test_plane_strain_tension(stretch):
    # Pure shear of an incompressible sheet (lateral stretch held at 1) is plane-strain tension.
    mesh, left, right, bottom, top = _strip()
    mat = NeoHookean()
    mu = 2 * mat.c10
    loads = [Fixed(left, (0,)), Fixed(np.union1d(bottom, top), (1,)),
             Displacement(right, ((stretch - 1) * LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(mu * (stretch - stretch**-3), rel=EXACT)
    # The same through the compressible plane-strain law, nearly incompressible (K = 5000 mu), laterally free.
    near = NeoHookean(c10=mat.c10, d1=2.0 / (5000 * mu), plane="strain")
    loads = [Fixed(left, (0,)), Fixed(bottom[:1], (1,)), Displacement(right, ((stretch - 1) * LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, near, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    # it differs from the limit by O(mu / K) = O(2e-4)
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(mu * (stretch - stretch**-3), rel=1e-3)


@pytest.mark.parametrize("stretch", [1.3, 2.0])
def test_equibiaxial_tension(stretch):
    mesh, left, right, bottom, top = _strip()
    mat = NeoHookean()
    mu = 2 * mat.c10
    d = stretch - 1
    loads = [Fixed(left, (0,)), Fixed(bottom, (1,)), Displacement(right, (d * LENGTH, 0.0), (0,)),
             Displacement(top, (0.0, d * HEIGHT), (1,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(mu * (stretch - stretch**-5), rel=EXACT)


def test_mooney_rivlin_uniaxial():
    # P = 2 (l - l^-2) (C10 + C01 / l) for the incompressible Mooney-Rivlin solid.
    mesh, left, right, bottom, _ = _strip()
    mat = MooneyRivlin(c10=0.05, c01=0.02)
    stretch = 2.0
    loads = [Fixed(left, (0,)), Fixed(bottom[:1], (1,)), Displacement(right, ((stretch - 1) * LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    exact = 2 * (stretch - stretch**-2) * (mat.c10 + mat.c01 / stretch)
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(exact, rel=EXACT)


@pytest.mark.parametrize("stretch", [1.5, 2.0, 3.0])
def test_yeoh_uniaxial(stretch):
    # P = 2 (l - l^-2) (C10 + 2 C20 (I1 - 3) + 3 C30 (I1 - 3)^2), I1 = l^2 + 2 / l, incompressible; a
    # negative C20, as fits of silicones give, and C30 > 0 (the calibration's stiffening effect is a C20).
    mesh, left, right, bottom, _ = _strip()
    mat = Yeoh(c10=0.0778, c20=-0.004, c30=0.001)
    loads = [Fixed(left, (0,)), Fixed(bottom[:1], (1,)), Displacement(right, ((stretch - 1) * LENGTH, 0.0), (0,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    i1 = stretch**2 + 2 / stretch
    exact = 2 * (stretch - stretch**-2) * (mat.c10 + 2 * mat.c20 * (i1 - 3) + 3 * mat.c30 * (i1 - 3) ** 2)
    assert _nominal_stress_x(res, right, HEIGHT * THICKNESS) == pytest.approx(exact, rel=EXACT)


@pytest.mark.parametrize("shear", [0.5, 1.5])
def test_simple_shear_stress_is_linear_in_the_shear(shear):
    # Incompressible Neo-Hookean: P12 = mu gamma at any gamma.
    mesh, left, right, bottom, top = _strip()
    mat = NeoHookean()
    b = mesh.nodes("boundary")
    loads = [Displacement([i], (shear * mesh.points[i, 1], 0.0)) for i in b]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=OPTIONS)
    assert res.converged, res.reason
    p12 = res.reactions[-1][top, 0].sum() / (LENGTH * THICKNESS)
    assert p12 == pytest.approx(2 * mat.c10 * shear, rel=EXACT)


def test_a_plate_hanging_under_its_own_weight_is_reproduced_exactly_by_quadratic_elements():
    # Plane stress, x from the centre line, y up from the free lower edge, the top edge carrying the
    # weight: sigma_yy = b y, and the displacement is quadratic (Timoshenko & Goodier, art. 100),
    #   u_x = -nu b x y / E,   u_y = b (y^2 + nu x^2 - L^2) / (2 E),
    # which quadratic elements hold exactly once the body force is their consistent load; lumped
    # (1/12 to a corner, 1/4 to a mid node) it was 2.4 % off on this mesh. Incompressible: E = 6 C10,
    # nu = 1/2; a strain of 1e-6 keeps the large-deformation law within 1e-6 of the linear one.
    width, length = 2.0, 4.0
    mesh = rectangle_mesh(width, length, 2, 4).quadratic()
    mat = NeoHookean()
    E, nu = 6 * mat.c10, 0.5
    b = 1e-6 * E / length
    top = mesh.nodes_where(lambda x, y: np.isclose(y, length))
    hang = mesh.nodes_where(lambda x, y: np.isclose(x, width / 2) & np.isclose(y, length))
    below = mesh.nodes_where(lambda x, y: np.isclose(x, width / 2) & np.isclose(y, 0))
    loads = [BodyForce((0.0, -b)), EdgeTraction(top, (0.0, b * length)), Fixed(hang), Fixed(below, (0,))]
    res = solve(ElasticModel(mesh, mat, THICKNESS), loads, options=SolverOptions(steps=1, rtol=1e-12))
    assert res.converged
    x, y = (mesh.points - [width / 2, 0.0]).T
    exact = np.column_stack([-nu * b * x * y / E, b * (y ** 2 + nu * x ** 2 - length ** 2) / (2 * E)])
    assert np.abs(res.displacement - exact).max() < 1e-5 * np.abs(exact).max()
