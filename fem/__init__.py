"""2D large-deformation hyperelastic FEM with self-contact, as Warp CPU kernels."""

from fem.mesh import Mesh, MeshError, map_mesh, mesh_polygon, rectangle_mesh, signed_areas

__all__ = ["Mesh", "MeshError", "map_mesh", "mesh_polygon", "rectangle_mesh", "signed_areas"]
