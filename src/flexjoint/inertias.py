"""Rotational inertias that break the triangle inequality: how much, and the nearest physical one.

The principal moments ``I1 ≤ I2 ≤ I3`` [kg·m²] of a real body's rotational inertia about its
centre of mass satisfy ``I1 + I2 ≥ I3`` (each moment is an integral of squared distances to an
axis; ``I1 + I2 − I3 = 2 ∫ z² dm ≥ 0`` along the third principal axis). CAD exports of nearly
rod-like or nearly flat links often break it by a fraction of a percent: the tensor is positive
definite, the dynamics (``M(q)``) are still well defined, but no body has that inertia.

:func:`triangle_violation` measures it, :func:`nearest_physical_inertia` repairs it, and
:data:`INERTIA_MODES` are the policies of :func:`flexjoint.load` (``inertia=``).

The repair (``inertia="repair"``) is the *nearest* physical inertia in the Frobenius norm: the set
``{X ⪰ 0 : tr(X)·1 − 2X ⪰ 0}`` of physical inertias is a closed convex cone whose membership
depends only on the eigenvalues, so the nearest point keeps the principal axes and moves the
moments to the nearest point of the half-space ``I1 + I2 − I3 ≥ 0``: with the deficit
``d = I3 − I1 − I2 > 0``,

    I1' = I1 + d/3,   I2' = I2 + d/3,   I3' = I3 − d/3,

which makes ``I1' + I2' = I3'`` (the flat-body limit), keeps the order of the moments and every
moment positive, and changes the tensor by ``‖ΔI‖_F = d/√3`` — less than raising the two small
moments (``d/√2``) or lowering the large one (``d``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["INERTIA_MODES", "InertiaNote", "inertia_problem", "triangle_violation", "nearest_physical_inertia",
           "excess"]

FloatArray = NDArray[np.float64]

#: ``inertia=`` of :func:`flexjoint.load`: what to do with a link inertia that is positive
#: semi-definite but breaks the triangle inequality. ``"warn"`` (default): one warning line per
#: link, used as given (as Pinocchio does); ``"repair"``: replaced by
#: :func:`nearest_physical_inertia`, one warning line per link; ``"strict"``: refused
#: (:class:`flexjoint.errors.InvalidModel`).
INERTIA_MODES: tuple[str, ...] = ("warn", "repair", "strict")


@dataclass(frozen=True)
class InertiaNote:
    """A link whose rotational inertia breaks the triangle inequality, and what was done.

    Attributes
    ----------
    link : str
        The URDF link.
    moments : tuple of float
        Its principal moments ``(I1, I2, I3)`` [kg·m²], ascending, as given.
    violation : float
        ``(I3 − I1 − I2) / (I1 + I2)``: how far ``I3`` exceeds ``I1 + I2``, relative (``inf`` when
        ``I1 + I2 = 0``).
    repaired : tuple of float or None
        The principal moments after the repair (``inertia="repair"``), else ``None`` (used as
        given).
    """

    link: str
    moments: tuple[float, float, float]
    violation: float
    repaired: tuple[float, float, float] | None = None

    def describe(self) -> str:
        """One line: the link, the moments, the violation and what was done."""
        moments = ", ".join(f"{m:.6g}" for m in self.moments)
        text = (f"link '{self.link}': principal moments ({moments}) kg·m² break the triangle "
                f"inequality I1 + I2 >= I3 ({excess(self.violation)})")
        if self.repaired is None:
            return text + "; used as given"
        new = ", ".join(f"{m:.6g}" for m in self.repaired)
        return text + f"; repaired to ({new}) kg·m², the nearest physical inertia"


def excess(violation: float) -> str:
    """``"I3 exceeds I1 + I2 by 0.8 %"`` (or ``"… I1 + I2 = 0"`` for an infinite violation)."""
    if np.isinf(violation):
        return "I3 > 0 = I1 + I2"
    return f"I3 exceeds I1 + I2 by {100 * violation:.3g} %"


def _moments(inertia: ArrayLike) -> tuple[FloatArray, FloatArray]:
    matrix = np.asarray(inertia, dtype=np.float64)
    if matrix.shape != (3, 3) or not np.isfinite(matrix).all():
        raise ValueError(f"inertia must be a finite 3×3 matrix [kg·m²]; got {np.shape(matrix)}")
    return np.linalg.eigh(0.5 * (matrix + matrix.T))


def triangle_violation(inertia: ArrayLike) -> float:
    """``(I3 − I1 − I2) / (I1 + I2)`` of a rotational inertia's principal moments ``I1 ≤ I2 ≤ I3``.

    Positive when the triangle inequality ``I1 + I2 ≥ I3`` fails (by that fraction of
    ``I1 + I2``), zero or negative when it holds; ``inf`` when ``I1 + I2 = 0 < I3``.

    Parameters
    ----------
    inertia
        A symmetric 3×3 rotational inertia [kg·m²].
    """
    w = _moments(inertia)[0]
    deficit = float(w[2] - w[0] - w[1])
    small = float(w[0] + w[1])
    if small > 0.0:
        return deficit / small
    return np.inf if deficit > 0.0 else 0.0


def nearest_physical_inertia(inertia: ArrayLike) -> FloatArray:
    """The physical rotational inertia nearest to ``inertia`` in the Frobenius norm [kg·m²].

    For an inertia that satisfies the triangle inequality, ``inertia`` itself (symmetrized); for
    one that breaks it by ``d = I3 − I1 − I2 > 0``, the same principal axes with the moments
    ``(I1 + d/3, I2 + d/3, I3 − d/3)`` (module docstring: the projection onto the convex cone of
    physical inertias, ``‖ΔI‖_F = d/√3``).

    Parameters
    ----------
    inertia
        A symmetric positive semi-definite 3×3 matrix [kg·m²].

    Returns
    -------
    numpy.ndarray
        ``(3, 3)``, symmetric.
    """
    w, V = _moments(inertia)
    deficit = w[2] - w[0] - w[1]
    if not deficit > 0.0:
        return np.asarray(0.5 * (np.asarray(inertia, float) + np.asarray(inertia, float).T))
    shifted = w + deficit / 3.0 * np.array([1.0, 1.0, -1.0])
    out = (V * shifted) @ V.T
    return 0.5 * (out + out.T)


def inertia_problem(
    inertia: ArrayLike, *, rtol: float = 1e-12, atol: float = 0.0, allow_singular: bool = False
) -> str | None:
    """What makes a rotational inertia about the centre of mass [kg·m²] unphysical, or ``None``.

    Physical: a symmetric 3×3 matrix, positive definite (``allow_singular``: semi-definite, so a
    point mass with zero inertia passes), whose principal moments satisfy the triangle inequality
    ``I_a + I_b ≥ I_c``; symmetry, semi-definiteness and the inequality are checked up to
    ``rtol`` times the sum of the moments' magnitudes plus ``atol``.

    Returns
    -------
    str or None
        A predicate that completes "an inertia that …": ``"is not a symmetric 3×3 matrix"``,
        ``"is not positive definite"`` (or ``"is not positive semi-definite"``) or
        ``"breaks the triangle inequality I1 + I2 >= I3"``; ``None`` when physical.
    """
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape != (3, 3) or not (np.abs(inertia - inertia.T).max()  # NaN fails too
                                       <= rtol * abs(np.trace(inertia)) + atol):
        return "is not a symmetric 3×3 matrix"
    w = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    tol = rtol * max(float(np.sum(np.abs(w))), np.finfo(float).tiny) + atol
    if allow_singular and not w[0] >= -tol:
        return "is not positive semi-definite"
    if not allow_singular and not w[0] > 0:
        return "is not positive definite"
    if not w[0] + w[1] >= w[2] - tol:
        return "breaks the triangle inequality I1 + I2 >= I3"
    return None
