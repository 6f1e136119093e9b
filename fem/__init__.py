"""2D large-deformation hyperelastic FEM with self-contact, as Warp CPU kernels.

Units throughout: mm, N, MPa, s, tonne. A solve in four calls:

    mesh = mesh_polygon(outline, size=0.3, regions={"shell": shell_box, "base": base_line,
                                                    "left": left_patch, "right": right_patch})
    model = ElasticModel(mesh, NeoHookean(), thickness=5.0)      # Dragon Skin 10 by default
    res = solve(model, [Fixed(mesh.nodes("base")), RigidPatch(mesh.nodes("shell")),
                        SMAWire(mesh.nodes("left"), mesh.nodes("right"), force=0.05)],
                options=SolverOptions(steps=10))
    res.converged, res.reason, res.displacements[-1], res.reactions[-1]

Extra energy terms (the contact barrier) go in `solve(..., potentials=[...])`.
Quadratic (6-node) triangles: `mesh.quadratic()`; everything else is unchanged.
A solve from a given state, e.g. a solution of another mesh:
`solve(..., initial=(t0, transfer(mesh0, u0, mesh.points)))`.
"""

from fem.assembly import ElasticModel
from fem.elements import interpolate, min_jacobian, transfer
from fem.io import plot_deformed, write_result, write_vtu
from fem.loads import (BodyForce, Displacement, EdgeTraction, Fixed, Gravity, LoadError, NodalForce, Path,
                       RigidPatch, SMAWire, smooth_step)
from fem.materials import MaterialError, MooneyRivlin, NeoHookean, Yeoh
from fem.mesh import Mesh, MeshError, map_mesh, mesh_polygon, rectangle_mesh, signed_areas
from fem.result import REASONS, Result
from fem.solver import Potential, SolverOptions, solve

__all__ = [
    "BodyForce", "Displacement", "EdgeTraction", "ElasticModel", "Fixed", "Gravity", "LoadError",
    "MaterialError", "Mesh", "MeshError", "MooneyRivlin", "NeoHookean", "NodalForce", "Path", "Potential",
    "REASONS", "Result", "RigidPatch", "SMAWire", "SolverOptions", "Yeoh", "interpolate", "map_mesh",
    "mesh_polygon", "min_jacobian", "plot_deformed", "rectangle_mesh", "signed_areas", "smooth_step", "solve",
    "transfer", "write_result", "write_vtu",
]
