"""Warp kernels of the IPC point-edge barrier and lagged friction (2D, float64, CPU).

Local DOF order of a pair is ``[p, a, b]``: the vertex ``p`` and the edge
``(a, b)``, two coordinates each. Distances are squared, as in ipctk: the
barrier is ``kappa * b(s, dhat^2)`` with ``b(s, t) = -(s - t)^2 ln(s / t)``.
"""

import warp as wp

# No autodiff here (derivatives are hand-written), and Warp 1.19 cannot build
# adjoints of in-place element writes to float64 local matrices.
wp.set_module_options({"enable_backward": False})

vec6d = wp.types.vector(length=6, dtype=wp.float64)
mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)
mat64d = wp.types.matrix(shape=(6, 4), dtype=wp.float64)
mat44d = wp.types.matrix(shape=(4, 4), dtype=wp.float64)

# Jacobi sweeps stop once the off-diagonal mass is below this fraction of the
# matrix norm (float64 round-off level).
_JACOBI_TOL = wp.constant(wp.float64(1.0e-28))
_JACOBI_SWEEPS = wp.constant(16)

# Closest-point types of a point against an edge.
_TYPE_A = wp.constant(0)
_TYPE_B = wp.constant(1)
_TYPE_EDGE = wp.constant(2)


@wp.func
def _closest_type(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    e = b - a
    alpha = wp.dot(p - a, e) / wp.dot(e, e)
    kind = _TYPE_EDGE
    if alpha <= wp.float64(0.0):
        kind = _TYPE_A
    elif alpha >= wp.float64(1.0):
        kind = _TYPE_B
    return kind, alpha


@wp.func
def _sq_distance(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d, kind: int):
    if kind == _TYPE_A:
        return wp.length_sq(p - a)
    if kind == _TYPE_B:
        return wp.length_sq(p - b)
    e = b - a
    r = p - a
    c = e[0] * r[1] - e[1] * r[0]
    return c * c / wp.dot(e, e)


@wp.func
def _point_point(p: wp.vec2d, q: wp.vec2d, iq: int):
    # Squared distance |p - q|^2 with q at local node iq (1 = a, 2 = b).
    d = p - q
    g = vec6d()
    H = mat66d()
    two = wp.float64(2.0)
    for k in range(2):
        g[k] = two * d[k]
        g[2 * iq + k] = -two * d[k]
        H[k, k] = two
        H[2 * iq + k, 2 * iq + k] = two
        H[k, 2 * iq + k] = -two
        H[2 * iq + k, k] = -two
    return wp.dot(d, d), g, H


@wp.func
def _point_line(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    # s = c^2 / L2 with c = e x r, e = b - a, r = p - a, L2 = |e|^2.
    e = b - a
    r = p - a
    c = e[0] * r[1] - e[1] * r[0]
    L2 = wp.dot(e, e)
    gc = vec6d(-e[1], e[0], e[1] - r[1], r[0] - e[0], r[1], -r[0])
    two = wp.float64(2.0)
    gL = vec6d(wp.float64(0.0), wp.float64(0.0), -two * e[0], -two * e[1], two * e[0], two * e[1])
    # Constant Hessians of c (blocks +-J, J = [[0, -1], [1, 0]]) and of L2.
    Hc = mat66d()
    HL = mat66d()
    one = wp.float64(1.0)
    # (p, a) = -J, (p, b) = J, (a, b) = -J and the symmetric blocks.
    Hc[0, 3] = one
    Hc[1, 2] = -one
    Hc[0, 5] = -one
    Hc[1, 4] = one
    Hc[2, 5] = one
    Hc[3, 4] = -one
    for i in range(6):
        for j in range(i):
            Hc[i, j] = Hc[j, i]
    for k in range(2):
        HL[2 + k, 2 + k] = two
        HL[4 + k, 4 + k] = two
        HL[2 + k, 4 + k] = -two
        HL[4 + k, 2 + k] = -two
    s = c * c / L2
    g = (two * c / L2) * gc - (c * c / (L2 * L2)) * gL
    H = (two / L2) * wp.outer(gc, gc) + (two * c / L2) * Hc
    H = H - (two * c / (L2 * L2)) * (wp.outer(gc, gL) + wp.outer(gL, gc))
    H = H - (c * c / (L2 * L2)) * HL + (two * c * c / (L2 * L2 * L2)) * wp.outer(gL, gL)
    return s, g, H


@wp.func
def _sq_distance_derivatives(p: wp.vec2d, a: wp.vec2d, b: wp.vec2d, kind: int):
    if kind == _TYPE_A:
        return _point_point(p, a, 1)
    if kind == _TYPE_B:
        return _point_point(p, b, 2)
    return _point_line(p, a, b)


@wp.func
def _barrier(s: wp.float64, t: wp.float64):
    return -(s - t) * (s - t) * wp.log(s / t)


@wp.func
def _barrier_d1(s: wp.float64, t: wp.float64):
    return (t - s) * (wp.float64(2.0) * wp.log(s / t) - t / s + wp.float64(1.0))


@wp.func
def _barrier_d2(s: wp.float64, t: wp.float64):
    q = t / s
    return (q + wp.float64(2.0)) * q - wp.float64(2.0) * wp.log(s / t) - wp.float64(3.0)


@wp.func
def _translation_free_basis():
    # Orthonormal basis (columns) of the DOFs orthogonal to rigid translations
    # of the three nodes; a pair's energy is translation invariant, so its
    # Hessian lives in this 4D subspace.
    r2 = wp.float64(1.0) / wp.sqrt(wp.float64(2.0))
    r6 = wp.float64(1.0) / wp.sqrt(wp.float64(6.0))
    Q = mat64d()
    for k in range(2):
        Q[k, k] = r2
        Q[2 + k, k] = -r2
        Q[k, 2 + k] = r6
        Q[2 + k, 2 + k] = r6
        Q[4 + k, 2 + k] = wp.float64(-2.0) * r6
    return Q


@wp.func
def _is_positive_definite(A: mat44d):
    # Cholesky pivots of a symmetric 4x4.
    L = mat44d()
    for j in range(4):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if d <= wp.float64(0.0):
            return False
        L[j, j] = wp.sqrt(d)
        for i in range(j + 1, 4):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    return True


@wp.func
def _project_psd(H: mat66d):
    # Clamp negative eigenvalues to zero: cyclic Jacobi on the 4x4 block in
    # the translation-free subspace (skipped when that block is already PD).
    Q = _translation_free_basis()
    A = wp.transpose(Q) @ H @ Q
    if _is_positive_definite(A):
        return H
    V = wp.identity(n=4, dtype=wp.float64)
    norm = wp.float64(0.0)
    for i in range(4):
        for j in range(4):
            norm += A[i, j] * A[i, j]
    for _sweep in range(_JACOBI_SWEEPS):
        off = wp.float64(0.0)
        for i in range(4):
            for j in range(4):
                if i != j:
                    off += A[i, j] * A[i, j]
        if off <= _JACOBI_TOL * norm:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = A[p, q]
                if apq != wp.float64(0.0):
                    theta = (A[q, q] - A[p, p]) / (wp.float64(2.0) * apq)
                    t = wp.float64(1.0) / (wp.abs(theta) + wp.sqrt(theta * theta + wp.float64(1.0)))
                    if theta < wp.float64(0.0):
                        t = -t
                    c = wp.float64(1.0) / wp.sqrt(t * t + wp.float64(1.0))
                    s = t * c
                    for k in range(4):
                        akp = A[k, p]
                        akq = A[k, q]
                        A[k, p] = c * akp - s * akq
                        A[k, q] = s * akp + c * akq
                    for k in range(4):
                        apk = A[p, k]
                        aqk = A[q, k]
                        A[p, k] = c * apk - s * aqk
                        A[q, k] = s * apk + c * aqk
                    for k in range(4):
                        vkp = V[k, p]
                        vkq = V[k, q]
                        V[k, p] = c * vkp - s * vkq
                        V[k, q] = s * vkp + c * vkq
    R = mat44d()
    for k in range(4):
        lam = A[k, k]
        if lam > wp.float64(0.0):
            for i in range(4):
                for j in range(4):
                    R[i, j] = R[i, j] + lam * V[i, k] * V[j, k]
    return Q @ R @ wp.transpose(Q)


@wp.kernel
def _pair_sq_distance(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    pairs_in: wp.array(dtype=wp.vec3i),
    # Out:
    sq_distance_out: wp.array(dtype=wp.float64),
):
    i = wp.tid()
    pr = pairs_in[i]
    p = x_in[pr[0]]
    a = x_in[pr[1]]
    b = x_in[pr[2]]
    kind, _alpha = _closest_type(p, a, b)
    sq_distance_out[i] = _sq_distance(p, a, b, kind)


@wp.kernel
def _barrier_energy(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    pairs_in: wp.array(dtype=wp.vec3i),
    dhat_sq_in: wp.float64,
    kappa_in: wp.float64,
    # Out:
    energy_out: wp.array(dtype=wp.float64),
):
    i = wp.tid()
    pr = pairs_in[i]
    p = x_in[pr[0]]
    a = x_in[pr[1]]
    b = x_in[pr[2]]
    kind, _alpha = _closest_type(p, a, b)
    s = _sq_distance(p, a, b, kind)
    e = wp.float64(0.0)
    if s <= wp.float64(0.0):
        e = wp.float64(wp.inf)
    elif s < dhat_sq_in:
        e = kappa_in * _barrier(s, dhat_sq_in)
    energy_out[i] = e


@wp.kernel
def _barrier_derivatives(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    pairs_in: wp.array(dtype=wp.vec3i),
    dhat_sq_in: wp.float64,
    kappa_in: wp.float64,
    project_in: int,
    # Out:
    energy_out: wp.array(dtype=wp.float64),
    grad_out: wp.array(dtype=wp.vec2d),
    hess_out: wp.array(dtype=mat66d),
):
    i = wp.tid()
    pr = pairs_in[i]
    p = x_in[pr[0]]
    a = x_in[pr[1]]
    b = x_in[pr[2]]
    kind, _alpha = _closest_type(p, a, b)
    s, gs, Hs = _sq_distance_derivatives(p, a, b, kind)
    if s <= wp.float64(0.0):
        energy_out[i] = wp.float64(wp.inf)
        hess_out[i] = mat66d()
        return
    if s >= dhat_sq_in:
        energy_out[i] = wp.float64(0.0)
        hess_out[i] = mat66d()
        return
    d1 = kappa_in * _barrier_d1(s, dhat_sq_in)
    d2 = kappa_in * _barrier_d2(s, dhat_sq_in)
    energy_out[i] = kappa_in * _barrier(s, dhat_sq_in)
    g = d1 * gs
    for k in range(3):
        wp.atomic_add(grad_out, pr[k], wp.vec2d(g[2 * k], g[2 * k + 1]))
    H = d2 * wp.outer(gs, gs) + d1 * Hs
    if project_in != 0:
        H = _project_psd(H)
    hess_out[i] = H


@wp.kernel
def _friction_basis(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    pairs_in: wp.array(dtype=wp.vec3i),
    dhat_sq_in: wp.float64,
    kappa_in: wp.float64,
    mu_in: wp.float64,
    # Out:
    weight_out: wp.array(dtype=wp.float64),
    basis_out: wp.array(dtype=vec6d),
):
    # Lagged friction data of a pair: weight mu * lambda (normal force) and
    # the map T from the pair's displacement to its relative tangential slip.
    i = wp.tid()
    pr = pairs_in[i]
    p = x_in[pr[0]]
    a = x_in[pr[1]]
    b = x_in[pr[2]]
    kind, alpha = _closest_type(p, a, b)
    s = _sq_distance(p, a, b, kind)
    T = vec6d()
    w = wp.float64(0.0)
    if s > wp.float64(0.0) and s < dhat_sq_in:
        w = -mu_in * kappa_in * _barrier_d1(s, dhat_sq_in) * wp.float64(2.0) * wp.sqrt(s)
        wa = wp.float64(0.0)
        wb = wp.float64(0.0)
        tangent = wp.vec2d()
        if kind == _TYPE_A:
            wa = wp.float64(1.0)
            n = wp.normalize(p - a)
            tangent = wp.vec2d(-n[1], n[0])
        elif kind == _TYPE_B:
            wb = wp.float64(1.0)
            n = wp.normalize(p - b)
            tangent = wp.vec2d(-n[1], n[0])
        else:
            wa = wp.float64(1.0) - alpha
            wb = alpha
            tangent = wp.normalize(b - a)
        T = vec6d(tangent[0], tangent[1], -wa * tangent[0], -wa * tangent[1], -wb * tangent[0], -wb * tangent[1])
    weight_out[i] = w
    basis_out[i] = T


@wp.func
def _f0(y: wp.float64, eps: wp.float64):
    if y >= eps:
        return y
    return y * y * y / (wp.float64(-3.0) * eps * eps) + y * y / eps + eps / wp.float64(3.0)


@wp.func
def _f1(y: wp.float64, eps: wp.float64):
    if y >= eps:
        return wp.float64(1.0)
    return wp.float64(2.0) * y / eps - y * y / (eps * eps)


@wp.func
def _f1_prime(y: wp.float64, eps: wp.float64):
    if y >= eps:
        return wp.float64(0.0)
    return wp.float64(2.0) / eps - wp.float64(2.0) * y / (eps * eps)


@wp.kernel
def _friction_derivatives(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    x_ref_in: wp.array(dtype=wp.vec2d),
    pairs_in: wp.array(dtype=wp.vec3i),
    weight_in: wp.array(dtype=wp.float64),
    basis_in: wp.array(dtype=vec6d),
    eps_in: wp.float64,
    # Out:
    energy_out: wp.array(dtype=wp.float64),
    grad_out: wp.array(dtype=wp.vec2d),
    hess_out: wp.array(dtype=mat66d),
):
    # D = w f0(|u|), u = T . (x - x_ref): in 2D the slip is a scalar, so the
    # Hessian w f1'(|u|) T T^T is PSD without projection.
    i = wp.tid()
    pr = pairs_in[i]
    T = basis_in[i]
    w = weight_in[i]
    u = wp.float64(0.0)
    for k in range(3):
        du = x_in[pr[k]] - x_ref_in[pr[k]]
        u += T[2 * k] * du[0] + T[2 * k + 1] * du[1]
    y = wp.abs(u)
    energy_out[i] = w * _f0(y, eps_in)
    sign = wp.float64(1.0)
    if u < wp.float64(0.0):
        sign = wp.float64(-1.0)
    g = (w * _f1(y, eps_in) * sign) * T
    for k in range(3):
        wp.atomic_add(grad_out, pr[k], wp.vec2d(g[2 * k], g[2 * k + 1]))
    hess_out[i] = (w * _f1_prime(y, eps_in)) * wp.outer(T, T)
