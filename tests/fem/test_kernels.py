"""Element kernels: gradient and Hessian against finite differences, PSD projection, patch test."""

import numpy as np
import pytest

from fem import (Displacement, ElasticModel, MooneyRivlin, NeoHookean, SolverOptions, Yeoh, mesh_polygon,
                 rectangle_mesh, solve)
from shapely.geometry import box

MATERIALS = {
    "neo-hookean incompressible plane stress": NeoHookean(),
    "neo-hookean plane strain": NeoHookean(c10=0.1, d1=2.0, plane="strain"),
    "neo-hookean plane stress": NeoHookean(c10=0.1, d1=2.0, plane="stress"),
    "mooney-rivlin incompressible": MooneyRivlin(c10=0.05, c01=0.02),
    "mooney-rivlin plane strain": MooneyRivlin(c10=0.05, c01=0.02, d1=1.0, plane="strain"),
    "mooney-rivlin plane stress": MooneyRivlin(c10=0.05, c01=0.02, d1=1.0, plane="stress"),
    "yeoh incompressible": Yeoh(c10=0.08, c20=-0.01, c30=0.003),
    "yeoh plane stress": Yeoh(c10=0.08, c20=-0.01, c30=0.003, d1=0.5),
}


def _deformed(mesh, seed=0, scale=0.15):
    rng = np.random.default_rng(seed)
    f = np.array([[1.3, 0.2], [-0.1, 0.8]])
    return mesh.points @ f.T + scale * rng.standard_normal(mesh.points.shape)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("name", list(MATERIALS))
def test_gradient_and_hessian_match_finite_differences(name, order):
    mesh = rectangle_mesh(2.0, 1.0, 2, 1)
    mesh = mesh if order == 1 else mesh.quadratic()
    model = ElasticModel(mesh, MATERIALS[name], thickness=1.5)
    x = _deformed(mesh, scale=0.15 if order == 1 else 0.05)
    assert len(model.inverted(x)) == 0
    e, g, h = model.assemble(x)
    assert e == pytest.approx(model.energy(x), rel=1e-14)
    step = 1e-6
    g_fd = np.zeros(x.size)
    h_fd = np.zeros((x.size, x.size))
    for k in range(x.size):
        xp, xm = x.copy().ravel(), x.copy().ravel()
        xp[k] += step
        xm[k] -= step
        xp, xm = xp.reshape(-1, 2), xm.reshape(-1, 2)
        g_fd[k] = (model.energy(xp) - model.energy(xm)) / (2 * step)
        h_fd[:, k] = (model.assemble(xp)[1] - model.assemble(xm)[1]).ravel() / (2 * step)
    assert np.abs(g.ravel() - g_fd).max() <= 1e-7 * np.abs(g).max()
    assert np.abs(h.toarray() - h_fd).max() <= 1e-6 * np.abs(h_fd).max()
    assert np.abs(h.toarray() - h.toarray().T).max() <= 1e-12 * np.abs(h_fd).max()


def test_projection_makes_the_tangent_psd_and_keeps_a_psd_one():
    mesh = rectangle_mesh(2.0, 1.0, 2, 1)
    model = ElasticModel(mesh, NeoHookean())
    x = _deformed(mesh, scale=0.2)
    h = model.assemble(x)[2].toarray()
    hp = model.assemble(x, project=True)[2].toarray()
    scale = np.abs(h).max()
    assert np.linalg.eigvalsh(h).min() < -1e-3 * scale, "this state must be indefinite for the test to mean anything"
    assert np.linalg.eigvalsh(hp).min() >= -1e-12 * scale
    # At the reference state dP/dF is already PSD: projection must not change it.
    h0 = model.assemble(mesh.points)[2].toarray()
    h0p = model.assemble(mesh.points, project=True)[2].toarray()
    assert np.abs(h0 - h0p).max() <= 1e-12 * np.abs(h0).max()


def test_inverted_element_gives_infinite_energy():
    mesh = rectangle_mesh(1.0, 1.0, 1, 1)
    model = ElasticModel(mesh, NeoHookean())
    x = mesh.points.copy()
    x[2] = [-1.0, -1.0]
    assert model.energy(x) == np.inf
    assert len(model.inverted(x)) >= 1


@pytest.mark.parametrize("name", ["neo-hookean incompressible plane stress", "neo-hookean plane strain",
                                  "yeoh plane stress"])
def test_patch_test_homogeneous_deformation_is_exact(name):
    mesh = mesh_polygon(box(0, 0, 3, 2), size=0.5)
    f = np.array([[1.4, 0.3], [0.1, 0.9]])
    c = np.array([0.2, -0.1])
    exact = mesh.points @ f.T + c - mesh.points
    b = mesh.nodes("boundary")
    loads = [Displacement([i], tuple(exact[i])) for i in b]
    res = solve(ElasticModel(mesh, MATERIALS[name]), loads, options=SolverOptions(steps=2, rtol=1e-12))
    assert res.converged, res.reason
    interior = np.setdiff1d(np.arange(mesh.n_nodes), b)
    assert len(interior) > 10
    assert np.abs(res.displacement - exact).max() <= 1e-10
    # and the deformation actually moved the interior (no trivial pass)
    assert np.abs(exact[interior]).max() > 0.5


@pytest.mark.parametrize("name", list(MATERIALS))
def test_every_material_is_free_of_stress_at_rest(name):
    # The compressible laws' exponents -2/3 and -4/3, written as fractions inside a kernel, were rounded to
    # float32: a body at rest then carried forces of 1e-8 of its stiffness, and moved by 6e-8 mm unloaded.
    mesh = rectangle_mesh(3.0, 2.0, 6, 4).quadratic()
    model = ElasticModel(mesh, MATERIALS[name], 1.0)
    energy, gradient, _ = model.assemble(mesh.points)
    scale = model.shear_modulus * 1.0 * 1.0  # N per mm of element size: mu x thickness x length
    assert abs(energy) <= 1e-14 * scale * 6.0
    assert np.abs(gradient).max() <= 1e-13 * scale, np.abs(gradient).max() / scale
