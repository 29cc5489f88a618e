"""The chain's articulated-body (ABA), composite-rigid-body (CRBA) and Newton–Euler (RNEA)
passes on a packed :class:`~flexjoint._kernels.model.KernelModel` and a workspace from
:func:`flexjoint._kernels.aba_workspace`, inlined wherever they are used.

They are compiled into C functions of :mod:`flexjoint._kernels.calls`, which every compiled
caller of :func:`flexjoint._kernels.aba_into`, :func:`flexjoint._kernels.crba_into` and
:func:`flexjoint._kernels.rnea_into` (and the closed loop) reaches by address; the closed-form
two-links do not use them (their ``dof`` is empty: every pass does nothing).
"""

from __future__ import annotations

from numba import njit

from .spatial import (_add_joint_motion, _bias_into, _body_inertia_into, _body_mul, _cross3,
                      _force_to_parent, _inertia_times_s, _inertia_to_parent, _inv_motion,
                      _placement_into, _s_dot, _sym)

__all__ = ["aba_chain_passes", "crba_chain_passes", "rnea_chain_passes"]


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


@njit(cache=True, error_model="numpy", inline="always")
def aba_chain_passes(km, q, v, tau, s, grav, ws, qdd):
    """:func:`aba_into`'s three passes alone: a chain's forward dynamics into ``qdd``, nothing
    for a closed form (its ``dof`` is empty). For a caller that evaluates the closed forms
    itself, on scalars (the closed loop's plant stage); arguments as in :func:`aba_into`."""
    _aba_forward_pass(km, q, v, s, ws)
    _aba_backward_pass(km, tau, ws)
    _aba_acceleration_pass(km, grav, ws, qdd)


@njit(cache=True, error_model="numpy", inline="always")
def crba_chain_passes(km, q, s, ws, M):
    """:func:`crba_into`'s chain passes alone: a chain's ``M(q)`` into ``M``, nothing for a closed
    form (its ``dof`` is empty); arguments as in :func:`crba_into`."""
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


@njit(cache=True, error_model="numpy", inline="always")
def rnea_chain_passes(km, q, v, a, s, grav, ws, tau):
    """:func:`~flexjoint._kernels.rnea_into`'s two passes alone: a chain's ``M(q) a + C(q, v) v
    + G(q)`` (gravity when ``grav``) into ``tau``, nothing for a closed form (its ``dof`` is
    empty); arguments as in :func:`~flexjoint._kernels.rnea_into`."""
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
