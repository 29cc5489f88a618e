"""Spatial algebra of the kernels: placements, motion and force transforms, cross products,
body inertias, on scalars and rows of workspace arrays (nothing allocated).

Conventions (Pinocchio's): spatial motion ``(v, ω)`` and force ``(f, n)`` are 6-vectors, linear
part first, expressed in the body (joint) frame; the placement ``liMi = (R, p)`` maps child-frame
coordinates to the parent frame.

The per-call kernels' placement: a workspace row ``X[i]`` (12,) holds ``liMi(q_i) = (R, p)``,
``R`` row-major in ``X[i, 0:9]`` and ``p`` in ``X[i, 9:12]`` (:func:`_placement_into`), and the
transforms read it there (:func:`_inv_motion`, :func:`_force_to_parent`). The jet recursion keeps
its own placement and transforms on ``(R, p)`` arrays (:func:`_joint_placement`, the last section
says why). Motions and forces are rows (6,) of workspace arrays or 6-tuples of
scalars; inertias ``IA[i]`` (6, 6) are symmetric with the upper triangle kept. A body inertia is
``(m, h = m c, I_o)`` with ``I_o`` the rotational inertia about the joint-frame origin; an
articulated or composite inertia is the symmetric 6×6 ``[[A, B], [Bᵀ, C]]`` moved to the parent
frame block by block (``A' = R A Rᵀ``, ``B' = R B Rᵀ − A' p̂``,
``C' = R C Rᵀ + p̂ R B Rᵀ + (p̂ R B Rᵀ)ᵀ − p̂ A' p̂``). The jet recursion's products of
derivative sequences (:func:`_cross_motion_add`, :func:`_cross_force_add`, :func:`_inertia_mul`,
:func:`_dot6`) work on 6-vector rows with the inertia about the centre of mass.

Most functions are ``inline="always"``: numba then binds no array of theirs (an out-of-line call
increfs and decrefs every array argument), which is most of a small kernel's cost.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .model import REVOLUTE


@njit(cache=True, error_model="numpy", inline="always")
def _rodrigues(ax, ay, az, qi):
    """Entries, row-major, of the rotation by ``qi`` about the unit axis ``a`` (Rodrigues:
    ``R = I + s [a]× + (1 − c) [a]×²``); scalars only, so inlining it costs no array reference
    counts."""
    s = np.sin(qi)
    c1 = 1.0 - np.cos(qi)
    return (1.0 + c1 * (ax * ax - 1.0), -s * az + c1 * ax * ay, s * ay + c1 * ax * az,
            s * az + c1 * ax * ay, 1.0 + c1 * (ay * ay - 1.0), -s * ax + c1 * ay * az,
            -s * ay + c1 * ax * az, s * ax + c1 * ay * az, 1.0 + c1 * (az * az - 1.0))


@njit(cache=True, error_model="numpy", inline="always")
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


# ----------------------------------------------------------------------------------------------
# placements and transforms on workspace rows


@njit(cache=True, error_model="numpy", inline="always")
def _placement_into(km, i, qi, X):
    """``liMi(q_i)`` of joint i into ``X[i]``; aligned joints rotate two columns of the fixed
    placement (or shift ``p`` along one), unaligned revolute joints use Rodrigues' formula."""
    d = km.dof[i]
    R0 = km.plac_R
    p0 = km.plac_p
    for r in range(3):
        X[i, 9 + r] = p0[i, r]
    if km.jtype[i] == REVOLUTE:
        if d >= 0:
            k = d - 3
            k1 = (k + 1) % 3
            k2 = (k + 2) % 3
            ang = km.jsign[i] * qi
            c = np.cos(ang)
            s = np.sin(ang)
            for r in range(3):
                a = R0[i, r, k1]
                b = R0[i, r, k2]
                X[i, 3 * r + k] = R0[i, r, k]
                X[i, 3 * r + k1] = c * a + s * b
                X[i, 3 * r + k2] = c * b - s * a
        else:
            J00, J01, J02, J10, J11, J12, J20, J21, J22 = _rodrigues(
                km.axis[i, 0], km.axis[i, 1], km.axis[i, 2], qi)
            for r in range(3):
                a0, a1, a2 = R0[i, r, 0], R0[i, r, 1], R0[i, r, 2]
                X[i, 3 * r] = a0 * J00 + a1 * J10 + a2 * J20
                X[i, 3 * r + 1] = a0 * J01 + a1 * J11 + a2 * J21
                X[i, 3 * r + 2] = a0 * J02 + a1 * J12 + a2 * J22
    else:
        ax, ay, az = km.axis[i, 0], km.axis[i, 1], km.axis[i, 2]
        for r in range(3):
            X[i, 3 * r] = R0[i, r, 0]
            X[i, 3 * r + 1] = R0[i, r, 1]
            X[i, 3 * r + 2] = R0[i, r, 2]
            X[i, 9 + r] += qi * (R0[i, r, 0] * ax + R0[i, r, 1] * ay + R0[i, r, 2] * az)


@njit(cache=True, error_model="numpy", inline="always")
def _inv_motion(X, i, src, j, dst, k):
    """``dst[k] = liMi⁻¹ · src[j]`` for a motion: ``(Rᵀ(v − p × ω), Rᵀ ω)``."""
    w0, w1, w2 = src[j, 3], src[j, 4], src[j, 5]
    c0, c1, c2 = _cross3(X[i, 9], X[i, 10], X[i, 11], w0, w1, w2)
    v0, v1, v2 = src[j, 0] - c0, src[j, 1] - c1, src[j, 2] - c2
    dst[k, 0] = X[i, 0] * v0 + X[i, 3] * v1 + X[i, 6] * v2
    dst[k, 1] = X[i, 1] * v0 + X[i, 4] * v1 + X[i, 7] * v2
    dst[k, 2] = X[i, 2] * v0 + X[i, 5] * v1 + X[i, 8] * v2
    dst[k, 3] = X[i, 0] * w0 + X[i, 3] * w1 + X[i, 6] * w2
    dst[k, 4] = X[i, 1] * w0 + X[i, 4] * w1 + X[i, 7] * w2
    dst[k, 5] = X[i, 2] * w0 + X[i, 5] * w1 + X[i, 8] * w2


@njit(cache=True, error_model="numpy", inline="always")
def _force_to_parent(X, i, f0, f1, f2, n0, n1, n2):
    """``liMi · (f, n)`` for a force: ``(R f, R n + p × R f)`` (a 6-tuple)."""
    g0 = X[i, 0] * f0 + X[i, 1] * f1 + X[i, 2] * f2
    g1 = X[i, 3] * f0 + X[i, 4] * f1 + X[i, 5] * f2
    g2 = X[i, 6] * f0 + X[i, 7] * f1 + X[i, 8] * f2
    c0, c1, c2 = _cross3(X[i, 9], X[i, 10], X[i, 11], g0, g1, g2)
    m0 = X[i, 0] * n0 + X[i, 1] * n1 + X[i, 2] * n2 + c0
    m1 = X[i, 3] * n0 + X[i, 4] * n1 + X[i, 5] * n2 + c1
    m2 = X[i, 6] * n0 + X[i, 7] * n1 + X[i, 8] * n2 + c2
    return g0, g1, g2, m0, m1, m2


@njit(cache=True, error_model="numpy", inline="always")
def _s_dot(km, i, F, k):
    """``S_iᵀ F[k]`` (a force's component along joint i's motion subspace)."""
    d = km.dof[i]
    if d >= 0:
        return km.jsign[i] * F[k, d]
    o = 3 if km.jtype[i] == REVOLUTE else 0
    return km.axis[i, 0] * F[k, o] + km.axis[i, 1] * F[k, o + 1] + km.axis[i, 2] * F[k, o + 2]


@njit(cache=True, error_model="numpy", inline="always")
def _add_joint_motion(km, i, qd, V, k):
    """``V[k] += S_i q̇_i``."""
    d = km.dof[i]
    if d >= 0:
        V[k, d] += km.jsign[i] * qd
    else:
        o = 3 if km.jtype[i] == REVOLUTE else 0
        V[k, o] += km.axis[i, 0] * qd
        V[k, o + 1] += km.axis[i, 1] * qd
        V[k, o + 2] += km.axis[i, 2] * qd


@njit(cache=True, error_model="numpy", inline="always")
def _bias_into(km, i, qd, V, C):
    """``C[i] = V[i] × (S_i q̇_i)``, the velocity-product acceleration of body i."""
    a0, a1, a2 = km.axis[i, 0] * qd, km.axis[i, 1] * qd, km.axis[i, 2] * qd
    w0, w1, w2 = V[i, 3], V[i, 4], V[i, 5]
    if km.jtype[i] == REVOLUTE:  # S q̇ = (0, a q̇): (v × a q̇, ω × a q̇)
        l0, l1, l2 = _cross3(V[i, 0], V[i, 1], V[i, 2], a0, a1, a2)
        r0, r1, r2 = _cross3(w0, w1, w2, a0, a1, a2)
    else:  # S q̇ = (a q̇, 0): (ω × a q̇, 0)
        l0, l1, l2 = _cross3(w0, w1, w2, a0, a1, a2)
        r0, r1, r2 = 0.0, 0.0, 0.0
    C[i, 0] = l0
    C[i, 1] = l1
    C[i, 2] = l2
    C[i, 3] = r0
    C[i, 4] = r1
    C[i, 5] = r2


@njit(cache=True, error_model="numpy", inline="always")
def _body_mul(km, b, s, v0, v1, v2, w0, w1, w2):
    """``s · I_b (v, ω) = s (m v − h × ω, h × v + I_o ω)`` (a 6-tuple)."""
    m = km.mass[b]
    h0, h1, h2 = km.hcom[b, 0], km.hcom[b, 1], km.hcom[b, 2]
    Io = km.inertia_o
    x0, x1, x2 = _cross3(h0, h1, h2, w0, w1, w2)
    y0, y1, y2 = _cross3(h0, h1, h2, v0, v1, v2)
    f0 = s * (m * v0 - x0)
    f1 = s * (m * v1 - x1)
    f2 = s * (m * v2 - x2)
    n0 = s * (Io[b, 0] * w0 + Io[b, 3] * w1 + Io[b, 4] * w2 + y0)
    n1 = s * (Io[b, 3] * w0 + Io[b, 1] * w1 + Io[b, 5] * w2 + y1)
    n2 = s * (Io[b, 4] * w0 + Io[b, 5] * w1 + Io[b, 2] * w2 + y2)
    return f0, f1, f2, n0, n1, n2


@njit(cache=True, error_model="numpy", inline="always")
def _sym(IA, i, r, c):
    """Entry (r, c) of the symmetric ``IA[i]`` from its upper triangle (the only one kept)."""
    return IA[i, r, c] if r <= c else IA[i, c, r]


@njit(cache=True, error_model="numpy", inline="always")
def _body_inertia_into(km, b, s, IA):
    """Upper triangle of ``IA[b] = s · [[m 1, −ĥ], [ĥ, I_o]]`` (body b in its joint frame)."""
    m = s * km.mass[b]
    h0, h1, h2 = s * km.hcom[b, 0], s * km.hcom[b, 1], s * km.hcom[b, 2]
    Io = km.inertia_o
    IA[b, 0, 0] = m
    IA[b, 0, 1] = 0.0
    IA[b, 0, 2] = 0.0
    IA[b, 1, 1] = m
    IA[b, 1, 2] = 0.0
    IA[b, 2, 2] = m
    # B = −ĥ (upper right block)
    IA[b, 0, 3] = 0.0
    IA[b, 0, 4] = h2
    IA[b, 0, 5] = -h1
    IA[b, 1, 3] = -h2
    IA[b, 1, 4] = 0.0
    IA[b, 1, 5] = h0
    IA[b, 2, 3] = h1
    IA[b, 2, 4] = -h0
    IA[b, 2, 5] = 0.0
    IA[b, 3, 3] = s * Io[b, 0]
    IA[b, 4, 4] = s * Io[b, 1]
    IA[b, 5, 5] = s * Io[b, 2]
    IA[b, 3, 4] = s * Io[b, 3]
    IA[b, 3, 5] = s * Io[b, 4]
    IA[b, 4, 5] = s * Io[b, 5]


@njit(cache=True, error_model="numpy", inline="always")
def _rot_sym(r00, r01, r02, r10, r11, r12, r20, r21, r22, a00, a01, a02, a11, a12, a22):
    """Upper triangle ``(y00, y01, y02, y11, y12, y22)`` of ``R A Rᵀ`` for a symmetric A."""
    t00 = a00 * r00 + a01 * r01 + a02 * r02
    t01 = a00 * r10 + a01 * r11 + a02 * r12
    t02 = a00 * r20 + a01 * r21 + a02 * r22
    t10 = a01 * r00 + a11 * r01 + a12 * r02
    t11 = a01 * r10 + a11 * r11 + a12 * r12
    t12 = a01 * r20 + a11 * r21 + a12 * r22
    t20 = a02 * r00 + a12 * r01 + a22 * r02
    t21 = a02 * r10 + a12 * r11 + a22 * r12
    t22 = a02 * r20 + a12 * r21 + a22 * r22
    return (r00 * t00 + r01 * t10 + r02 * t20, r00 * t01 + r01 * t11 + r02 * t21,
            r00 * t02 + r01 * t12 + r02 * t22, r10 * t01 + r11 * t11 + r12 * t21,
            r10 * t02 + r11 * t12 + r12 * t22, r20 * t02 + r21 * t12 + r22 * t22)


@njit(cache=True, error_model="numpy", inline="always")
def _rot_full(r00, r01, r02, r10, r11, r12, r20, r21, r22,
              b00, b01, b02, b10, b11, b12, b20, b21, b22):
    """``R B Rᵀ`` (row-major 9-tuple) for a general 3×3 B."""
    t00 = b00 * r00 + b01 * r01 + b02 * r02
    t01 = b00 * r10 + b01 * r11 + b02 * r12
    t02 = b00 * r20 + b01 * r21 + b02 * r22
    t10 = b10 * r00 + b11 * r01 + b12 * r02
    t11 = b10 * r10 + b11 * r11 + b12 * r12
    t12 = b10 * r20 + b11 * r21 + b12 * r22
    t20 = b20 * r00 + b21 * r01 + b22 * r02
    t21 = b20 * r10 + b21 * r11 + b22 * r12
    t22 = b20 * r20 + b21 * r21 + b22 * r22
    return (r00 * t00 + r01 * t10 + r02 * t20, r00 * t01 + r01 * t11 + r02 * t21,
            r00 * t02 + r01 * t12 + r02 * t22,
            r10 * t00 + r11 * t10 + r12 * t20, r10 * t01 + r11 * t11 + r12 * t21,
            r10 * t02 + r11 * t12 + r12 * t22,
            r20 * t00 + r21 * t10 + r22 * t20, r20 * t01 + r21 * t11 + r22 * t21,
            r20 * t02 + r21 * t12 + r22 * t22)


@njit(cache=True, error_model="numpy", inline="always")
def _inertia_to_parent(X, IA, i, pa):
    """``IA[pa] += X* IA[i] X⁻¹`` (upper triangles) for the placement ``X[i] = (R, p)``::

        A' = R A Rᵀ,  B₁ = R B Rᵀ,  B' = B₁ − A' p̂,  C' = R C Rᵀ + p̂B₁ + (p̂B₁)ᵀ − p̂ A' p̂

    on scalars: about 200 multiplications instead of two 6×6×6 products.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4],
                                                   X[i, 5], X[i, 6], X[i, 7], X[i, 8])
    p0, p1, p2 = X[i, 9], X[i, 10], X[i, 11]
    A00, A01, A02, A11, A12, A22 = _rot_sym(
        r00, r01, r02, r10, r11, r12, r20, r21, r22,
        IA[i, 0, 0], IA[i, 0, 1], IA[i, 0, 2], IA[i, 1, 1], IA[i, 1, 2], IA[i, 2, 2])
    C00, C01, C02, C11, C12, C22 = _rot_sym(
        r00, r01, r02, r10, r11, r12, r20, r21, r22,
        IA[i, 3, 3], IA[i, 3, 4], IA[i, 3, 5], IA[i, 4, 4], IA[i, 4, 5], IA[i, 5, 5])
    B00, B01, B02, B10, B11, B12, B20, B21, B22 = _rot_full(
        r00, r01, r02, r10, r11, r12, r20, r21, r22,
        IA[i, 0, 3], IA[i, 0, 4], IA[i, 0, 5], IA[i, 1, 3], IA[i, 1, 4], IA[i, 1, 5],
        IA[i, 2, 3], IA[i, 2, 4], IA[i, 2, 5])
    # Q = A' p̂: row r is (row r of A') × p
    Q00, Q01, Q02 = _cross3(A00, A01, A02, p0, p1, p2)
    Q10, Q11, Q12 = _cross3(A01, A11, A12, p0, p1, p2)
    Q20, Q21, Q22 = _cross3(A02, A12, A22, p0, p1, p2)
    # G = p̂ B₁ (columns p × B₁[:, c]); H = p̂ Q (symmetric: upper entries only)
    G00, G10, G20 = _cross3(p0, p1, p2, B00, B10, B20)
    G01, G11, G21 = _cross3(p0, p1, p2, B01, B11, B21)
    G02, G12, G22 = _cross3(p0, p1, p2, B02, B12, B22)
    H00 = p1 * Q20 - p2 * Q10
    H01 = p1 * Q21 - p2 * Q11
    H02 = p1 * Q22 - p2 * Q12
    H11 = p2 * Q01 - p0 * Q21
    H12 = p2 * Q02 - p0 * Q22
    H22 = p0 * Q12 - p1 * Q02
    IA[pa, 0, 0] += A00
    IA[pa, 0, 1] += A01
    IA[pa, 0, 2] += A02
    IA[pa, 1, 1] += A11
    IA[pa, 1, 2] += A12
    IA[pa, 2, 2] += A22
    IA[pa, 0, 3] += B00 - Q00
    IA[pa, 0, 4] += B01 - Q01
    IA[pa, 0, 5] += B02 - Q02
    IA[pa, 1, 3] += B10 - Q10
    IA[pa, 1, 4] += B11 - Q11
    IA[pa, 1, 5] += B12 - Q12
    IA[pa, 2, 3] += B20 - Q20
    IA[pa, 2, 4] += B21 - Q21
    IA[pa, 2, 5] += B22 - Q22
    IA[pa, 3, 3] += C00 + 2.0 * G00 - H00
    IA[pa, 3, 4] += C01 + G01 + G10 - H01
    IA[pa, 3, 5] += C02 + G02 + G20 - H02
    IA[pa, 4, 4] += C11 + 2.0 * G11 - H11
    IA[pa, 4, 5] += C12 + G12 + G21 - H12
    IA[pa, 5, 5] += C22 + 2.0 * G22 - H22


@njit(cache=True, error_model="numpy", inline="always")
def _inertia_times_s(km, i, IA, U, k):
    """``U[k] = IA[i] S_i`` (a signed column for an aligned joint)."""
    d = km.dof[i]
    if d >= 0:
        sg = km.jsign[i]
        for r in range(6):
            U[k, r] = sg * _sym(IA, i, r, d)
    else:
        o = 3 if km.jtype[i] == REVOLUTE else 0
        a0, a1, a2 = km.axis[i, 0], km.axis[i, 1], km.axis[i, 2]
        for r in range(6):
            U[k, r] = (a0 * _sym(IA, i, r, o) + a1 * _sym(IA, i, r, o + 1)
                       + a2 * _sym(IA, i, r, o + 2))


# ----------------------------------------------------------------------------------------------
# products of derivative sequences (the jet recursion; the inertia about the centre of mass)


@njit(cache=True, error_model="numpy")
def _cross_motion_add(a, b, scale, out):
    """out += scale · (a × b) for motions a, b."""
    l0, l1, l2 = _cross3(a[3], a[4], a[5], b[0], b[1], b[2])
    m0, m1, m2 = _cross3(a[0], a[1], a[2], b[3], b[4], b[5])
    w0, w1, w2 = _cross3(a[3], a[4], a[5], b[3], b[4], b[5])
    out[0] += scale * (l0 + m0)
    out[1] += scale * (l1 + m1)
    out[2] += scale * (l2 + m2)
    out[3] += scale * w0
    out[4] += scale * w1
    out[5] += scale * w2


@njit(cache=True, error_model="numpy")
def _cross_force_add(a, f, scale, out):
    """out += scale · (a ×* f) for a motion a and a force f."""
    l0, l1, l2 = _cross3(a[3], a[4], a[5], f[0], f[1], f[2])
    n0, n1, n2 = _cross3(a[3], a[4], a[5], f[3], f[4], f[5])
    m0, m1, m2 = _cross3(a[0], a[1], a[2], f[0], f[1], f[2])
    out[0] += scale * l0
    out[1] += scale * l1
    out[2] += scale * l2
    out[3] += scale * (n0 + m0)
    out[4] += scale * (n1 + m1)
    out[5] += scale * (n2 + m2)


@njit(cache=True, error_model="numpy")
def _inertia_mul(km, b, v, out):
    """out = I_b · v (unscaled body inertia)."""
    m = km.mass[b]
    c = km.lever[b]
    I = km.inertia[b]
    x0, x1, x2 = _cross3(c[0], c[1], c[2], v[3], v[4], v[5])
    f0 = m * (v[0] - x0)
    f1 = m * (v[1] - x1)
    f2 = m * (v[2] - x2)
    y0, y1, y2 = _cross3(c[0], c[1], c[2], f0, f1, f2)
    out[0] = f0
    out[1] = f1
    out[2] = f2
    out[3] = I[0, 0] * v[3] + I[0, 1] * v[4] + I[0, 2] * v[5] + y0
    out[4] = I[1, 0] * v[3] + I[1, 1] * v[4] + I[1, 2] * v[5] + y1
    out[5] = I[2, 0] * v[3] + I[2, 1] * v[4] + I[2, 2] * v[5] + y2


@njit(cache=True, error_model="numpy")
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


# ----------------------------------------------------------------------------------------------
# the jet recursion's placement and transforms on (R, p)
#
# The jet recursion (flexjoint._kernels.jets) keeps its own placement, written as Rodrigues'
# rotation about S's axis times the fixed placement for every joint, and its own transforms on
# (R, p) arrays. The per-call kernels' placement above rotates two columns for an axis-aligned
# joint instead, which is the same rotation to rounding but not to the bit: with it the jets of
# the panda (fingers locked) move by 3.6e-14 N·m (of 200) and of an 8-joint spatial chain by
# 2.3e-12 (of 2.2e3), so the flatness map, Γ̂ and ξ of those arms would change. Until such a
# change of numbers is wanted, the jets keep these.


@njit(cache=True, error_model="numpy")
def _joint_placement(km, i, qi, R, p):
    """liMi(q_i) into R (3, 3), p (3,)."""
    R0 = km.plac_R[i]
    p0 = km.plac_p[i]
    if km.jtype[i] == REVOLUTE:
        RJ00, RJ01, RJ02, RJ10, RJ11, RJ12, RJ20, RJ21, RJ22 = _rodrigues(
            km.S[i, 3], km.S[i, 4], km.S[i, 5], qi)
        for r in range(3):
            a0, a1, a2 = R0[r, 0], R0[r, 1], R0[r, 2]
            R[r, 0] = a0 * RJ00 + a1 * RJ10 + a2 * RJ20
            R[r, 1] = a0 * RJ01 + a1 * RJ11 + a2 * RJ21
            R[r, 2] = a0 * RJ02 + a1 * RJ12 + a2 * RJ22
            p[r] = p0[r]
    else:
        for r in range(3):
            R[r, 0] = R0[r, 0]
            R[r, 1] = R0[r, 1]
            R[r, 2] = R0[r, 2]
            p[r] = p0[r] + qi * (R0[r, 0] * km.S[i, 0] + R0[r, 1] * km.S[i, 1] + R0[r, 2] * km.S[i, 2])

@njit(cache=True, error_model="numpy")
def _act_inv_motion(R, p, m, out):
    """out = M⁻¹·m for a motion: (Rᵀ(v − p × ω), Rᵀ ω)."""
    w0, w1, w2 = m[3], m[4], m[5]
    c0, c1, c2 = _cross3(p[0], p[1], p[2], w0, w1, w2)
    v0, v1, v2 = m[0] - c0, m[1] - c1, m[2] - c2
    for r in range(3):
        out[r] = R[0, r] * v0 + R[1, r] * v1 + R[2, r] * v2
        out[3 + r] = R[0, r] * w0 + R[1, r] * w1 + R[2, r] * w2

@njit(cache=True, error_model="numpy")
def _act_motion(R, p, m, out):
    """out = M·m for a motion: (R v + p × R ω, R ω)."""
    w0 = R[0, 0] * m[3] + R[0, 1] * m[4] + R[0, 2] * m[5]
    w1 = R[1, 0] * m[3] + R[1, 1] * m[4] + R[1, 2] * m[5]
    w2 = R[2, 0] * m[3] + R[2, 1] * m[4] + R[2, 2] * m[5]
    c0, c1, c2 = _cross3(p[0], p[1], p[2], w0, w1, w2)
    out[0] = R[0, 0] * m[0] + R[0, 1] * m[1] + R[0, 2] * m[2] + c0
    out[1] = R[1, 0] * m[0] + R[1, 1] * m[1] + R[1, 2] * m[2] + c1
    out[2] = R[2, 0] * m[0] + R[2, 1] * m[1] + R[2, 2] * m[2] + c2
    out[3] = w0
    out[4] = w1
    out[5] = w2

@njit(cache=True, error_model="numpy")
def _act_force_add(R, p, f, out):
    """out += M·f for a force: (R f, R n + p × R f)."""
    Rf0 = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    Rf1 = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    Rf2 = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    c0, c1, c2 = _cross3(p[0], p[1], p[2], Rf0, Rf1, Rf2)
    out[0] += Rf0
    out[1] += Rf1
    out[2] += Rf2
    out[3] += R[0, 0] * f[3] + R[0, 1] * f[4] + R[0, 2] * f[5] + c0
    out[4] += R[1, 0] * f[3] + R[1, 1] * f[4] + R[1, 2] * f[5] + c1
    out[5] += R[2, 0] * f[3] + R[2, 1] * f[4] + R[2, 2] * f[5] + c2
