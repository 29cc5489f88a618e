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

The per-call kernels of the closed loop (:func:`aba_into`, :func:`crba_into`, :func:`rnea_into`)
work on 3-vectors: a placement is ``(R, p)``, a body inertia is ``(m, h = m c, I_o)`` with ``I_o``
the rotational inertia about the joint-frame origin, an articulated or composite inertia is the
symmetric 6×6 ``[[A, B], [Bᵀ, C]]`` moved to the parent frame block by block
(``A' = R A Rᵀ``, ``B' = R B Rᵀ − A' p̂``, ``C' = R C Rᵀ + p̂ R B Rᵀ + (p̂ R B Rᵀ)ᵀ − p̂ A' p̂``), and
each joint's type is resolved once when the model is packed (``KernelModel.dof``: a revolute or
prismatic joint whose axis is ±x, ±y or ±z of its frame touches one motion component, so
``U = I S`` is a signed column and ``D = Sᵀ I S`` one entry). Nothing is allocated per call: the
scratch comes from :func:`aba_workspace`. The Cholesky pair (:func:`cholesky_into`,
:func:`cho_solve_into`) and the α0 helpers (:func:`alpha0_factor_into`, :func:`alpha0_mul_into`,
:func:`alpha0_inv_mul_into`, :func:`alpha0_matrix_into`) give the controller's
``α0 = M0⁻¹ K0 J0⁻¹`` (eq. 4) without an inverse or an allocation.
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
    dof : (n,) int64
        The joint's type, resolved once: the motion component ``0…5`` (``v_x, v_y, v_z, ω_x,
        ω_y, ω_z``) a joint with an axis along ±x, ±y or ±z of its frame moves, ``-1`` for an
        unaligned axis.
    axis : (n, 3)
        Unit joint axis in the joint frame (the angular part of ``S`` for a revolute joint, the
        linear part for a prismatic one).
    jsign : (n,)
        ``±1``: the sign of the axis along ``dof`` (aligned joints; 1 otherwise).
    hcom : (nb, 3)
        First mass moment ``h = m c`` [kg·m] in the joint frame.
    inertia_o : (nb, 6)
        Rotational inertia about the joint-frame origin ``I_o = I_c + m(|c|² 1 − c cᵀ)``
        [kg·m²], entries ``(xx, yy, zz, xy, xz, yz)``.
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
    dof: np.ndarray
    axis: np.ndarray
    jsign: np.ndarray
    hcom: np.ndarray
    inertia_o: np.ndarray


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
        np.array(model.gravity.linear, dtype=float), np.zeros(5), *_resolve_joints(jtype, S),
        *_origin_inertias(mass, lever, inertia),
    )


def _resolve_joints(jtype: np.ndarray, S: np.ndarray):
    """Per joint: the one motion component an axis-aligned joint moves (``-1``: unaligned), the
    unit axis and its sign along that component."""
    n = jtype.shape[0]
    dof = np.full(n, -1, np.int64)
    axis = np.zeros((n, 3))
    jsign = np.ones(n)
    for k in range(n):
        rev = jtype[k] == REVOLUTE
        a = S[k, 3:] if rev else S[k, :3]
        axis[k] = a / np.linalg.norm(a)
        big = int(np.argmax(np.abs(axis[k])))
        others = np.delete(np.abs(axis[k]), big)
        if abs(abs(axis[k, big]) - 1.0) < 1e-14 and np.all(others < 1e-14):
            dof[k] = big + (3 if rev else 0)
            jsign[k] = np.sign(axis[k, big])
            axis[k] = 0.0
            axis[k, big] = jsign[k]
    return dof, axis, jsign


def _origin_inertias(mass: np.ndarray, lever: np.ndarray, inertia: np.ndarray):
    """``(h = m c, I_o)`` of each body: the first moment and the rotational inertia about the
    joint-frame origin (parallel-axis theorem), ``I_o`` as ``(xx, yy, zz, xy, xz, yz)``."""
    nb = mass.shape[0]
    h = mass[:, None] * lever
    Io = np.zeros((nb, 6))
    for b in range(nb):
        c = lever[b]
        full = inertia[b] + mass[b] * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        Io[b] = (full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2])
    return h, Io


def closed_form_model(kind: str, params: dict) -> KernelModel:
    """Pack a closed-form two-link (``"paper-printed"`` or ``"two-link-physical"``)."""
    code = {"paper-printed": PRINTED, "two-link-physical": PHYSICAL}[kind]
    cf = np.array([params["m1"], params["m2"], params["l1"], params["l2"], params["g"]], float)
    z2 = np.zeros(2, np.int64)
    return KernelModel(
        code, np.array([-1, 0], np.int64), z2, np.zeros((2, 6)), np.zeros((2, 3, 3)),
        np.zeros((2, 3)), cf[:2].copy(), np.zeros((2, 3)), np.zeros((2, 3, 3)),
        np.array([0.0, 0.0, -cf[4]]), cf, np.zeros(0, np.int64), np.zeros((2, 3)),
        np.ones(2), np.zeros((2, 3)), np.zeros((2, 6)),
    )


# ----------------------------------------------------------------------------------------------
# small spatial algebra (6-vectors, linear part first)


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
def _binom(k, r):
    out = 1.0
    for j in range(1, r + 1):
        out = out * (k - r + j) / j
    return out


@njit(cache=True, error_model="numpy")
def _dot6(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


# ----------------------------------------------------------------------------------------------
# chain: higher-order RNEA


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def _jmul(a, b, out):
    K = out.shape[0] - 1
    for k in range(K + 1):
        acc = 0.0
        for r in range(k + 1):
            acc += _binom(k, r) * a[r] * b[k - r]
        out[k] = acc


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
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


# ----------------------------------------------------------------------------------------------
# per-call kernels of the closed loop: placements, 3-vector spatial algebra, packed inertias
#
# A workspace row ``X[i]`` (12,) holds the placement ``liMi(q_i) = (R, p)``: ``R`` row-major in
# ``X[i, 0:9]``, ``p`` in ``X[i, 9:12]``. Motions and forces are rows (6,) of workspace arrays,
# linear part first. Inertias ``IA[i]`` (6, 6) are symmetric, both triangles kept.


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
# closed forms (two links, 2×2)


@njit(cache=True, error_model="numpy", inline="always")
def _closed_scalars(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav):
    """``(M00, M01, M11, b0, b1)`` of a closed-form two-link: M(q) and ``b = C(q, v) v + G(q)``
    (``G = 0`` without gravity); ``m1, m2`` already scaled (scalars only: no reference counts)."""
    if kind == PRINTED:
        M00 = (m1 + m2) * l1 * l1
        M01 = m1 * l1 * l2 * np.cos(q0 - q1)
        M11 = m2 * l2 * l2
        c = m2 * l1 * l2 * np.sin(q1 - q0)
        b0 = -c * v1 * v1
        b1 = -c * v0 * v0
        if grav:  # the printed G1 = −(m1+m2) l1² carries no g but belongs to G
            b0 -= (m1 + m2) * l1 * l1
            b1 -= m2 * l2 * g * np.sin(q1)
    else:
        c2 = np.cos(q1)
        M00 = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2)
        M01 = m2 * (l2 * l2 + l1 * l2 * c2)
        M11 = m2 * l2 * l2
        h = -m2 * l1 * l2 * np.sin(q1)
        b0 = h * (2.0 * v0 * v1 + v1 * v1)
        b1 = -h * v0 * v0
        if grav:
            c12 = np.cos(q0 + q1)
            b0 += (m1 + m2) * g * l1 * np.cos(q0) + m2 * g * l2 * c12
            b1 += m2 * g * l2 * c12
    return M00, M01, M11, b0, b1


@njit(cache=True, error_model="numpy", inline="always")
def _closed_fd(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1, grav):
    """Closed-form forward dynamics ``(q̈0, q̈1)``: the 2×2 system solved directly."""
    M00, M01, M11, b0, b1 = _closed_scalars(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav)
    r0 = t0 - b0
    r1 = t1 - b1
    det = M00 * M11 - M01 * M01
    return (M11 * r0 - M01 * r1) / det, (M00 * r1 - M01 * r0) / det


@njit(cache=True, error_model="numpy", inline="always")
def _closed_inputs(km, q, v, x, s):
    """The scalars a closed form reads, ``(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, x0, x1)``,
    read unconditionally (index 1 clamped to the vector length for a one-joint chain) so the
    closed-form branch of a kernel touches no array but its output."""
    j = 1 if q.shape[0] > 1 else 0
    return (km.kind, km.cf[0] * s[0], km.cf[1] * s[j], km.cf[2], km.cf[3], km.cf[4], q[0], q[j],
            v[0], v[j], x[0], x[j])


# ----------------------------------------------------------------------------------------------
# ABA, CRBA, RNEA


def interruptible(fn, *args):
    """``fn(*args)`` for a compiled function declared ``nogil=True``, called on the main thread.

    A signal that arrives while the GIL is released runs its Python handler as the call returns;
    when that handler raises (SIGINT's ``KeyboardInterrupt``, the command line's SIGTERM), CPython
    reports "returned a result with an exception set" as a ``SystemError`` whose cause (through
    one more such ``SystemError`` when numba's own callback was running) is the handler's
    exception. This re-raises that interrupt itself, so the caller sees Ctrl-C as Ctrl-C (and
    not as a failed computation).
    """
    try:
        return fn(*args)
    except SystemError as exc:
        cause = exc.__cause__
        while isinstance(cause, SystemError):  # numba's own callbacks wrap it once more
            cause = cause.__cause__
        if isinstance(cause, KeyboardInterrupt):
            raise cause from None
        raise


@njit(cache=True)
def plain(flag):
    """``flag`` typed as a plain ``bool``.

    A constant ``True``/``False`` written at a compiled call site is typed ``Literal[bool]``,
    and numba compiles a separate copy of the (large) kernel it is passed to for each literal;
    passing it through this function gives every caller the one ``bool`` specialization that
    Python callers use (each copy of :func:`aba_into` costs seconds of compile time). A
    comparison is typed ``bool``; returning ``flag`` itself would keep the literal type.
    """
    return flag != 0


@njit(cache=True, error_model="numpy")
def aba_workspace(n):
    """Scratch of :func:`aba_into`, :func:`crba_into`, :func:`rnea_into` (allocate once, reuse).

    A tuple ``(X (n, 12), V (n, 6), C (n, 6), IA (n, 6, 6), P (n, 6), U (n, 6), Du (n, 2),
    A (n, 6))``: placements, velocities, bias accelerations, articulated (or composite)
    inertias (upper triangles only), bias forces (RNEA: body forces), ``U = IA S``,
    ``(1/D, u)``, accelerations.
    """
    return (np.empty((n, 12)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6, 6)),
            np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 2)), np.empty((n, 6)))


@njit(cache=True, error_model="numpy")
def aba(km, q, v, tau, s, grav=True):
    """Link-side forward dynamics q̈ = M⁻¹(τ − C v − G), O(n) for chains (ABA), new array."""
    out = np.empty(q.shape[0])
    aba_into(km, q, v, tau, s, grav, aba_workspace(q.shape[0]), out)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _aba_forward_pass(km, q, v, s, ws, vo=0):
    """ABA pass 1: placements, velocities, bias accelerations, body inertias and bias forces
    (``q̇_i = v[vo + i]``: ``v`` may be the whole state vector)."""
    X, V, C, IA, P, U, Du, A = ws
    for i in range(km.dof.shape[0]):
        _placement_into(km, i, q[i], X)
        pa = km.parent[i]
        if pa >= 0:
            _inv_motion(X, i, V, pa, V, i)
        else:
            for c in range(6):
                V[i, c] = 0.0
        _add_joint_motion(km, i, v[vo + i], V, i)
        _bias_into(km, i, v[vo + i], V, C)
        _body_inertia_into(km, i, s[i], IA)
        v0, v1, v2, w0, w1, w2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        f0, f1, f2, n0, n1, n2 = _body_mul(km, i, s[i], v0, v1, v2, w0, w1, w2)
        # P = v ×* (I v) = (ω × f, ω × n + v × f)
        a0, a1, a2 = _cross3(w0, w1, w2, f0, f1, f2)
        b0, b1, b2 = _cross3(w0, w1, w2, n0, n1, n2)
        c0, c1, c2 = _cross3(v0, v1, v2, f0, f1, f2)
        P[i, 0] = a0
        P[i, 1] = a1
        P[i, 2] = a2
        P[i, 3] = b0 + c0
        P[i, 4] = b1 + c1
        P[i, 5] = b2 + c2


@njit(cache=True, error_model="numpy", inline="always")
def _aba_backward_pass(km, tau, ws):
    """ABA pass 2: articulated inertias and bias forces, leaf to root."""
    X, V, C, IA, P, U, Du, A = ws
    for i in range(km.dof.shape[0] - 1, -1, -1):
        _inertia_times_s(km, i, IA, U, i)
        D = _s_dot(km, i, U, i)
        u = tau[i] - _s_dot(km, i, P, i)
        Dinv = 1.0 / D
        Du[i, 0] = Dinv
        Du[i, 1] = u
        pa = km.parent[i]
        if pa < 0:
            continue
        # Ia = IA − U Uᵀ / D (in place), pa = P + Ia c + U u / D
        for r in range(6):
            ur = U[i, r] * Dinv
            for c in range(r, 6):
                IA[i, r, c] -= ur * U[i, c]
        t0 = P[i, 0] + U[i, 0] * u * Dinv
        t1 = P[i, 1] + U[i, 1] * u * Dinv
        t2 = P[i, 2] + U[i, 2] * u * Dinv
        t3 = P[i, 3] + U[i, 3] * u * Dinv
        t4 = P[i, 4] + U[i, 4] * u * Dinv
        t5 = P[i, 5] + U[i, 5] * u * Dinv
        for c in range(6):
            cc = C[i, c]
            t0 += _sym(IA, i, 0, c) * cc
            t1 += _sym(IA, i, 1, c) * cc
            t2 += _sym(IA, i, 2, c) * cc
            t3 += _sym(IA, i, 3, c) * cc
            t4 += _sym(IA, i, 4, c) * cc
            t5 += _sym(IA, i, 5, c) * cc
        _inertia_to_parent(X, IA, i, pa)
        f0, f1, f2, n0, n1, n2 = _force_to_parent(X, i, t0, t1, t2, t3, t4, t5)
        P[pa, 0] += f0
        P[pa, 1] += f1
        P[pa, 2] += f2
        P[pa, 3] += n0
        P[pa, 4] += n1
        P[pa, 5] += n2


@njit(cache=True, error_model="numpy", inline="always")
def _aba_acceleration_pass(km, grav, ws, qdd):
    """ABA pass 3: accelerations, root to leaf (the base accelerates at ``−g`` with gravity)."""
    X, V, C, IA, P, U, Du, A = ws
    g0, g1, g2 = km.gravity[0], km.gravity[1], km.gravity[2]  # read outside any branch
    for i in range(km.dof.shape[0]):
        pa = km.parent[i]
        if pa >= 0:
            _inv_motion(X, i, A, pa, A, i)
        else:  # X⁻¹ (−g, 0) = (−Rᵀ g, 0)
            for c in range(6):
                A[i, c] = 0.0
            if grav:
                A[i, 0] = -(X[i, 0] * g0 + X[i, 3] * g1 + X[i, 6] * g2)
                A[i, 1] = -(X[i, 1] * g0 + X[i, 4] * g1 + X[i, 7] * g2)
                A[i, 2] = -(X[i, 2] * g0 + X[i, 5] * g1 + X[i, 8] * g2)
        acc = 0.0
        for c in range(6):
            A[i, c] += C[i, c]
            acc += U[i, c] * A[i, c]
        qdd[i] = (Du[i, 1] - acc) * Du[i, 0]
        _add_joint_motion(km, i, qdd[i], A, i)


@njit(cache=True, error_model="numpy")
def aba_into(km, q, v, tau, s, grav, ws, qdd):
    """Forward dynamics ``q̈ = M(q)⁻¹ (τ − C(q, v) v − G(q))`` into ``qdd`` (n,), no allocation.

    Parameters
    ----------
    km : KernelModel
    q, v, tau : (n,)
        Link position [rad or m], velocity, joint torque/force [N·m or N].
    s : (nb,)
        Per-body mass scale (mass and rotational inertia together).
    grav : bool
        Include gravity.
    ws : tuple
        Scratch from :func:`aba_workspace` (n).
    qdd : (n,)
        Output, link acceleration [rad/s² or m/s²].

    Notes
    -----
    Featherstone's articulated-body algorithm in three passes (O(n)) on 3-vector algebra; the
    closed-form two-links solve their 2×2 system directly.
    """
    # Everything below is inlined and nothing branches around the passes: a call to another
    # compiled function or an early return defeats numba's reference-count pruning (atomic
    # increfs/decrefs at every array access, up to twice the run time). The passes do nothing
    # for a closed form (its ``dof`` is empty); the closed form then writes ``qdd``.
    _aba_forward_pass(km, q, v, s, ws)
    _aba_backward_pass(km, tau, ws)
    _aba_acceleration_pass(km, grav, ws, qdd)
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1 = _closed_inputs(km, q, v, tau, s)
    if kind != CHAIN:
        a0, a1 = _closed_fd(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1, grav)
        qdd[0] = a0
        qdd[1] = a1


@njit(cache=True, error_model="numpy")
def crba_into(km, q, s, ws, M):
    """Joint-space inertia ``M(q)`` into ``M`` (n, n), full symmetric, no allocation.

    Composite rigid-body algorithm: composite inertias leaf to root (block transforms), then
    each column ``F = I^c_i S_i`` carried to the root by force transforms,
    ``M[j, i] = S_jᵀ F`` for every ancestor j. ``ws`` from :func:`aba_workspace`; ``s`` (nb,)
    per-body mass scale.
    """
    X, V, C, IA, P, U, Du, A = ws
    n = km.dof.shape[0]  # 0 for a closed form (see aba_into for why there is no early return)
    for i in range(n):
        _placement_into(km, i, q[i], X)
        _body_inertia_into(km, i, s[i], IA)
        for j in range(n):
            M[i, j] = 0.0
    for i in range(n - 1, -1, -1):
        pa = km.parent[i]
        if pa >= 0:
            _inertia_to_parent(X, IA, i, pa)
    for i in range(n):
        _inertia_times_s(km, i, IA, U, i)
        M[i, i] = _s_dot(km, i, U, i)
        f0, f1, f2, n0, n1, n2 = U[i, 0], U[i, 1], U[i, 2], U[i, 3], U[i, 4], U[i, 5]
        j = i
        while km.parent[j] >= 0:
            f0, f1, f2, n0, n1, n2 = _force_to_parent(X, j, f0, f1, f2, n0, n1, n2)
            j = km.parent[j]
            P[0, 0] = f0
            P[0, 1] = f1
            P[0, 2] = f2
            P[0, 3] = n0
            P[0, 4] = n1
            P[0, 5] = n2
            mji = _s_dot(km, j, P, 0)
            M[i, j] = mji
            M[j, i] = mji
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1 = _closed_inputs(km, q, q, q, s)
    if kind != CHAIN:
        M00, M01, M11, b0, b1 = _closed_scalars(kind, m1, m2, l1, l2, g, q0, q1, 0.0, 0.0,
                                                False)
        M[0, 0] = M00
        M[0, 1] = M01
        M[1, 0] = M01
        M[1, 1] = M11


@njit(cache=True, error_model="numpy")
def crba(km, q, s):
    """Joint-space inertia matrix M(q) (n, n), symmetric, with body mass scales ``s`` (new array)."""
    n = q.shape[0]
    M = np.empty((n, n))
    crba_into(km, q, s, aba_workspace(n), M)
    return M


@njit(cache=True, error_model="numpy", inline="always")
def _rnea_backward_pass(km, ws, tau):
    """RNEA pass 2: joint torques ``S_iᵀ f_i`` and body forces carried to the parents."""
    X, V, C, IA, F, U, Du, A = ws
    for i in range(km.dof.shape[0] - 1, -1, -1):
        tau[i] = _s_dot(km, i, F, i)
        pa = km.parent[i]
        if pa < 0:
            continue
        f0, f1, f2, n0, n1, n2 = _force_to_parent(X, i, F[i, 0], F[i, 1], F[i, 2], F[i, 3],
                                                  F[i, 4], F[i, 5])
        F[pa, 0] += f0
        F[pa, 1] += f1
        F[pa, 2] += f2
        F[pa, 3] += n0
        F[pa, 4] += n1
        F[pa, 5] += n2


@njit(cache=True, error_model="numpy")
def rnea_into(km, q, v, a, s, grav, ws, tau):
    """Inverse dynamics ``M(q) a + C(q, v) v + G(q)`` into ``tau`` (n,), no allocation.

    Recursive Newton–Euler on 3-vector algebra: twists and accelerations root to leaf, body
    forces ``I a + v ×* I v`` leaf to root. ``s`` (nb,) per-body mass scale; ``grav`` includes
    gravity; ``ws`` from :func:`aba_workspace`.
    """
    X, V, C, IA, F, U, Du, A = ws
    n = km.dof.shape[0]  # 0 for a closed form (see aba_into for why there is no early return)
    # read outside any branch; named apart from the body-force locals below (sharing g0..g2
    # gave every base joint after the first the previous body's force as its gravity)
    gx, gy, gz = km.gravity[0], km.gravity[1], km.gravity[2]
    for i in range(n):
        _placement_into(km, i, q[i], X)
        pa = km.parent[i]
        if pa >= 0:
            _inv_motion(X, i, V, pa, V, i)
            _inv_motion(X, i, A, pa, A, i)
        else:
            for c in range(6):
                V[i, c] = 0.0
                A[i, c] = 0.0
            if grav:
                A[i, 0] = -(X[i, 0] * gx + X[i, 3] * gy + X[i, 6] * gz)
                A[i, 1] = -(X[i, 1] * gx + X[i, 4] * gy + X[i, 7] * gz)
                A[i, 2] = -(X[i, 2] * gx + X[i, 5] * gy + X[i, 8] * gz)
        _add_joint_motion(km, i, v[i], V, i)
        _bias_into(km, i, v[i], V, C)
        for c in range(6):
            A[i, c] += C[i, c]
        _add_joint_motion(km, i, a[i], A, i)
        v0, v1, v2, w0, w1, w2 = V[i, 0], V[i, 1], V[i, 2], V[i, 3], V[i, 4], V[i, 5]
        f0, f1, f2, n0, n1, n2 = _body_mul(km, i, s[i], v0, v1, v2, w0, w1, w2)
        a0, a1, a2 = _cross3(w0, w1, w2, f0, f1, f2)
        b0, b1, b2 = _cross3(w0, w1, w2, n0, n1, n2)
        c0, c1, c2 = _cross3(v0, v1, v2, f0, f1, f2)
        g0, g1, g2, h0, h1, h2 = _body_mul(km, i, s[i], A[i, 0], A[i, 1], A[i, 2], A[i, 3],
                                           A[i, 4], A[i, 5])
        F[i, 0] = g0 + a0
        F[i, 1] = g1 + a1
        F[i, 2] = g2 + a2
        F[i, 3] = h0 + b0 + c0
        F[i, 4] = h1 + b1 + c1
        F[i, 5] = h2 + b2 + c2
    _rnea_backward_pass(km, ws, tau)
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, a0, a1 = _closed_inputs(km, q, v, a, s)
    if kind != CHAIN:
        M00, M01, M11, b0, b1 = _closed_scalars(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav)
        tau[0] = M00 * a0 + M01 * a1 + b0
        tau[1] = M01 * a0 + M11 * a1 + b1


@njit(cache=True, error_model="numpy")
def rnea(km, q, v, a, s, grav=True):
    """``M(q) a + C(q, v) v + G(q)`` with body mass scales ``s`` (nb,), new array (n,)."""
    n = q.shape[0]
    out = np.empty(n)
    rnea_into(km, q, v, a, s, grav, aba_workspace(n), out)
    return out


@njit(cache=True, error_model="numpy")
def minv_mul(km, q, y, s):
    """``M(q)⁻¹ y`` in O(n) (ABA at zero velocity without gravity), new array."""
    return aba(km, q, np.zeros(q.shape[0]), y, s, plain(False))


# ----------------------------------------------------------------------------------------------
# Cholesky and α0 = M0⁻¹ K0 J0⁻¹ (eq. 4) without allocation


#: From this many joints the Cholesky factor's dot products may be reassociated (vectorized):
#: 2× faster at n = 64, rounding-level different; below it the factor is bit-identical to the
#: sequential sums (the two-link's Table 2 depends on that).
CHOLESKY_REASSOC_MIN = 32


@njit(cache=True, error_model="numpy", inline="always")
def _cholesky_body(M):
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= M[i, k] * M[j, k]
            M[i, j] = acc * inv
        for i in range(j):
            M[i, j] = 0.0
    return True


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _cholesky_reassoc(M):
    """:func:`_cholesky_body` compiled with reassociation allowed (SIMD dot products)."""
    return _cholesky_body(M)


@njit(cache=True, error_model="numpy")
def cholesky_into(M):
    """In-place Cholesky factor of the symmetric positive definite ``M`` (n, n): on return the
    lower triangle holds ``L`` with ``M = L Lᵀ`` and the strict upper triangle is zero.

    Returns ``False`` (``M`` partly overwritten) when ``M`` is not numerically positive definite.
    Only the lower triangle of ``M`` is read. From :data:`CHOLESKY_REASSOC_MIN` rows on, the dot
    products are summed in a vectorized order (the same factor to rounding).
    """
    if M.shape[0] >= CHOLESKY_REASSOC_MIN:
        return _cholesky_reassoc(M)
    return _cholesky_body(M)


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def alpha0_factor_into(km0, y, s, ws, L):
    """Factor the nominal ``M0(y) = L Lᵀ`` into ``L`` (n, n) for the α0 products, no allocation.

    Parameters
    ----------
    km0 : KernelModel
        The controller's (nominal) model.
    y : (n,)
        Link position at which α0 is evaluated [rad or m] (the measured output).
    s : (nb,)
        Per-body mass scale of the nominal model (ones).
    ws : tuple
        Scratch from :func:`aba_workspace` (n).
    L : (n, n)
        Output: lower Cholesky factor, strict upper triangle zero.

    Returns
    -------
    bool
        ``False`` when ``M0(y)`` is not numerically positive definite (then ``L`` is garbage).

    Notes
    -----
    With ``kj = K0 / J0`` (n,): ``α0 x = M0⁻¹ (kj ∘ x)`` is :func:`alpha0_mul_into`,
    ``α0⁻¹ x = (1/kj) ∘ (M0 x)`` is :func:`alpha0_inv_mul_into`, the full α0 matrix (eq. 4) is
    :func:`alpha0_matrix_into`; each costs O(n²) on the factor.
    """
    crba_into(km0, y, s, ws, L)
    return cholesky_into(L)


@njit(cache=True, error_model="numpy")
def alpha0_mul_into(L, kj, x, out):
    """``out = α0 x = M0⁻¹ (kj ∘ x)`` (n,) from the factor of :func:`alpha0_factor_into`;
    ``kj = K0 / J0`` (n,) [1/s² per unit inertia]; ``out`` may be ``x``."""
    for i in range(x.shape[0]):
        out[i] = kj[i] * x[i]
    cho_solve_into(L, out, out)


@njit(cache=True, error_model="numpy")
def alpha0_inv_mul_into(L, kj, x, out):
    """``out = α0⁻¹ x = (M0 x) / kj = (L (Lᵀ x)) / kj`` (n,); ``out`` may be ``x``."""
    n = x.shape[0]
    for i in range(n):  # t = Lᵀ x (t_i needs x_k, k ≥ i: safe in place)
        acc = 0.0
        for k in range(i, n):
            acc += L[k, i] * x[k]
        out[i] = acc
    for i in range(n - 1, -1, -1):  # y = L t (y_i needs t_k, k ≤ i: safe in place, backwards)
        acc = 0.0
        for k in range(i + 1):
            acc += L[i, k] * out[k]
        out[i] = acc / kj[i]


@njit(cache=True, error_model="numpy")
def alpha0_matrix_into(L, kj, A):
    """``A = α0 = M0⁻¹ diag(kj)`` (n, n) (eq. 4) from the factor of :func:`alpha0_factor_into`."""
    n = kj.shape[0]
    for j in range(n):
        for i in range(n):  # forward substitution of kj_j e_j, column j of A as the buffer
            acc = kj[j] if i == j else 0.0
            for k in range(i):
                acc -= L[i, k] * A[k, j]
            A[i, j] = acc / L[i, i]
        for i in range(n - 1, -1, -1):
            acc = A[i, j]
            for k in range(i + 1, n):
                acc -= L[k, i] * A[k, j]
            A[i, j] = acc / L[i, i]
