"""The peer solver: the incompressible plane-stress Neo-Hookean solid in scikit-fem, Newton on the same mesh.

Only the benchmark and the tests use it (scikit-fem is in the `test` extra).
It builds the same energy as `fem` from scikit-fem's own forms,

    W = C10 (F:F + det(F)^-2 - 3) per unit volume (thickness t),
    P = 2 C10 F - 2 C10 J^-3 cof F,
    dP/dF = 2 C10 I + 6 C10 J^-4 cof (x) cof - 2 C10 J^-3 d2J/dF2,

with the displacement as unknown and Dirichlet conditions by condensation.
"""

from __future__ import annotations

import numpy as np


def solve_neo_hookean(points: np.ndarray, triangles: np.ndarray, c10: float, thickness: float,
                      fixed_dofs: np.ndarray, prescribed: np.ndarray, steps: int, rtol: float = 1e-9,
                      max_iterations: int = 50) -> tuple[np.ndarray, int]:
    """Displacement (n, 2) and Newton iterations for the prescribed-displacement ramp in `steps` equal steps.

    fixed_dofs: interleaved DOF indices [2 node + component] with a prescribed value.
    prescribed: (len(fixed_dofs),) displacement at the end of the ramp, mm.
    Convergence: residual norm below rtol times the internal-force norm (as `fem.solve`).
    """
    import skfem as fe
    from skfem.helpers import ddot, det, grad

    mesh = fe.MeshTri(np.ascontiguousarray(points.T), np.ascontiguousarray(triangles.T))
    basis = fe.Basis(mesh, fe.ElementVector(fe.ElementTriP1()), intorder=1)
    # scikit-fem numbers vector DOFs node-major ([u0x, u0y, u1x, ...]) like `fem`; map explicitly anyway.
    dof_of = basis.nodal_dofs.T.ravel()
    fixed = dof_of[np.asarray(fixed_dofs)]

    def cof(f):
        return np.array([[f[1, 1], -f[1, 0]], [-f[0, 1], f[0, 0]]])

    @fe.LinearForm
    def residual(v, w):
        f = grad(w["u"]) + np.eye(2)[:, :, None, None]
        j = det(f)
        p = 2 * c10 * f - 2 * c10 * j ** -3 * cof(f)
        return thickness * ddot(p, grad(v))

    @fe.BilinearForm
    def tangent(u, v, w):
        f = grad(w["u"]) + np.eye(2)[:, :, None, None]
        j = det(f)
        c = cof(f)
        du, dv = grad(u), grad(v)
        # d2J/dF2 : dU = cof(dU), so dV : (d2J : dU) = dV : cof(dU)
        return thickness * (2 * c10 * ddot(du, dv) + 6 * c10 * j ** -4 * ddot(c, du) * ddot(c, dv)
                            - 2 * c10 * j ** -3 * ddot(cof(du), dv))

    u = np.zeros(basis.N)
    free = np.setdiff1d(np.arange(basis.N), fixed)
    iterations = 0
    for k in range(1, steps + 1):
        target = prescribed * k / steps
        for it in range(max_iterations):
            uw = basis.interpolate(u)
            r = residual.assemble(basis, u=uw)
            if it > 0 and np.linalg.norm(r[free]) <= rtol * max(np.linalg.norm(r), 1e-300):
                break
            # The first iteration of a step imposes the increment of the prescribed
            # values in the linear solve (a tangent predictor).
            x = np.zeros(basis.N)
            x[fixed] = target - u[fixed]
            du = fe.solve(*fe.condense(tangent.assemble(basis, u=uw), -r, x=x, D=fixed))
            # Halve the free part of the step until no element inverts.
            alpha = 1.0
            while alpha > 1e-8:
                trial = u + du if alpha == 1.0 else u + x + alpha * (du - x)
                if np.all(det(grad(basis.interpolate(trial)) + np.eye(2)[:, :, None, None]) > 0):
                    break
                alpha *= 0.5
            u = trial
            iterations += 1
        else:
            raise RuntimeError("scikit-fem peer: Newton did not converge")
    out = np.zeros((mesh.p.shape[1], 2))
    out.ravel()[:] = u[dof_of]
    return out, iterations

