"""Warp CPU kernels of the triangle (3 or 6 nodes): strain energy, its gradient and its exact Hessian.

This is the only module of `fem` with `@wp.kernel` / `@wp.func`. Everything is
float64 on the "cpu" device. A material is reduced to the strain-energy
density as a function of two 2D invariants, a = F:F and J = det F (F the 2x2
deformation gradient); the through-thickness stretch s either follows from
incompressibility (s = 1/J), is 1 (plane strain), or is solved per quadrature
point so that dW/ds = 0 (plane stress), and its second derivatives then come from the
Schur complement (envelope theorem). The first Piola stress and its
derivative follow from a and J by the chain rule:

    P = 2 W_a F + W_J cof F,
    dP/dF = W_aa A A' + W_aJ (A C' + C A') + W_JJ C C' + 2 W_a I + W_J d2J/dF2,

with A = vec 2F and C = vec cof F in the order (F00, F01, F10, F11).

One kernel serves both elements: it takes each element's shape-function
gradients at its quadrature points and their weights (`fem.elements`), so a
linear triangle is k = 3 nodes at q = 1 point and a quadratic one k = 6 at q = 3.
"""

from __future__ import annotations

import warp as wp

# Module loads are cached; report them only when asked (the benchmark times the first load itself).
wp.config.log_level = wp.LOG_WARNING
wp.set_module_options({"enable_backward": False})

_f64 = wp.float64
_ZERO = wp.constant(wp.float64(0.0))
_ONE = wp.constant(wp.float64(1.0))
_TWO = wp.constant(wp.float64(2.0))
# Fractions as float64 constants made in Python: inside a kernel, _f64(-2.0 / 3.0) is rounded to float32 first
# (an error of 2e-8, which left a compressible body under stress at rest).
_TWO_THIRDS = wp.constant(wp.float64(2.0 / 3.0))
_FOUR_THIRDS = wp.constant(wp.float64(4.0 / 3.0))
_TEN_NINTHS = wp.constant(wp.float64(10.0 / 9.0))
_TWENTY_EIGHT_NINTHS = wp.constant(wp.float64(28.0 / 9.0))

# Plane stress: Newton on the thickness stretch stops at this relative step.
# Jacobi (PSD projection) stops when off-diagonals are this small relative to the norm.
_TOLERANCE = wp.constant(wp.float64(1.0e-14))

vec5d = wp.types.vector(length=5, dtype=wp.float64)


@wp.func
def _poly(c: vec5d, x: wp.float64):
    # f(x) = C10 x + C20 x^2 + C30 x^3 and its first two derivatives, x = I1b - 3.
    f = c[0] * x + c[2] * x * x + c[3] * x * x * x
    f1 = c[0] + _TWO * c[2] * x + _f64(3.0) * c[3] * x * x
    f2 = _TWO * c[2] + _f64(6.0) * c[3] * x
    return f, f1, f2


@wp.func
def _incompressible(c: vec5d, a: wp.float64, j: wp.float64):
    # W(a, J) with s = 1/J, so I1 = a + J^-2, I2 = J^2 + a J^-2 (exact plane stress).
    ji2 = _ONE / (j * j)
    ji3 = ji2 / j
    ji4 = ji2 * ji2
    i1 = a + ji2
    i2 = j * j + a * ji2
    f, f1, f2 = _poly(c, i1 - _f64(3.0))
    w = f + c[1] * (i2 - _f64(3.0))
    wa = f1 + c[1] * ji2
    wj = -_TWO * f1 * ji3 + c[1] * (_TWO * j - _TWO * a * ji3)
    waa = f2
    waj = -_TWO * ji3 * (f2 + c[1])
    wjj = _f64(4.0) * f2 * ji3 * ji3 + _f64(6.0) * f1 * ji4 + c[1] * (_TWO + _f64(6.0) * a * ji4)
    return w, wp.vec2d(wa, wj), wp.mat22d(waa, waj, waj, wjj)


@wp.func
def _compressible(c: vec5d, a: wp.float64, j: wp.float64, s: wp.float64):
    # W(a, J, s) through u = (I1, I2, J3) = (a + s^2, J^2 + s^2 a, J s); returns W, dW/dq, d2W/dq2.
    i1 = a + s * s
    i2 = j * j + s * s * a
    j3 = j * s
    p = wp.pow(j3, -_TWO_THIRDS)
    p1 = -_TWO_THIRDS * p / j3
    p2 = _TEN_NINTHS * p / (j3 * j3)
    r = p * p
    r1 = -_FOUR_THIRDS * r / j3
    r2 = _TWENTY_EIGHT_NINTHS * r / (j3 * j3)
    f, f1, f2 = _poly(c, p * i1 - _f64(3.0))
    k = c[4]
    w = f + c[1] * (r * i2 - _f64(3.0)) + k * (j3 - _ONE) * (j3 - _ONE)
    gu = wp.vec3d(f1 * p, c[1] * r, f1 * i1 * p1 + c[1] * i2 * r1 + _TWO * k * (j3 - _ONE))
    h13 = f2 * p * i1 * p1 + f1 * p1
    h33 = f2 * i1 * p1 * i1 * p1 + f1 * i1 * p2 + c[1] * i2 * r2 + _TWO * k
    huu = wp.mat33d(f2 * p * p, _ZERO, h13,
                    _ZERO, _ZERO, c[1] * r1,
                    h13, c[1] * r1, h33)
    du = wp.mat33d(_ONE, _ZERO, _TWO * s,
                   s * s, _TWO * j, _TWO * s * a,
                   _ZERO, s, j)
    gq = wp.transpose(du) * gu
    hq = wp.transpose(du) * huu * du
    # second derivatives of the invariants themselves
    hq = hq + gu[0] * wp.mat33d(_ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _TWO)
    hq = hq + gu[1] * wp.mat33d(_ZERO, _ZERO, _TWO * s, _ZERO, _TWO, _ZERO, _TWO * s, _ZERO, _TWO * a)
    hq = hq + gu[2] * wp.mat33d(_ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ONE, _ZERO, _ONE, _ZERO)
    return w, gq, hq


@wp.func
def _density(mode: int, c: vec5d, a: wp.float64, j: wp.float64):
    # Energy density W(a, J) and its gradient and Hessian in (a, J) for a kinematic mode.
    if mode == 0:
        return _incompressible(c, a, j)
    s = _ONE
    w, g, h = _compressible(c, a, j, s)
    if mode == 2:
        # Solve dW/ds = 0 (zero through-thickness stress); W is convex in s.
        for _it in range(50):
            ds = -g[2] / h[2, 2]
            while s + ds <= _ZERO:
                ds = ds * _f64(0.5)
            s = s + ds
            w, g, h = _compressible(c, a, j, s)
            if wp.abs(ds) <= _TOLERANCE * s:
                break
        h00 = h[0, 0] - h[0, 2] * h[0, 2] / h[2, 2]
        h01 = h[0, 1] - h[0, 2] * h[1, 2] / h[2, 2]
        h11 = h[1, 1] - h[1, 2] * h[1, 2] / h[2, 2]
        return w, wp.vec2d(g[0], g[1]), wp.mat22d(h00, h01, h01, h11)
    return w, wp.vec2d(g[0], g[1]), wp.mat22d(h[0, 0], h[0, 1], h[1, 0], h[1, 1])


@wp.func
def _psd44(m: wp.mat44d) -> wp.mat44d:
    # Nearest positive semi-definite matrix: cyclic Jacobi eigen-decomposition, negative eigenvalues to zero.
    a = m
    v = wp.identity(n=4, dtype=wp.float64)
    scale = _ZERO
    for i in range(4):
        for k in range(4):
            scale = scale + a[i, k] * a[i, k]
    for _sweep in range(20):
        off = _ZERO
        for p in range(3):
            for q in range(p + 1, 4):
                off = off + a[p, q] * a[p, q]
        if off <= _TOLERANCE * _TOLERANCE * scale:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                if a[p, q] != _ZERO:
                    theta = (a[q, q] - a[p, p]) / (_TWO * a[p, q])
                    t = _ONE / (wp.abs(theta) + wp.sqrt(theta * theta + _ONE))
                    if theta < _ZERO:
                        t = -t
                    cs = _ONE / wp.sqrt(t * t + _ONE)
                    sn = t * cs
                    rot = wp.identity(n=4, dtype=wp.float64)
                    rot[p, p] = cs
                    rot[q, q] = cs
                    rot[p, q] = sn
                    rot[q, p] = -sn
                    a = wp.transpose(rot) * a * rot
                    v = v * rot
    d = wp.mat44d()
    for i in range(4):
        d[i, i] = wp.max(a[i, i], _ZERO)
    return v * d * wp.transpose(v)


@wp.func
def _deformation(x: wp.array(dtype=wp.vec2d), tri: wp.array2d(dtype=wp.int32),
                 grad: wp.array3d(dtype=wp.vec2d), e: int, q: int) -> wp.mat22d:
    # F = sum_a x_a (x) grad N_a at quadrature point q of element e, with the positions taken
    # relative to the first node (the gradients sum to zero): absolute coordinates would put
    # their round-off, |x| eps, into F and make the energy too noisy for the line search.
    f = wp.mat22d()
    x0 = x[tri[e, 0]]
    for a in range(1, grad.shape[2]):
        f = f + wp.outer(x[tri[e, a]] - x0, grad[e, q, a])
    return f


@wp.func
def _stress(mode: int, c: vec5d, f: wp.mat22d, project: int):
    # Energy density, first Piola stress P and dP/dF (4x4 in the order F00, F01, F10, F11).
    j = wp.determinant(f)
    a = wp.ddot(f, f)
    w, g, h = _density(mode, c, a, j)
    cof = wp.mat22d(f[1, 1], -f[1, 0], -f[0, 1], f[0, 0])
    p = _TWO * g[0] * f + g[1] * cof
    av = wp.vec4d(_TWO * f[0, 0], _TWO * f[0, 1], _TWO * f[1, 0], _TWO * f[1, 1])
    cv = wp.vec4d(cof[0, 0], cof[0, 1], cof[1, 0], cof[1, 1])
    dp = h[0, 0] * wp.outer(av, av) + h[0, 1] * (wp.outer(av, cv) + wp.outer(cv, av)) + h[1, 1] * wp.outer(cv, cv)
    dp = dp + _TWO * g[0] * wp.identity(n=4, dtype=wp.float64)
    dp = dp + g[1] * wp.mat44d(_ZERO, _ZERO, _ZERO, _ONE,
                               _ZERO, _ZERO, -_ONE, _ZERO,
                               _ZERO, -_ONE, _ZERO, _ZERO,
                               _ONE, _ZERO, _ZERO, _ZERO)
    if project != 0:
        dp = _psd44(dp)
    return w, p, dp


@wp.kernel
def _energy(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    tri_in: wp.array2d(dtype=wp.int32),
    grad_in: wp.array3d(dtype=wp.vec2d),
    weight_in: wp.array2d(dtype=wp.float64),
    mode_in: wp.array(dtype=wp.int32),
    prm_in: wp.array(dtype=vec5d),
    # Out:
    energy_out: wp.array(dtype=wp.float64),
    inverted_out: wp.array(dtype=wp.int32),
):
    e = wp.tid()
    total = _ZERO
    for q in range(grad_in.shape[1]):
        f = _deformation(x_in, tri_in, grad_in, e, q)
        j = wp.determinant(f)
        if j <= _ZERO:
            energy_out[e] = _ZERO
            inverted_out[e] = 1
            return
        w, g, h = _density(mode_in[e], prm_in[e], wp.ddot(f, f), j)
        total = total + weight_in[e, q] * w
    energy_out[e] = total
    inverted_out[e] = 0


@wp.kernel
def _assemble(
    # In:
    x_in: wp.array(dtype=wp.vec2d),
    tri_in: wp.array2d(dtype=wp.int32),
    grad_in: wp.array3d(dtype=wp.vec2d),
    weight_in: wp.array2d(dtype=wp.float64),
    mode_in: wp.array(dtype=wp.int32),
    prm_in: wp.array(dtype=vec5d),
    slot_in: wp.array2d(dtype=wp.int32),
    project_in: wp.int32,
    # Out:
    energy_out: wp.array(dtype=wp.float64),
    inverted_out: wp.array(dtype=wp.int32),
    grad_out: wp.array(dtype=wp.vec2d),
    hess_out: wp.array(dtype=wp.float64),
):
    # Element e with k nodes and q quadrature points: gradient sum_q w_q P G_a,
    # Hessian block (a, b) sum_q w_q G_a . dP/dF . G_b, added into the CSR slots.
    e = wp.tid()
    nk = grad_in.shape[2]
    total = _ZERO
    inverted_out[e] = 0
    for q in range(grad_in.shape[1]):
        f = _deformation(x_in, tri_in, grad_in, e, q)
        if wp.determinant(f) <= _ZERO:
            energy_out[e] = _ZERO
            inverted_out[e] = 1
            return
        w, p, dp = _stress(mode_in[e], prm_in[e], f, project_in)
        vol = weight_in[e, q]
        total = total + vol * w
        for a in range(nk):
            ga = grad_in[e, q, a]
            wp.atomic_add(grad_out, tri_in[e, a], vol * (p * ga))
            for b in range(nk):
                gb = grad_in[e, q, b]
                for jj in range(2):
                    for m in range(2):
                        k = _ZERO
                        for kk in range(2):
                            for n in range(2):
                                k = k + dp[2 * jj + kk, 2 * m + n] * ga[kk] * gb[n]
                        wp.atomic_add(hess_out, slot_in[e, (2 * a + jj) * 2 * nk + 2 * b + m], vol * k)
    energy_out[e] = total
