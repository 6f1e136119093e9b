"""Effective stiffness of a male tab holding the docking lattice, for a homogeneous tab in a coarse model.

Docked, a tab is squeezed by its slot's sides: the FEM of the mechanism
(`models.docking.mesh_mechanism`, the lattice inside the tab) carries a
uniform inward traction on both sides (the distributed load of docked
operation, as `DockingParams(load='distributed')`), the neck fixed. The
same load on the solid tab (no voids) gives the homogeneous reference. The
ratio of the free-end corners' inward motion, solid over lattice, is the
factor on Young's modulus that makes a homogeneous tab as compliant as the
lattice-filled one (linear regime: the load is small).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import shapely

import fem
from models.docking import mesh_mechanism
from models.lattice import Design
from models.mechanism import MechanismParams, build_mechanism


@dataclass(frozen=True)
class InterlockParams:
    mechanism: MechanismParams = field(default_factory=MechanismParams)
    load: float = 0.2
    """Total inward force on each side of the tab, N (the pull-out force's order)."""
    thickness: float = 10.0
    """mm."""
    mesh_size: float = 0.8
    """mm."""
    material: object = field(default_factory=fem.NeoHookean)


def _squeeze(mech, params: InterlockParams) -> float:
    mesh = mesh_mechanism(mech, params.mesh_size)
    loads = [fem.Fixed(mesh.nodes("neck"))]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        length = shapely.LineString(mech.tab.side(side)).length
        traction = sign * params.load / (length * params.thickness)
        loads.append(fem.EdgeTraction(mesh.nodes(f"side_{side}"), (traction, 0.0)))
    res = fem.solve(fem.ElasticModel(mesh, params.material, thickness=params.thickness), loads, (),
                    fem.SolverOptions(steps=2))
    if not res.converged:
        raise RuntimeError(f"tab squeeze did not converge: {res.reason}")
    u = res.displacement
    left, right = (int(np.argmin(np.linalg.norm(mesh.points - c, axis=1))) for c in mech.tab.tip)
    return float(u[left, 0] - u[right, 0])


def tab_stiffness_scale(design: Design, position: str, params: InterlockParams = InterlockParams()) -> dict:
    """{'scale': solid / lattice inward motion, 'lattice_mm', 'solid_mm'} for a design at 'upper' or 'lower'."""
    mech = build_mechanism(design, position, params.mechanism)
    lattice = _squeeze(mech, params)
    solid = _squeeze(replace(mech, region=mech.tab.polygon), params)
    return {"scale": solid / lattice, "lattice_mm": lattice, "solid_mm": solid}
