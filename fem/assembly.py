"""Assembly of the elastic energy, gradient and Hessian on a fixed sparsity pattern.

`ElasticModel` holds what is fixed per mesh and material (reference shape
gradients, element volumes, material parameters, the CSR pattern and the slot
of each element-matrix entry in it) and Warp arrays allocated once; `energy`
and `assemble` only copy the current positions in and launch a kernel.
Degrees of freedom are interleaved: [x0, y0, x1, y1, ...].
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import scipy.sparse as sp
import warp as wp

from fem import elements, kernels
from fem.materials import Material, MaterialError
from fem.mesh import Mesh, MeshError

_DEVICE = "cpu"
INVERSION_RULES = ("quadrature", "exact")


def element_dofs(triangles: np.ndarray) -> np.ndarray:
    """(m, 2k) global DOF indices of each k-node triangle in the local order (x0, y0, x1, y1, ...)."""
    k = triangles.shape[1]
    return (2 * triangles[:, :, None] + np.arange(2)[None, None, :]).reshape(-1, 2 * k)


def sparsity(triangles: np.ndarray, n_nodes: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """The CSR pattern of the stiffness matrix (data zero) and, per element, the (2k)^2 slots of its entries."""
    dofs = element_dofs(triangles)
    nd = dofs.shape[1]
    rows = np.repeat(dofs, nd, axis=1).ravel()
    cols = np.tile(dofs, (1, nd)).ravel()
    n = 2 * n_nodes
    key = rows.astype(np.int64) * n + cols
    uniq, inv = np.unique(key, return_inverse=True)
    r, c = uniq // n, uniq % n
    indptr = np.zeros(n + 1, np.int64)
    np.add.at(indptr, r + 1, 1)
    indptr = np.cumsum(indptr)
    pattern = sp.csr_matrix((np.zeros(len(uniq)), c.astype(np.int32), indptr.astype(np.int32)), shape=(n, n))
    return pattern, inv.reshape(-1, nd * nd).astype(np.int32)


class ElasticModel:
    """A mesh, its materials and section, ready for kernel launches.

    mesh: the reference configuration.
    material: one material, or element-set name -> material (every element
        covered exactly once).
    thickness: out-of-plane thickness, mm (for plane strain, the depth).
    inversion: which states count as inverted, so that `energy` is inf there and the solver rejects
        them: "quadrature" (default), det F <= 0 at a quadrature point, as Abaqus' and ANSYS' element
        distortion checks read it; "exact", det F <= 0 anywhere in an element. The two differ for
        quadratic triangles only, whose det F is a quadratic polynomial that can dip below zero along a
        side while every quadrature point stays positive (`fem.elements.min_jacobian`).

    Derived, read-only: area (m,) mm^2, shear_modulus (largest initial mu,
    MPa), pattern (the CSR sparsity of the Hessian), element_mass (m,) t, lumped_mass (n,) t. The
    Warp buffers are allocated here once; `energy` and `assemble` reuse them,
    so one model serves one solve at a time.
    """

    def __init__(self, mesh: Mesh, material: Material | Mapping[str, Material], thickness: float = 1.0,
                 inversion: str = "quadrature"):
        if not (np.isfinite(thickness) and thickness > 0):
            raise MaterialError(f"thickness = {thickness} is outside the valid range (0, inf) mm")
        if inversion not in INVERSION_RULES:
            raise ValueError(f"inversion = {inversion!r} is not a rule; valid: {', '.join(INVERSION_RULES)}")
        self.mesh, self.material, self.thickness = mesh, material, float(thickness)
        self.inversion = inversion
        m = mesh.n_elements
        mode = np.full(m, -1, np.int32)
        prm = np.zeros((m, 5))
        density = np.zeros(m)
        mu = 0.0
        mats = material.items() if isinstance(material, Mapping) else [(None, material)]
        for name, mat in mats:
            idx = np.arange(m) if name is None else mesh.element_sets.get(name)
            if idx is None:
                raise MeshError(f"material element set {name!r} does not exist; "
                                f"valid names are {sorted(mesh.element_sets)}")
            if (mode[idx] >= 0).any():
                raise MeshError(f"material element set {name!r} overlaps another material's set")
            mode[idx], prm[idx] = mat.kernel_params()
            density[idx] = mat.density
            mu = max(mu, mat.mu)
        if (mode < 0).any():
            raise MeshError(f"{int((mode < 0).sum())} elements have no material; valid: every element in one set")
        grads, weights = elements.shape_gradients(mesh)
        self.area = weights.sum(axis=1)
        self.shear_modulus = mu
        self.pattern, slots = sparsity(mesh.triangles, mesh.n_nodes)
        self.element_mass = density * self.area * self.thickness
        self.lumped_mass = mesh.lump(self.element_mass)
        self._x = wp.zeros(mesh.n_nodes, dtype=wp.vec2d, device=_DEVICE)
        self._tri = wp.array(mesh.triangles, dtype=wp.int32, device=_DEVICE)
        self._grads = wp.array(grads, dtype=wp.vec2d, device=_DEVICE)
        self._weights = wp.array(weights * self.thickness, dtype=wp.float64, device=_DEVICE)
        self._mode = wp.array(mode, dtype=wp.int32, device=_DEVICE)
        self._prm = wp.array(prm, dtype=kernels.vec5d, device=_DEVICE)
        self._slots = wp.array(slots, dtype=wp.int32, device=_DEVICE)
        self._energy = wp.zeros(m, dtype=wp.float64, device=_DEVICE)
        self._inverted = wp.zeros(m, dtype=wp.int32, device=_DEVICE)
        self._grad = wp.zeros(mesh.n_nodes, dtype=wp.vec2d, device=_DEVICE)
        self._hess = wp.zeros(self.pattern.nnz, dtype=wp.float64, device=_DEVICE)

    def _load(self, x: np.ndarray) -> None:
        # Copy into the preallocated array: no allocation per call.
        self._x.numpy()[:] = x

    def energy(self, x: np.ndarray) -> float:
        """Strain energy, N mm, at node positions x (n, 2); inf if any element is inverted."""
        self._load(x)
        wp.launch(kernels._energy, dim=self.mesh.n_elements,
                  inputs=[self._x, self._tri, self._grads, self._weights, self._mode, self._prm],
                  outputs=[self._energy, self._inverted], device=_DEVICE)
        if self._inverted_now(x).any():
            return np.inf
        return float(self._energy.numpy().sum())

    def inverted(self, x: np.ndarray) -> np.ndarray:
        """Indices of the elements inverted at positions x, by the model's `inversion` rule."""
        self.energy(x)
        return np.flatnonzero(self._inverted_now(x))

    def _inverted_now(self, x: np.ndarray) -> np.ndarray:
        # The kernels flag det F <= 0 at the quadrature points of the positions they were just given.
        flags = self._inverted.numpy().astype(bool)
        if self.inversion == "exact" and self.mesh.order == 2:
            flags = flags | (elements.min_jacobian(self.mesh, x) <= 0)
        return flags

    def assemble(self, x: np.ndarray, project: bool = False) -> tuple[float, np.ndarray, sp.csr_matrix]:
        """Energy, gradient (n, 2) and Hessian (2n, 2n) CSR at positions x.

        project: replace each element's stress derivative dP/dF by its nearest
            positive semi-definite matrix (a descent direction past a bifurcation).
        The energy is inf (and gradient, Hessian meaningless) if an element is inverted.
        """
        self._load(x)
        self._grad.zero_()
        self._hess.zero_()
        wp.launch(kernels._assemble, dim=self.mesh.n_elements,
                  inputs=[self._x, self._tri, self._grads, self._weights, self._mode, self._prm,
                          self._slots, int(project)],
                  outputs=[self._energy, self._inverted, self._grad, self._hess], device=_DEVICE)
        e = np.inf if self._inverted_now(x).any() else float(self._energy.numpy().sum())
        h = sp.csr_matrix((self._hess.numpy().copy(), self.pattern.indices, self.pattern.indptr),
                          shape=self.pattern.shape)
        return e, self._grad.numpy().copy(), h
