"""Time derivatives (jets) of the link-side inverse dynamics: the higher-order Newton–Euler
recursion of a chain and the derivative-jet arithmetic of the closed-form two-links.

Jets are *derivative-form*: ``jets[k]`` is the k-th time derivative at one instant.

The recursion (:func:`chain_id_jets`) propagates the time derivatives of the body twists through the
chain with the identities (ω_p = X S q̇ is a constant direction in the parent frame for a 1-dof
joint, ω = S q̇ in the child frame)::

    d/dt (ⁱX_p u) = ⁱX_p (u̇ − ω_p × u)          motion, parent → child
    d/dt (ᵖX_i* g) = ᵖX_i* (ġ + ω ×* g)          force, child → parent

so every derivative of a transformed quantity is the transform of a sequence computed in one frame
by Leibniz products: O(n K²) for K derivatives, exact, no finite differences. The base's
fictitious acceleration ``−g`` is exact for every derivative (a uniformly accelerated base frame
is equivalent to gravity at all times), so the base jets are ``(0, −g, 0, …)``. Each body's
inertia may carry a time-varying scale ``s_b(t)`` (mass and rotational inertia together); the
body force is linear in it, so its jets enter by one more Leibniz product. The placements and
transforms are :mod:`flexjoint._kernels.spatial`'s (R, p) ones (that module says why they are not
the per-call kernels' workspace rows).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .model import PRINTED
from .spatial import (_act_force_add, _act_inv_motion, _act_motion, _cross_force_add,
                      _cross_motion_add, _dot6, _inertia_mul, _joint_placement)

# compiled into C functions by :mod:`flexjoint._kernels.calls`; called through
# :func:`flexjoint._kernels.id_jets`
__all__ = ["chain_id_jets", "closed_id_jets"]


@njit(cache=True, error_model="numpy")
def _binom(k, r):
    out = 1.0
    for j in range(1, r + 1):
        out = out * (k - r + j) / j
    return out


# ----------------------------------------------------------------------------------------------
# chain: higher-order RNEA


@njit(cache=True, error_model="numpy")
def chain_id_jets(km, qj, sj, grav, out):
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
            for k in range(K + 2):  # element loops: see _chain_forces_to_root
                for c in range(6):
                    u[k, c] = V[pa, k, c]
        _act_motion(km.plac_R[i], km.plac_p[i], km.S[i], Sp)  # ω_p's direction, X S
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
                for c in range(6):
                    u[k, c] = mnew[k, c]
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
    _chain_forces_to_root(km, qj, Rs, ps, F, w, out)


@njit(cache=True, error_model="numpy")
def _chain_forces_to_root(km, qj, Rs, ps, F, w, out):
    """The recursion's backward pass: joint torque jets ``S_iᵀ F_i`` into ``out`` and each body's
    force jets carried to its parent through its placement ``(Rs[i], ps[i])`` (``F`` is
    accumulated in place)."""
    K = qj.shape[0] - 3
    n = km.parent.shape[0]
    h = np.zeros((K + 1, 6))
    hn = np.zeros((K + 1, 6))
    for i in range(n - 1, -1, -1):
        for k in range(K + 1):
            out[k, i] = _dot6(km.S[i], F[i, k])
        pa = km.parent[i]
        if pa < 0:
            continue
        for k in range(K + 1):  # element loops, not slice assignments: numba compiles a
            for c in range(6):  # shape-mismatch message (≈ 4 s) for every slice assignment
                h[k, c] = F[i, k, c]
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
                for c in range(6):
                    h[k, c] = hn[k, c]


# ----------------------------------------------------------------------------------------------
# closed forms with derivative-jet arithmetic (the jets of closed_forms.closed_form_terms' ID)


# closed_id_jets keeps its jets in one scratch array and inlines the closed forms' terms and
# _jsincos: as calls and separate arrays they cost about 570 atomic reference counts and 34
# allocations per sample of the reverse map, more than its arithmetic. _jmul stays a call: inlined
# at its ten call sites it added 3 s to the reverse map's first compile (30.6 s against 27.6 s).


@njit(cache=True, error_model="numpy")
def _jmul(a, b, out):
    K = out.shape[0] - 1
    for k in range(K + 1):
        acc = 0.0
        for r in range(k + 1):
            acc += _binom(k, r) * a[r] * b[k - r]
        out[k] = acc


@njit(cache=True, error_model="numpy", inline="always")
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


@njit(cache=True, error_model="numpy", inline="always")
def _printed_terms(l1, l2, g, gc, q1, q2, v1, v2, a1, a2, A1, A2, B1, B2, t1, t2, s, c):
    """Jets of the printed plant's ID per unit mass: ``ID_1 = m1 A1 + m2 B1``,
    ``ID_2 = m1 A2 + m2 B2`` with
    A1 = l1² a1 + l1 l2 c12 a2 − l1², A2 = l1 l2 c12 a1, B1 = l1² a1 − l1 l2 S21 v2² − l1²,
    B2 = l2² a2 − l1 l2 S21 v1² − l2 g sin q2 (G1 = −(m1+m2) l1² as printed: a constant with
    no g, present with gravity, ``gc = 1``)."""
    L = A1.shape[0]
    for k in range(L):
        t1[k] = q1[k] - q2[k]
    _jsincos(t1, s, c)  # c = cos(q1−q2), −s = sin(q2−q1)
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


@njit(cache=True, error_model="numpy", inline="always")
def _physical_terms(l1, l2, g, q1, q2, v1, v2, a1, a2, A1, A2, B1, B2, t1, t2, s, c, s12, c12, s2,
                    c2, w):
    """Jets of the physical two-link's ID per unit mass (angles from the horizontal, relative;
    see :func:`_printed_terms` for the split; A2 stays zero); ``s12 … w`` scratch (L,)."""
    L = A1.shape[0]
    _jsincos(q1, s, c)
    for k in range(L):
        A1[k] = l1 * l1 * a1[k] + g * l1 * c[k]
        B1[k] = g * l1 * c[k]
    for k in range(L):
        w[k] = q1[k] + q2[k]
    _jsincos(w, s12, c12)
    _jsincos(q2, s2, c2)
    for k in range(L):
        B1[k] += (l1 * l1 + l2 * l2) * a1[k] + l2 * l2 * a2[k] + g * l2 * c12[k]
        B2[k] = l2 * l2 * (a1[k] + a2[k]) + g * l2 * c12[k]
    _jmul(c2, a1, t1)
    _jmul(c2, a2, t2)
    for k in range(L):
        B1[k] += l1 * l2 * (2.0 * t1[k] + t2[k])
        B2[k] += l1 * l2 * t1[k]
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


@njit(cache=True, error_model="numpy")
def closed_id_jets(km, qj, sj, grav, out):
    """Time derivatives 0..K of a closed-form two-link's ID along ``qj`` (K+3, 2) into ``out``."""
    K = qj.shape[0] - 3
    m1, m2, l1, l2, g = km.cf[0], km.cf[1], km.cf[2], km.cf[3], km.cf[4]
    gc = 1.0  # the printed G1 = −(m1+m2) l1² (no g) belongs to G too
    if not grav:
        g = 0.0
        gc = 0.0
    L = K + 1
    W = np.zeros((21, L))  # every jet below is a row of this one scratch array
    q1, q2, v1, v2, a1, a2 = W[0], W[1], W[2], W[3], W[4], W[5]
    A1, A2, B1, B2, t1, t2, s, c = W[6], W[7], W[8], W[9], W[10], W[11], W[12], W[13]
    s1j, s2j = W[14], W[15]
    for k in range(L):
        q1[k] = qj[k, 0]
        q2[k] = qj[k, 1]
        v1[k] = qj[k + 1, 0]
        v2[k] = qj[k + 1, 1]
        a1[k] = qj[k + 2, 0]
        a2[k] = qj[k + 2, 1]
        s1j[k] = sj[k, 0]
        s2j[k] = sj[k, 1]
    if km.kind == PRINTED:
        _printed_terms(l1, l2, g, gc, q1, q2, v1, v2, a1, a2, A1, A2, B1, B2, t1, t2, s, c)
    else:
        _physical_terms(l1, l2, g, q1, q2, v1, v2, a1, a2, A1, A2, B1, B2, t1, t2, s, c, W[16],
                        W[17], W[18], W[19], W[20])
    _jmul(s1j, A1, t1)
    _jmul(s2j, B1, t2)
    for k in range(L):
        out[k, 0] = m1 * t1[k] + m2 * t2[k]
    _jmul(s1j, A2, t1)
    _jmul(s2j, B2, t2)
    for k in range(L):
        out[k, 1] = m1 * t1[k] + m2 * t2[k]
