"""Side by side with scikit-fem: the same mesh, material and load ramp give the same displacement field."""

import numpy as np
from shapely.geometry import Point, box

from fem import Displacement, ElasticModel, Fixed, NeoHookean, SolverOptions, mesh_polygon, solve
from puzzlebot.benchmarks.skfem_peer import solve_neo_hookean  # scikit-fem is a test dependency: no skip


def test_displacement_matches_scikit_fem_neo_hookean():
    mesh = mesh_polygon(box(0, 0, 10, 6).difference(Point(5, 3).buffer(1.5)), size=0.5)
    mat = NeoHookean()
    thickness = 2.0
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, 6))
    shift = (1.0, 3.0)  # 50 % stretch and a shear: far from linear
    res = solve(ElasticModel(mesh, mat, thickness), [Fixed(bottom), Displacement(top, shift)],
                options=SolverOptions(steps=5, rtol=1e-10))
    assert res.converged, res.reason
    fixed = np.concatenate([2 * bottom, 2 * bottom + 1, 2 * top, 2 * top + 1])
    value = np.concatenate([np.zeros(2 * len(bottom)), np.full(len(top), shift[0]), np.full(len(top), shift[1])])
    peer, _ = solve_neo_hookean(mesh.points, mesh.triangles, mat.c10, thickness, fixed, value, steps=5, rtol=1e-10)
    assert np.abs(res.displacement).max() > 1.0
    assert np.linalg.norm(res.displacement - peer) <= 1e-6 * np.linalg.norm(peer)
