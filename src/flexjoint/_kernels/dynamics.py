"""The link side's dynamics on a packed :class:`~flexjoint._kernels.model.KernelModel`:
forward dynamics (ABA), the joint-space inertia (CRBA) and inverse dynamics (RNEA).

These mirror the Pinocchio algorithms the public API calls, so that the per-sample flatness map
and the fixed-step closed loop run without Python overhead; ``tests/test_kernels.py`` checks each
against Pinocchio (or the closed forms) on fresh data. Gravity enters as the fictitious base
acceleration ``a_0 = −g``. The ``*_into`` kernels allocate nothing: their scratch comes from
:func:`aba_workspace`; each joint's type was resolved when the model was packed, so an
axis-aligned joint touches one motion component (``U = I S`` a signed column, ``D = Sᵀ I S`` one
entry). A closed-form two-link runs the same kernels: its ``dof`` is empty, the chain passes do
nothing, and :func:`flexjoint.closed_forms.closed_form_terms` (compiled) writes the result.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .calls import aba_call, chain_jets_call, closed_jets_call, crba_call, rnea_call
from .closed_forms import closed_fd, _closed_inputs, _cos, _sin, closed_form_terms
from .model import CHAIN
from .passes import aba_chain_passes, crba_chain_passes

__all__ = ["aba_workspace", "aba", "aba_into", "aba_chain_passes", "crba", "crba_into", "crba_chain_passes",
           "crba_closed_into", "rnea", "rnea_into", "id_jets"]  # the passes: re-exported from .passes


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
    Featherstone's articulated-body algorithm in three passes (O(n)) on 3-vector algebra
    (:func:`flexjoint._kernels.passes.aba_chain_passes`), compiled once per process into a C
    function and called by address (:mod:`flexjoint._kernels.calls`: a caller's compile does not
    include it); the closed-form two-links solve their 2×2 system directly, here.
    """
    if km.kind == CHAIN:
        aba_call(km, q, v, tau, s, qdd, ws, np.intp(grav))
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1 = _closed_inputs(km, q, v, tau, s)
    if kind != CHAIN:
        a0, a1 = closed_fd(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1, grav)
        qdd[0] = a0
        qdd[1] = a1


@njit(cache=True, error_model="numpy", inline="always")
def crba_closed_into(km, q, s, M):
    """:func:`crba_into`'s closed-form part alone: a closed-form two-link's ``M(q)`` into ``M``,
    nothing for a chain."""
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1 = _closed_inputs(km, q, q, q, s)
    if kind != CHAIN:
        M00, M01, M11, _, _, _, _, _, _, _, _ = closed_form_terms(
            kind, m1, m2, l1, l2, g, q0, q1, 0.0, 0.0, False, _sin, _cos)
        M[0, 0] = M00
        M[0, 1] = M01
        M[1, 0] = M01
        M[1, 1] = M11


@njit(cache=True, error_model="numpy")
def crba_into(km, q, s, ws, M):
    """Joint-space inertia ``M(q)`` into ``M`` (n, n), full symmetric, no allocation.

    Composite rigid-body algorithm: composite inertias leaf to root (block transforms), then
    each column ``F = I^c_i S_i`` carried to the root by force transforms,
    ``M[j, i] = S_jᵀ F`` for every ancestor j. ``ws`` from :func:`aba_workspace`; ``s`` (nb,)
    per-body mass scale. A chain's passes (:func:`flexjoint._kernels.passes.crba_chain_passes`)
    run in the C function of :mod:`flexjoint._kernels.calls`, as :func:`aba_into`'s do; the
    closed-form two-links write their 2×2 ``M`` directly.
    """
    if km.kind == CHAIN:
        crba_call(km, q, q, q, s, M, ws, np.intp(0))
    crba_closed_into(km, q, s, M)


@njit(cache=True, error_model="numpy")
def crba(km, q, s):
    """Joint-space inertia matrix M(q) (n, n), symmetric, with body mass scales ``s`` (new array)."""
    n = q.shape[0]
    M = np.empty((n, n))
    crba_into(km, q, s, aba_workspace(n), M)
    return M


@njit(cache=True, error_model="numpy", inline="always")
def rnea_into(km, q, v, a, s, grav, ws, tau):
    """Inverse dynamics ``M(q) a + C(q, v) v + G(q)`` into ``tau`` (n,), no allocation.

    Recursive Newton–Euler on 3-vector algebra: twists and accelerations root to leaf, body
    forces ``I a + v ×* I v`` leaf to root. ``s`` (nb,) per-body mass scale; ``grav`` includes
    gravity; ``ws`` from :func:`aba_workspace`. A chain's passes
    (:func:`flexjoint._kernels.passes.rnea_chain_passes`) run in a C function of
    :mod:`flexjoint._kernels.calls`, as :func:`aba_into`'s do; the closed forms in place.
    """
    if km.kind == CHAIN:
        rnea_call(km, q, v, a, s, tau, ws, np.intp(grav))
    kind, m1, m2, l1, l2, g, q0, q1, v0, v1, a0, a1 = _closed_inputs(km, q, v, a, s)
    if kind != CHAIN:
        M00, M01, M11, _, _, _, _, _, _, b0, b1 = closed_form_terms(
            kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav, _sin, _cos)
        tau[0] = M00 * a0 + M01 * a1 + b0
        tau[1] = M01 * a0 + M11 * a1 + b1


@njit(cache=True, error_model="numpy")
def rnea(km, q, v, a, s, grav=True):
    """``M(q) a + C(q, v) v + G(q)`` with body mass scales ``s`` (nb,), new array (n,)."""
    n = q.shape[0]
    out = np.empty(n)
    rnea_into(km, q, v, a, s, grav, aba_workspace(n), out)
    return out


@njit(cache=True, error_model="numpy", inline="always")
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

    Notes
    -----
    A chain's higher-order Newton–Euler recursion and the closed forms' jet arithmetic
    (:mod:`flexjoint._kernels.jets`) are each compiled once per machine into a C function of
    :mod:`flexjoint._kernels.calls` (a caller's compile includes neither; a run compiles only
    the one its robot uses).
    """
    qj = np.ascontiguousarray(qj)  # the C function reads rows by address: no copy when they are
    sj = np.ascontiguousarray(sj)
    out = np.zeros((qj.shape[0] - 2, qj.shape[1]))
    if km.kind == CHAIN:
        chain_jets_call(km, qj, sj, out, np.intp(grav))
    else:
        closed_jets_call(km, qj, sj, out, np.intp(grav))
    return out
