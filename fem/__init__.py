"""2D large-deformation hyperelastic FEM with self-contact, as Warp CPU kernels.

Units throughout: mm, N, MPa, s, tonne.
"""

from fem.assembly import ElasticModel
from fem.io import plot_deformed, write_result, write_vtu
from fem.loads import (BodyForce, Displacement, EdgeTraction, Fixed, Gravity, LoadError, NodalForce, RigidPatch,
                       SMAWire, smooth_step)
from fem.materials import MaterialError, MooneyRivlin, NeoHookean, Yeoh
from fem.mesh import Mesh, MeshError, map_mesh, mesh_polygon, rectangle_mesh, signed_areas
from fem.result import REASONS, Result
from fem.solver import Potential, SolverOptions, solve

__all__ = [
    "BodyForce", "Displacement", "EdgeTraction", "ElasticModel", "Fixed", "Gravity", "LoadError", "MaterialError",
    "Mesh", "MeshError", "MooneyRivlin", "NeoHookean", "NodalForce", "Potential", "REASONS", "Result", "RigidPatch",
    "SMAWire", "SolverOptions", "Yeoh", "map_mesh", "mesh_polygon", "rectangle_mesh", "signed_areas", "smooth_step",
    "plot_deformed", "solve", "write_result", "write_vtu",
]
