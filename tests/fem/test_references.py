"""Benchmark tables: Cook's membrane, the large-deflection cantilever (elastica), Euler buckling and past it."""

import numpy as np
import pytest
from scipy.special import ellipk
from scipy.optimize import brentq

from fem import EdgeTraction, ElasticModel, Fixed, NeoHookean, SolverOptions, map_mesh, rectangle_mesh, solve

COOK = [(0, 0), (48, 44), (48, 60), (0, 44)]
# TECH_NOTES' 23.96 is the vertical displacement at the middle of the loaded
# edge, (48, 52): a P2 solution with 48 x 48 x 2 triangles gives 23.9641 there
# (and 25.15 at the top corner (48, 60)).
COOK_REFERENCE = 23.96


def _cook(n):
    mesh = map_mesh(rectangle_mesh(1, 1, n, n), COOK)
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, 48))
    point = mesh.nodes_where(lambda x, y: np.isclose(x, 48) & np.isclose(y, 52))
    # Linear-elastic limit: the compressible Neo-Hookean with E = 1, nu = 1/3 under a
    # load 1e-4 of the classic one; the response is scaled back.
    scale = 1e-4
    mat = NeoHookean.from_lame(1.0, 1.0 / 3.0, plane="stress")
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(left), EdgeTraction(right, (0.0, scale / 16.0))],
                options=SolverOptions(steps=1, rtol=1e-10))
    assert res.converged, res.reason
    return res.displacement[point[0], 1] / scale


def test_cook_membrane_converges_at_second_order_to_the_reference():
    sizes = np.array([12, 24, 48])
    errors = np.array([abs(_cook(n) - COOK_REFERENCE) / COOK_REFERENCE for n in sizes])
    assert errors[-1] < 0.01
    slope = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    # Linear triangles: displacement error O(h^2) (measured 1.9-2.0).
    assert 1.7 < slope < 2.3, (errors, slope)
    assert np.all(np.diff(errors) < 0)


def test_cantilever_under_tip_dead_load_follows_the_elastica():
    # L/t = 20, 12 elements through the thickness; E = 3 mu (incompressible, plane stress).
    length, depth = 40.0, 2.0
    mesh = rectangle_mesh(length, depth, 240, 12)
    mat = NeoHookean()
    ei = 6 * mat.c10 * depth**3 / 12
    left = mesh.nodes_where(lambda x, y: np.isclose(x, 0))
    right = mesh.nodes_where(lambda x, y: np.isclose(x, length))
    tip = right[np.argmin(np.abs(mesh.points[right, 1] - depth / 2))]
    p = 5 * ei / length**2  # alpha = 5 at t = 1, alpha = 1 at t = 0.2
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(left), EdgeTraction(right, (0.0, -p / depth))],
                options=SolverOptions(steps=10))
    assert res.converged, res.reason
    at = {round(5 * t, 6): -u[tip, 1] / length for t, u in zip(res.times, res.displacements)}
    assert at[1.0] == pytest.approx(0.30172, rel=0.02)
    assert at[5.0] == pytest.approx(0.71379, rel=0.02)
    shortening = -res.displacements[-1][tip, 0] / length
    assert shortening == pytest.approx(0.38763, rel=0.03)


def _elastica_column(load_ratio):
    # Clamped-free column past buckling: K(k) = (pi/2) sqrt(P/Pcr), tip deflection / L = 2 k / K(k).
    k = brentq(lambda k: ellipk(k * k) - np.pi / 2 * np.sqrt(load_ratio), 1e-9, 1 - 1e-12)
    return 2 * k / ellipk(k * k)


def test_slender_column_buckles_near_euler_and_is_followed_past_it():
    length, depth = 20.0, 1.0  # L/t = 20
    mesh = rectangle_mesh(depth, length, 8, 160)
    mat = NeoHookean()
    pcr = np.pi**2 * 6 * mat.c10 * depth**3 / 12 / (4 * length**2)
    bottom = mesh.nodes_where(lambda x, y: np.isclose(y, 0))
    top = mesh.nodes_where(lambda x, y: np.isclose(y, length))
    tip = top[np.argmin(np.abs(mesh.points[top, 0] - depth / 2))]
    pmax = 1.2 * pcr
    # Imperfection: a lateral load of 1/1000 of the axial one.
    res = solve(ElasticModel(mesh, mat, 1.0), [Fixed(bottom), EdgeTraction(top, (1e-3 * pmax / depth, -pmax / depth))],
                options=SolverOptions(steps=24))
    assert res.converged, res.reason
    ratio = 1.2 * res.times
    side = res.displacements[:, tip, 0] / length
    # Southwell: P / delta is linear in P before buckling, and vanishes at the critical load.
    pre = (ratio > 0.6) & (ratio < 0.96)
    b, a = np.polyfit(ratio[pre], ratio[pre] / side[pre], 1)
    critical = -a / b
    assert critical == pytest.approx(1.0, abs=0.05)  # linear triangles are 3-4% stiff in bending here
    assert side[np.isclose(ratio, 0.8)][0] < 0.01
    # Past the bifurcation, the post-buckled elastica at the model's own critical load.
    assert side[-1] == pytest.approx(_elastica_column(1.2 / critical), rel=0.03)
    assert side[-1] > 0.5
