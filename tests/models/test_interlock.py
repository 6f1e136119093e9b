"""The lattice makes the male tab more compliant than the solid tab, by a factor the FEM gives."""

import numpy as np
import pytest
import shapely

import fem
from models.interlock import InterlockParams, tab_stiffness_scale
from models.lattice import Design, LatticeSpec
from models.mechanism import MechanismParams, build_mechanism


@pytest.mark.parametrize("position", ["upper", "lower"])
def test_lattice_tab_is_softer_than_solid_by_a_factor_of_the_linear_regime(position):
    r = tab_stiffness_scale(Design.uniform(), position)
    assert r["lattice_mm"] > r["solid_mm"] > 0
    assert 0 < r["scale"] < 1
    # The factor is a ratio of linear compliances, as the MuJoCo tabs use it: half the load gives half of
    # each motion and the same factor (measured: 0.609 / 0.606 upper, 0.577 / 0.575 lower, 0.1 / 0.2 N).
    half = tab_stiffness_scale(Design.uniform(), position, InterlockParams(load=0.1))
    assert half["scale"] == pytest.approx(r["scale"], rel=0.01)
    assert half["lattice_mm"] == pytest.approx(r["lattice_mm"] / 2, rel=0.015)
    assert half["solid_mm"] == pytest.approx(r["solid_mm"] / 2, rel=0.015)


def test_thicker_beams_bring_the_tab_closer_to_solid_and_the_solid_reference_ignores_the_design():
    uniform = tab_stiffness_scale(Design.uniform(), "upper")
    thick = tab_stiffness_scale(Design.uniform(), "upper",
                                InterlockParams(mechanism=MechanismParams(lattice=LatticeSpec(t=1.3))))
    assert thick["lattice_mm"] < uniform["lattice_mm"] and thick["scale"] > uniform["scale"] + 0.03  # 0.662, 0.609
    other = tab_stiffness_scale(Design.parse("6,4,5:4,6,5,5,5"), "upper")
    assert other["solid_mm"] == uniform["solid_mm"] == thick["solid_mm"]  # the tab without voids: one body


@pytest.mark.parametrize("position", ["upper", "lower"])
def test_the_solid_reference_is_the_tab_alone_squeezed_by_the_load(position):
    # Built here apart from models.interlock: the tab's own polygon meshed by fem.mesh_polygon, the neck
    # fixed, the load as a uniform inward traction on each side, the corners' approach read at the nodes
    # nearest them. Measured: 0.2-0.3 % from the reference the scale divides by (the meshes differ).
    p = InterlockParams()
    tab = build_mechanism(Design.uniform(), position, p.mechanism).tab
    lines = {"neck": shapely.LineString(tab.neck), **{s: shapely.LineString(tab.side(s)) for s in ("left", "right")}}
    mesh = fem.mesh_polygon(tab.polygon, p.mesh_size, regions=lines)
    loads = [fem.Fixed(mesh.nodes("neck"))]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        loads.append(fem.EdgeTraction(mesh.nodes(side), (sign * p.load / (lines[side].length * p.thickness), 0.0)))
    res = fem.solve(fem.ElasticModel(mesh, fem.NeoHookean(), thickness=p.thickness), loads, (),
                    fem.SolverOptions(steps=2))
    assert res.converged, res.reason
    left, right = (int(np.argmin(np.linalg.norm(mesh.points - c, axis=1))) for c in tab.tip)
    approach = res.displacement[left, 0] - res.displacement[right, 0]
    assert tab_stiffness_scale(Design.uniform(), position)["solid_mm"] == pytest.approx(approach, rel=0.02)
