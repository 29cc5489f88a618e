"""The closed-form two-link plants' M(q), C(q, q̇), G(q): the one written form of these formulas.

``"paper-printed"`` is the paper's Section 4 plant exactly as printed, ``"two-link-physical"`` the
physical double pendulum of ``models/two_link_fj.urdf`` (their formulas and errata are documented
in :class:`flexjoint.links.ClosedFormLinks` and docs/MODEL.md). :func:`closed_form_terms` writes
them once, as arithmetic plus the ``sin`` and ``cos`` it is given, and three callers evaluate
it: :class:`flexjoint.links.ClosedFormLinks` in Python with NumPy's, the kernels compiled
(:mod:`flexjoint._kernels.closed_forms`, numba inlines it) and the SymPy derivation with
symbols (:mod:`flexjoint.symbolic.links`). This module imports neither numba nor NumPy, so the
link backends load without the kernels (start-up time of the command line). Their time
derivatives (the jets) are in :mod:`flexjoint._kernels.jets`.
"""

from __future__ import annotations

__all__ = ["PRINTED", "PHYSICAL", "CLOSED_FORM_CODES", "closed_form_terms"]

#: Kernel kinds of the closed forms (``KernelModel.kind``; ``CHAIN = 0`` is a Pinocchio chain).
PRINTED, PHYSICAL = 1, 2
#: The closed-form link backends' kinds (:class:`flexjoint.links.ClosedFormLinks`) → kernel kind.
CLOSED_FORM_CODES = {"paper-printed": PRINTED, "two-link-physical": PHYSICAL}


def closed_form_terms(kind, m1, m2, l1, l2, g, q0, q1, v0, v1, grav, sin, cos):
    """M(q), C(q, q̇), G(q) and ``b = C(q, q̇) q̇ + G(q)`` of a closed-form two-link.

    Parameters
    ----------
    kind : int
        ``PRINTED`` or ``PHYSICAL`` (:data:`CLOSED_FORM_CODES`).
    m1, m2, l1, l2, g : float
        Masses (already multiplied by the bodies' mass scales) [kg], lengths [m], gravity
        [m/s²].
    q0, q1, v0, v1 : float
        Joint positions [rad] and velocities [rad/s].
    grav : bool
        Include G (else G = 0 and ``b = C q̇``).
    sin, cos : callable
        ``numpy.sin``, ``numpy.cos`` (:class:`flexjoint.links.ClosedFormLinks`); the compiled
        ``_sin``, ``_cos`` of :mod:`flexjoint._kernels.closed_forms`; ``sympy.sin``,
        ``sympy.cos`` (:mod:`flexjoint.symbolic.links`).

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
