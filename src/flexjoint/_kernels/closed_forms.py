"""The closed-form two-link plants' M(q), C(q, q̇), G(q): the one written form of these formulas.

``"paper-printed"`` is the paper's Section 4 plant exactly as printed, ``"two-link-physical"`` the
physical double pendulum of ``models/two_link_fj.urdf`` (their formulas and errata are documented
in :class:`flexjoint.links.ClosedFormLinks` and docs/MODEL.md). :func:`closed_form_terms` writes
them once, as arithmetic plus the ``sin`` and ``cos`` it is given: the kernels pass the compiled
:func:`_sin`, :func:`_cos` (numba inlines them: the same machine code as ``np.sin``), the NumPy
backend evaluates them through :func:`closed_form_matrices`, and the SymPy derivation calls the
same Python function with ``sympy.sin``, ``sympy.cos`` (``closed_form_terms.py_func``). Their
time derivatives (the jets) are in :mod:`flexjoint._kernels.jets`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .model import PRINTED

__all__ = ["closed_form_terms", "closed_form_matrices"]


@njit(cache=True, error_model="numpy", inline="always")
def _sin(x):
    """``sin`` for :func:`closed_form_terms` in compiled code."""
    return np.sin(x)


@njit(cache=True, error_model="numpy", inline="always")
def _cos(x):
    """``cos`` for :func:`closed_form_terms` in compiled code."""
    return np.cos(x)


@njit(cache=True, error_model="numpy", inline="always")
def closed_form_terms(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav, sin, cos):
    """M(q), C(q, q̇), G(q) and ``b = C(q, q̇) q̇ + G(q)`` of a closed-form two-link.

    Parameters
    ----------
    kind : int
        ``PRINTED`` or ``PHYSICAL`` (:mod:`flexjoint._kernels.model`).
    m1, m2, l1, l2, g : float
        Masses (already multiplied by the bodies' mass scales) [kg], lengths [m], gravity
        [m/s²].
    q0, q1, v0, v1 : float
        Joint positions [rad] and velocities [rad/s].
    grav : bool
        Include G (else G = 0 and ``b = C q̇``).
    sin, cos : callable
        :func:`_sin`, :func:`_cos` in compiled code; ``sympy.sin``, ``sympy.cos`` symbolically.

    Returns
    -------
    tuple
        ``(M00, M01, M11, C00, C01, C10, C11, G0, G1, b0, b1)`` [kg·m², kg·m²/s, N·m].

    Notes
    -----
    Printed: ``M = [[(m1+m2) l1², m1 l1 l2 cos(q1−q2)], [·, m2 l2²]]``,
    ``C = m2 l1 l2 sin(q2−q1) [[0, −q̇2], [−q̇1, 0]]``, ``G = [−(m1+m2) l1², −m2 l2 g sin q2]``
    (G1 a constant without g, still part of G). Physical (c2 = cos q2, h = −m2 l1 l2 sin q2):
    ``M11 = m1 l1² + m2 (l1² + l2² + 2 l1 l2 c2)``, ``M12 = m2 (l2² + l1 l2 c2)``,
    ``M22 = m2 l2²``, ``C = [[h q̇2, h (q̇1 + q̇2)], [−h q̇1, 0]]``,
    ``G = [(m1+m2) g l1 cos q1 + m2 g l2 cos(q1+q2), m2 g l2 cos(q1+q2)]``. The physical ``b0``
    is ``C q̇``'s first entry factored, ``h (2 q̇1 q̇2 + q̇2²)`` (the kernels' operation order).
    Integer constants stay integers, so the SymPy expressions hold no floats of their own.
    """
    if kind == PRINTED:
        M00 = (m1 + m2) * l1 * l1
        M01 = m1 * l1 * l2 * cos(q0 - q1)
        M11 = m2 * l2 * l2
        c = m2 * l1 * l2 * sin(q1 - q0)
        C00, C01, C10, C11 = 0, -c * v1, -c * v0, 0
        b0, b1 = C01 * v1, C10 * v0
        G0 = -(m1 + m2) * l1 * l1
        G1 = -m2 * l2 * g * sin(q1)
    else:
        c2 = cos(q1)
        M00 = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2 * l1 * l2 * c2)
        M01 = m2 * (l2 * l2 + l1 * l2 * c2)
        M11 = m2 * l2 * l2
        h = -m2 * l1 * l2 * sin(q1)
        C00, C01, C10, C11 = h * v1, h * (v0 + v1), -h * v0, 0
        b0, b1 = h * (2 * v0 * v1 + v1 * v1), C10 * v0
        c12 = cos(q0 + q1)
        G0 = (m1 + m2) * g * l1 * cos(q0) + m2 * g * l2 * c12
        G1 = m2 * g * l2 * c12
    if grav:
        b0 += G0
        b1 += G1
    else:
        G0, G1 = 0, 0
    return M00, M01, M11, C00, C01, C10, C11, G0, G1, b0, b1


@njit(cache=True, error_model="numpy")
def closed_form_matrices(kind, cf, q, v, s):
    """``(M, C, G)`` of a closed-form two-link as new arrays (2, 2), (2, 2), (2,), with gravity.

    ``cf = (m1, m2, l1, l2, g)`` (``KernelModel.cf``), ``q``, ``v`` (2,) [rad, rad/s], ``s`` (2,)
    the bodies' mass scales. The NumPy backend's evaluation of :func:`closed_form_terms`.
    """
    M00, M01, M11, C00, C01, C10, C11, G0, G1, b0, b1 = closed_form_terms(
        kind, cf[0] * s[0], cf[1] * s[1], cf[2], cf[3], cf[4], q[0], q[1], v[0], v[1], True,
        _sin, _cos)
    M = np.empty((2, 2))
    C = np.empty((2, 2))
    G = np.empty(2)
    M[0, 0], M[0, 1], M[1, 0], M[1, 1] = M00, M01, M01, M11
    C[0, 0], C[0, 1], C[1, 0], C[1, 1] = C00, C01, C10, C11
    G[0], G[1] = G0, G1
    return M, C, G


@njit(cache=True, error_model="numpy", inline="always")
def _closed_fd(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1, grav):
    """Closed-form forward dynamics ``(q̈0, q̈1)``: the 2×2 system solved directly."""
    M00, M01, M11, _, _, _, _, _, _, b0, b1 = closed_form_terms(
        kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav, _sin, _cos)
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
