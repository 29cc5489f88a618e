"""The closed-form two-link plants in compiled code: :func:`flexjoint.closed_forms.closed_form_terms`
(the formulas' one written form) compiled and inlined, with the compiled :func:`_sin`, :func:`_cos`
(the same machine code as ``np.sin``, ``np.cos``), and the two-link forward dynamics and inputs
the kernels of :mod:`flexjoint._kernels.dynamics` read.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import closed_forms as _written

__all__ = ["closed_form_terms", "closed_fd"]


@njit(cache=True, error_model="numpy", inline="always")
def _sin(x):
    """``sin`` for :func:`closed_form_terms` in compiled code."""
    return np.sin(x)


@njit(cache=True, error_model="numpy", inline="always")
def _cos(x):
    """``cos`` for :func:`closed_form_terms` in compiled code."""
    return np.cos(x)


#: :func:`flexjoint.closed_forms.closed_form_terms` compiled, inlined into each kernel that calls
#: it (scalars only: no array reference counts).
closed_form_terms = njit(cache=True, error_model="numpy", inline="always")(
    _written.closed_form_terms)


@njit(cache=True, error_model="numpy", inline="always")
def closed_fd(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, t0, t1, grav):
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
