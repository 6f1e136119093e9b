"""2D large-deformation hyperelastic FEM with self-contact, as Warp CPU kernels."""
