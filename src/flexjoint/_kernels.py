"""Compiled (numba) link-side kernels on a packed, immutable :class:`KernelModel`.

These kernels mirror the Pinocchio algorithms the public API calls (RNEA, CRBA, ABA) so that the
per-sample flatness map and the fixed-step closed loop run without Python overhead; the tests
cross-check every kernel against Pinocchio (or the closed forms) on fresh data.

Conventions (Pinocchio's): spatial motion ``(v, ω)`` and force ``(f, n)`` are 6-vectors, linear
part first, expressed in the body (joint) frame; the placement ``liMi = (R, p)`` maps child-frame
coordinates to the parent frame; a body inertia is ``(m, c, I_c)`` with the rotational inertia
``I_c`` about the centre of mass ``c``. Gravity enters as the fictitious base acceleration
``a_0 = −g``.

Jets are *derivative-form*: ``jets[k]`` is the k-th time derivative at one instant.

The higher-order Newton–Euler recursion (:func:`id_jets`) propagates the time derivatives of the
body twists through the chain with the identities (ω_p = X_placement S q̇ is a constant direction
in the parent frame for a 1-dof joint, ω = S q̇ in the child frame)::

    d/dt (ⁱX_p u) = ⁱX_p (u̇ − ω_p × u)          motion, parent → child
    d/dt (ᵖX_i* g) = ᵖX_i* (ġ + ω ×* g)          force, child → parent

so every derivative of a transformed quantity is the transform of a sequence computed in one frame
by Leibniz products: O(n K²) for K derivatives, exact, no finite differences. The base's
fictitious acceleration ``−g`` is exact for every derivative (a uniformly accelerated base frame
is equivalent to gravity at all times), so the base jets are ``(0, −g, 0, …)``. Each body's
inertia may carry a time-varying scale ``s_b(t)`` (mass and rotational inertia together); the
body force is linear in it, so its jets enter by one more Leibniz product.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

#: Kernel kinds.
CHAIN, PRINTED, PHYSICAL = 0, 1, 2
REVOLUTE, PRISMATIC = 0, 1


class KernelModel(NamedTuple):
    """Packed link-side model for the compiled kernels (all float64/int64 arrays).

    Attributes
    ----------
    kind : int
        ``CHAIN`` (Pinocchio model), ``PRINTED`` (the paper's Section 4 M, C, G as printed),
        ``PHYSICAL`` (the physical two-link in closed form).
    parent : (n,) int64
        Parent joint index, ``-1`` for a joint on the base (chain only).
    jtype : (n,) int64
        ``REVOLUTE`` or ``PRISMATIC``.
    S : (n, 6)
        Motion subspace in the joint frame, ``(v, ω)``.
    plac_R, plac_p : (n, 3, 3), (n, 3)
        Joint placement in the parent joint frame.
    mass, lever, inertia : (nb,), (nb, 3), (nb, 3, 3)
        Body inertias [kg], [m], [kg·m²] (about the centre of mass).
    gravity : (3,)
        Gravity vector in the base frame [m/s²].
    cf : (5,)
        Closed-form parameters ``(m1, m2, l1, l2, g)`` (closed forms only).
    """

    kind: int
    parent: np.ndarray
    jtype: np.ndarray
    S: np.ndarray
    plac_R: np.ndarray
    plac_p: np.ndarray
    mass: np.ndarray
    lever: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray
    cf: np.ndarray


def pack_pinocchio(model) -> KernelModel:
    """Pack a fixed-base Pinocchio model of 1-dof revolute/prismatic joints.

    Parameters
    ----------
    model : pinocchio.Model
        Model with ``nq == nv == njoints − 1`` (checked by the caller, :mod:`flexjoint.links`).
    """
    import pinocchio as pin

    n = model.njoints - 1
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    parent = np.empty(n, np.int64)
    jtype = np.empty(n, np.int64)
    S = np.zeros((n, 6))
    R = np.zeros((n, 3, 3))
    p = np.zeros((n, 3))
    mass = np.zeros(n)
    lever = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for i in range(1, model.njoints):
        k = i - 1
        parent[k] = model.parents[i] - 1
        s = np.array(data.joints[i].S, dtype=float).ravel()
        S[k] = s
        jtype[k] = REVOLUTE if np.linalg.norm(s[3:]) > 0.5 else PRISMATIC
        pl = model.jointPlacements[i]
        R[k] = pl.rotation
        p[k] = pl.translation
        Y = model.inertias[i]
        mass[k] = Y.mass
        lever[k] = Y.lever
        inertia[k] = Y.inertia
    return KernelModel(
        CHAIN, parent, jtype, S, R, p, mass, lever, inertia,
        np.array(model.gravity.linear, dtype=float), np.zeros(5),
    )


def closed_form_model(kind: str, params: dict) -> KernelModel:
    """Pack a closed-form two-link (``"paper-printed"`` or ``"two-link-physical"``)."""
    code = {"paper-printed": PRINTED, "two-link-physical": PHYSICAL}[kind]
    cf = np.array([params["m1"], params["m2"], params["l1"], params["l2"], params["g"]], float)
    z2 = np.zeros(2, np.int64)
    return KernelModel(
        code, np.array([-1, 0], np.int64), z2, np.zeros((2, 6)), np.zeros((2, 3, 3)),
        np.zeros((2, 3)), cf[:2].copy(), np.zeros((2, 3)), np.zeros((2, 3, 3)),
        np.array([0.0, 0.0, -cf[4]]), cf,
    )


# ----------------------------------------------------------------------------------------------
# small spatial algebra (6-vectors, linear part first)


@njit(cache=True, inline="always")
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _joint_placement(km, i, qi, R, p):
    """liMi(q_i) into R (3, 3), p (3,)."""
    R0 = km.plac_R[i]
    p0 = km.plac_p[i]
    if km.jtype[i] == REVOLUTE:
        ax, ay, az = km.S[i, 3], km.S[i, 4], km.S[i, 5]
        s = np.sin(qi)
        c1 = 1.0 - np.cos(qi)
        # Rodrigues: RJ = I + s [a]x + (1 - c) [a]x^2
        RJ00 = 1.0 + c1 * (ax * ax - 1.0)
        RJ11 = 1.0 + c1 * (ay * ay - 1.0)
        RJ22 = 1.0 + c1 * (az * az - 1.0)
        RJ01 = -s * az + c1 * ax * ay
        RJ10 = s * az + c1 * ax * ay
        RJ02 = s * ay + c1 * ax * az
        RJ20 = -s * ay + c1 * ax * az
        RJ12 = -s * ax + c1 * ay * az
        RJ21 = s * ax + c1 * ay * az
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


@njit(cache=True)
def _act_inv_motion(R, p, m, out):
    """out = M⁻¹·m for a motion: (Rᵀ(v − p × ω), Rᵀ ω)."""
    w0, w1, w2 = m[3], m[4], m[5]
    c0, c1, c2 = _cross3(p[0], p[1], p[2], w0, w1, w2)
    v0, v1, v2 = m[0] - c0, m[1] - c1, m[2] - c2
    for r in range(3):
        out[r] = R[0, r] * v0 + R[1, r] * v1 + R[2, r] * v2
        out[3 + r] = R[0, r] * w0 + R[1, r] * w1 + R[2, r] * w2


@njit(cache=True)
def _act_motion(R, p, m, out):
    """out = M·m for a motion: (R v + p × R ω, R ω)."""
    Rw = np.empty(3)
    for r in range(3):
        Rw[r] = R[r, 0] * m[3] + R[r, 1] * m[4] + R[r, 2] * m[5]
    c0, c1, c2 = _cross3(p[0], p[1], p[2], Rw[0], Rw[1], Rw[2])
    cc = (c0, c1, c2)
    for r in range(3):
        out[r] = R[r, 0] * m[0] + R[r, 1] * m[1] + R[r, 2] * m[2] + cc[r]
        out[3 + r] = Rw[r]


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def _binom(k, r):
    out = 1.0
    for j in range(1, r + 1):
        out = out * (k - r + j) / j
    return out


@njit(cache=True)
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


# ----------------------------------------------------------------------------------------------
# chain: higher-order RNEA


@njit(cache=True)
def _chain_id_jets(km, qj, sj, grav, out):
    """Time derivatives 0..K of ID along the jets ``qj`` (K+3, n); ``sj`` (K+1, nb)."""
    n = km.parent.shape[0]
    K = qj.shape[0] - 3
    V = np.zeros((n, K + 2, 6))
    F = np.zeros((n, K + 1, 6))
    Rs = np.empty((n, 3, 3))
    ps = np.empty((n, 3))
    u = np.zeros((K + 2, 6))
    mnew = np.zeros((K + 2, 6))
    Sp = np.empty(6)
    w = np.empty(6)
    tmp = np.empty(6)
    Iv = np.empty((K + 2, 6))
    ft = np.zeros((K + 1, 6))
    for i in range(n):
        _joint_placement(km, i, qj[0, i], Rs[i], ps[i])
        pa = km.parent[i]
        u[:, :] = 0.0
        if pa < 0:
            if grav:
                u[1, 0] = -km.gravity[0]
                u[1, 1] = -km.gravity[1]
                u[1, 2] = -km.gravity[2]
        else:
            u[:, :] = V[pa]
        _act_motion(km.plac_R[i], km.plac_p[i], km.S[i], Sp)
        for j in range(K + 2):
            _act_inv_motion(Rs[i], ps[i], u[0], tmp)
            for c in range(6):
                V[i, j, c] = tmp[c] + km.S[i, c] * qj[j + 1, i]
            if j == K + 1:
                break
            for k in range(K + 1 - j):
                for c in range(6):
                    mnew[k, c] = u[k + 1, c]
                for r in range(k + 1):
                    for c in range(6):
                        w[c] = Sp[c] * qj[r + 1, i]
                    _cross_motion_add(w, u[k - r], -_binom(k, r), mnew[k])
            for k in range(K + 1 - j):
                u[k, :] = mnew[k, :]
        # body force jets, unscaled then scaled
        for k in range(K + 2):
            _inertia_mul(km, i, V[i, k], Iv[k])
        for k in range(K + 1):
            for c in range(6):
                ft[k, c] = Iv[k + 1, c]
            for r in range(k + 1):
                _cross_force_add(V[i, r], Iv[k - r], _binom(k, r), ft[k])
        for k in range(K + 1):
            for r in range(k + 1):
                b = _binom(k, r) * sj[r, i]
                for c in range(6):
                    F[i, k, c] += b * ft[k - r, c]
    h = np.zeros((K + 1, 6))
    hn = np.zeros((K + 1, 6))
    for i in range(n - 1, -1, -1):
        for k in range(K + 1):
            out[k, i] = _dot6(km.S[i], F[i, k])
        pa = km.parent[i]
        if pa < 0:
            continue
        h[:, :] = F[i]
        for j in range(K + 1):
            _act_force_add(Rs[i], ps[i], h[0], F[pa, j])
            if j == K:
                break
            for k in range(K - j):
                for c in range(6):
                    hn[k, c] = h[k + 1, c]
                for r in range(k + 1):
                    for c in range(6):
                        w[c] = km.S[i, c] * qj[r + 1, i]
                    _cross_force_add(w, h[k - r], _binom(k, r), hn[k])
            for k in range(K - j):
                h[k, :] = hn[k, :]


# ----------------------------------------------------------------------------------------------
# closed forms with derivative-jet arithmetic


@njit(cache=True)
def _jmul(a, b, out):
    K = out.shape[0] - 1
    for k in range(K + 1):
        acc = 0.0
        for r in range(k + 1):
            acc += _binom(k, r) * a[r] * b[k - r]
        out[k] = acc


@njit(cache=True)
def _jsincos(x, s, c):
    K = s.shape[0] - 1
    s[0] = np.sin(x[0])
    c[0] = np.cos(x[0])
    for k in range(1, K + 1):
        a = 0.0
        b = 0.0
        for j in range(k):
            bn = _binom(k - 1, j)
            a += bn * c[j] * x[k - j]
            b -= bn * s[j] * x[k - j]
        s[k] = a
        c[k] = b


@njit(cache=True)
def _closed_id_jets(km, qj, sj, grav, out):
    K = qj.shape[0] - 3
    m1, m2, l1, l2, g = km.cf[0], km.cf[1], km.cf[2], km.cf[3], km.cf[4]
    gc = 1.0  # the printed G1 = −(m1+m2) l1² (no g) belongs to G too
    if not grav:
        g = 0.0
        gc = 0.0
    L = K + 1
    q1 = qj[:L, 0].copy()
    q2 = qj[:L, 1].copy()
    v1 = qj[1 : L + 1, 0].copy()
    v2 = qj[1 : L + 1, 1].copy()
    a1 = qj[2 : L + 2, 0].copy()
    a2 = qj[2 : L + 2, 1].copy()
    A1 = np.zeros(L)
    A2 = np.zeros(L)
    B1 = np.zeros(L)
    B2 = np.zeros(L)
    t1 = np.zeros(L)
    t2 = np.zeros(L)
    s = np.zeros(L)
    c = np.zeros(L)
    if km.kind == PRINTED:
        # m1 terms: A1 = l1² a1 + l1 l2 c12 a2 − l1², A2 = l1 l2 c12 a1
        # m2 terms: B1 = l1² a1 − l1 l2 S21 v2² − l1², B2 = l2² a2 − l1 l2 S21 v1² − l2 g sin q2
        # (G1 = −(m1+m2) l1² as printed: a constant with no g, always present)
        _jsincos(q1 - q2, s, c)  # c = cos(q1−q2), −s = sin(q2−q1)
        _jmul(c, a2, t1)
        _jmul(c, a1, t2)
        for k in range(L):
            A1[k] = l1 * l1 * a1[k] + l1 * l2 * t1[k]
            A2[k] = l1 * l2 * t2[k]
        A1[0] -= gc * l1 * l1
        _jmul(v2, v2, t1)
        _jmul(s, t1, t2)  # sin(q1−q2) v2²
        for k in range(L):
            B1[k] = l1 * l1 * a1[k] + l1 * l2 * t2[k]
        B1[0] -= gc * l1 * l1
        _jmul(v1, v1, t1)
        _jmul(s, t1, t2)  # sin(q1−q2) v1²
        _jsincos(q2, s, c)
        for k in range(L):
            B2[k] = l2 * l2 * a2[k] + l1 * l2 * t2[k] - l2 * g * s[k]
    else:
        # physical two-link, angles from the horizontal, relative
        _jsincos(q1, s, c)
        for k in range(L):
            A1[k] = l1 * l1 * a1[k] + g * l1 * c[k]
            B1[k] = g * l1 * c[k]
        c12 = np.zeros(L)
        s12 = np.zeros(L)
        _jsincos(q1 + q2, s12, c12)
        s2 = np.zeros(L)
        c2 = np.zeros(L)
        _jsincos(q2, s2, c2)
        for k in range(L):
            B1[k] += (l1 * l1 + l2 * l2) * a1[k] + l2 * l2 * a2[k] + g * l2 * c12[k]
            B2[k] = l2 * l2 * (a1[k] + a2[k]) + g * l2 * c12[k]
        _jmul(c2, a1, t1)
        _jmul(c2, a2, t2)
        for k in range(L):
            B1[k] += l1 * l2 * (2.0 * t1[k] + t2[k])
            B2[k] += l1 * l2 * t1[k]
        w = np.zeros(L)
        for k in range(L):
            w[k] = 2.0 * v1[k] + v2[k]
        _jmul(w, v2, t1)  # 2 v1 v2 + v2²
        _jmul(s2, t1, t2)
        for k in range(L):
            B1[k] -= l1 * l2 * t2[k]
        _jmul(v1, v1, t1)
        _jmul(s2, t1, t2)
        for k in range(L):
            B2[k] += l1 * l2 * t2[k]
    s1j = sj[:L, 0].copy()
    s2j = sj[:L, 1].copy()
    _jmul(s1j, A1, t1)
    _jmul(s2j, B1, t2)
    for k in range(L):
        out[k, 0] = m1 * t1[k] + m2 * t2[k]
    _jmul(s1j, A2, t1)
    _jmul(s2j, B2, t2)
    for k in range(L):
        out[k, 1] = m1 * t1[k] + m2 * t2[k]


@njit(cache=True)
def id_jets(km, qj, sj, grav=True):
    """Time derivatives of the link-side inverse dynamics along a trajectory.

    Parameters
    ----------
    qj : (K+3, n)
        Jets of q: ``q, q̇, …, q^(K+2)``.
    sj : (K+1, nb)
        Jets of the per-body mass scale.
    grav : bool
        Include gravity.

    Returns
    -------
    (K+1, n)
        ``ID, d/dt ID, …, d^K/dt^K ID`` [N·m or N], with ``ID = M q̈ + C q̇ + G``.
    """
    out = np.zeros((qj.shape[0] - 2, qj.shape[1]))
    if km.kind == CHAIN:
        _chain_id_jets(km, qj, sj, grav, out)
    else:
        _closed_id_jets(km, qj, sj, grav, out)
    return out


@njit(cache=True)
def rnea(km, q, v, a, s, grav=True):
    """``M(q) a + C(q, v) v + G(q)`` with body mass scales ``s`` (nb,)."""
    n = q.shape[0]
    qj = np.empty((3, n))
    qj[0] = q
    qj[1] = v
    qj[2] = a
    sj = np.empty((1, s.shape[0]))
    sj[0] = s
    return id_jets(km, qj, sj, grav)[0]


# ----------------------------------------------------------------------------------------------
# CRBA and ABA


@njit(cache=True)
def _spatial_inertia(km, b, scale, out):
    """6×6 spatial inertia of body b (scaled), (linear, angular) ordering:
    ``[[m I, −m ĉ], [m ĉ, I_c − m ĉ ĉ]]``."""
    m = km.mass[b] * scale
    c0, c1, c2 = km.lever[b, 0], km.lever[b, 1], km.lever[b, 2]
    I = km.inertia[b]
    out[:, :] = 0.0
    out[0, 0] = m
    out[1, 1] = m
    out[2, 2] = m
    # m ĉ in the lower-left block, −m ĉ in the upper-right
    out[3, 1] = -m * c2
    out[3, 2] = m * c1
    out[4, 0] = m * c2
    out[4, 2] = -m * c0
    out[5, 0] = -m * c1
    out[5, 1] = m * c0
    for r in range(3):
        for k in range(3):
            out[k, 3 + r] = out[3 + r, k]
    # I_c − m ĉĉ = I_c + m (|c|² I − c cᵀ)
    cc = c0 * c0 + c1 * c1 + c2 * c2
    cv = (c0, c1, c2)
    for r in range(3):
        for k in range(3):
            val = scale * I[r, k] - m * cv[r] * cv[k]
            if r == k:
                val += m * cc
            out[3 + r, 3 + k] = val


@njit(cache=True)
def _closed_mass_matrix(km, q, s):
    m1, m2, l1, l2 = km.cf[0] * s[0], km.cf[1] * s[1], km.cf[2], km.cf[3]
    M = np.empty((2, 2))
    if km.kind == PRINTED:
        M[0, 0] = (m1 + m2) * l1 * l1
        M[0, 1] = m1 * l1 * l2 * np.cos(q[0] - q[1])
        M[1, 1] = m2 * l2 * l2
    else:
        c2 = np.cos(q[1])
        M[0, 0] = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2)
        M[0, 1] = m2 * (l2 * l2 + l1 * l2 * c2)
        M[1, 1] = m2 * l2 * l2
    M[1, 0] = M[0, 1]
    return M


@njit(cache=True)
def _matvec6(A, x, out):
    for r in range(6):
        acc = 0.0
        for c in range(6):
            acc += A[r, c] * x[c]
        out[r] = acc


@njit(cache=True)
def _transform_inertia_add(R, p, Ia, out, W):
    """out += X* Ia X⁻¹ for the placement (R, p) (child inertia into the parent frame).

    X* Ia X⁻¹ = Xf Ia Xfᵀ with the force action Xf = [[R, 0], [p̂R, R]]; W is (2, 6, 6) scratch.
    """
    Xf = W[0]
    T = W[1]
    Xf[:, :] = 0.0
    for r in range(3):
        for k in range(3):
            Xf[r, k] = R[r, k]
            Xf[3 + r, 3 + k] = R[r, k]
    for k in range(3):
        c0, c1, c2 = _cross3(p[0], p[1], p[2], R[0, k], R[1, k], R[2, k])
        Xf[3, k] = c0
        Xf[4, k] = c1
        Xf[5, k] = c2
    for r in range(6):
        for c in range(6):
            acc = 0.0
            for j in range(6):
                acc += Xf[r, j] * Ia[j, c]
            T[r, c] = acc
    for r in range(6):
        for c in range(r, 6):
            acc = 0.0
            for j in range(6):
                acc += T[r, j] * Xf[c, j]
            out[r, c] += acc
            if c != r:
                out[c, r] += acc


@njit(cache=True)
def crba(km, q, s):
    """Joint-space inertia matrix M(q) (n, n), symmetric, with body mass scales ``s``."""
    if km.kind != CHAIN:
        return _closed_mass_matrix(km, q, s)
    n = q.shape[0]
    Rs = np.empty((n, 3, 3))
    ps = np.empty((n, 3))
    Ic = np.empty((n, 6, 6))
    W = np.empty((2, 6, 6))
    for i in range(n):
        _joint_placement(km, i, q[i], Rs[i], ps[i])
        _spatial_inertia(km, i, s[i], Ic[i])
    for i in range(n - 1, -1, -1):
        pa = km.parent[i]
        if pa >= 0:
            _transform_inertia_add(Rs[i], ps[i], Ic[i], Ic[pa], W)
    M = np.zeros((n, n))
    F = np.empty(6)
    G = np.empty(6)
    for i in range(n):
        _matvec6(Ic[i], km.S[i], F)
        M[i, i] = _dot6(km.S[i], F)
        j = i
        while km.parent[j] >= 0:
            G[:] = 0.0
            _act_force_add(Rs[j], ps[j], F, G)
            F[:] = G
            j = km.parent[j]
            M[i, j] = _dot6(km.S[j], F)
            M[j, i] = M[i, j]
    return M


@njit(cache=True)
def aba_workspace(n):
    """Scratch arrays for :func:`aba_into` (allocate once, reuse every call)."""
    return (np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6)), np.empty((n, 6)),
            np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty(n), np.empty(n),
            np.empty((n, 6)), np.empty((8, 6)), np.empty((4, 6, 6)))


@njit(cache=True)
def aba(km, q, v, tau, s, grav=True):
    """Link-side forward dynamics q̈ = M⁻¹(τ − C v − G), O(n) for chains (ABA)."""
    out = np.empty(q.shape[0])
    aba_into(km, q, v, tau, s, grav, aba_workspace(q.shape[0]), out)
    return out


@njit(cache=True)
def aba_into(km, q, v, tau, s, grav, ws, qdd):
    """:func:`aba` into ``qdd`` with the scratch ``ws`` from :func:`aba_workspace`."""
    n = q.shape[0]
    if km.kind != CHAIN:
        M = _closed_mass_matrix(km, q, s)
        b = rnea(km, q, v, np.zeros(n), s, grav)
        r0 = tau[0] - b[0]
        r1 = tau[1] - b[1]
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        qdd[0] = (M[1, 1] * r0 - M[0, 1] * r1) / det
        qdd[1] = (M[0, 0] * r1 - M[1, 0] * r0) / det
        return
    Rs, ps, V, Cb, IA, pA, U, D, u, A, vec, mats = ws
    tmp = vec[0]
    Sq = vec[1]
    Iv = vec[2]
    a0 = vec[3]
    Ia = mats[0]
    W = mats[1:3]
    for i in range(n):
        _joint_placement(km, i, q[i], Rs[i], ps[i])
        pa = km.parent[i]
        if pa >= 0:
            _act_inv_motion(Rs[i], ps[i], V[pa], tmp)
        else:
            tmp[:] = 0.0
        for c in range(6):
            Sq[c] = km.S[i, c] * v[i]
            V[i, c] = tmp[c] + Sq[c]
            Cb[i, c] = 0.0
            pA[i, c] = 0.0
        _cross_motion_add(V[i], Sq, 1.0, Cb[i])
        _spatial_inertia(km, i, s[i], IA[i])
        _matvec6(IA[i], V[i], Iv)
        _cross_force_add(V[i], Iv, 1.0, pA[i])
    for i in range(n - 1, -1, -1):
        _matvec6(IA[i], km.S[i], U[i])
        D[i] = _dot6(km.S[i], U[i])
        u[i] = tau[i] - _dot6(km.S[i], pA[i])
        pa = km.parent[i]
        if pa >= 0:
            ud = u[i] / D[i]
            for r in range(6):
                for c in range(6):
                    Ia[r, c] = IA[i, r, c] - U[i, r] * U[i, c] / D[i]
            _matvec6(Ia, Cb[i], tmp)
            for c in range(6):
                tmp[c] += pA[i, c] + U[i, c] * ud
            _transform_inertia_add(Rs[i], ps[i], Ia, IA[pa], W)
            _act_force_add(Rs[i], ps[i], tmp, pA[pa])
    a0[:] = 0.0
    if grav:
        a0[0] = -km.gravity[0]
        a0[1] = -km.gravity[1]
        a0[2] = -km.gravity[2]
    for i in range(n):
        pa = km.parent[i]
        if pa >= 0:
            _act_inv_motion(Rs[i], ps[i], A[pa], tmp)
        else:
            _act_inv_motion(Rs[i], ps[i], a0, tmp)
        for c in range(6):
            tmp[c] += Cb[i, c]
        qdd[i] = (u[i] - _dot6(U[i], tmp)) / D[i]
        for c in range(6):
            A[i, c] = tmp[c] + km.S[i, c] * qdd[i]


@njit(cache=True)
def minv_mul(km, q, y, s):
    """``M(q)⁻¹ y`` in O(n) (ABA at zero velocity without gravity)."""
    return aba(km, q, np.zeros(q.shape[0]), y, s, False)


# ----------------------------------------------------------------------------------------------
# allocation-free entry points of the closed loop (contract shared with flexjoint.simulate)


@njit(cache=True)
def crba_into(km, q, s, ws, M):
    """:func:`crba` into ``M`` (n, n), full symmetric, with the scratch ``ws`` from
    :func:`aba_workspace`."""
    M[:, :] = crba(km, q, s)


@njit(cache=True)
def cholesky_into(M):
    """In-place Cholesky factor of the symmetric positive definite ``M`` (n, n): on return the
    lower triangle holds ``L`` with ``M = L Lᵀ`` and the strict upper triangle is zero.

    Returns ``False`` (``M`` partly overwritten) when ``M`` is not numerically positive definite.
    """
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= M[i, k] * M[j, k]
            M[i, j] = acc / d
        for i in range(j):
            M[i, j] = 0.0
    return True


@njit(cache=True)
def cho_solve_into(L, b, out):
    """Solve ``L Lᵀ x = b`` into ``out`` (n,), ``L`` from :func:`cholesky_into`; ``out`` may be
    ``b``."""
    n = b.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * out[k]
        out[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]
