"""Gain design by bandwidth (binomial pole placement) and Hurwitz checks.

Both the GPIO (eq. 6) and the CSMC/ADRC tracking loop (eqs. 12–13, 22) are tuned by placing every
pole of a monic polynomial at ``−ω``, i.e. by the coefficients of ``(s + ω)^order``. Coefficient
arrays are stored *ascending, without the leading 1*: row ``i`` is the coefficient of ``s^i``,
joints last. So

- observer: ``s^{m+4} + L_{m+3} s^{m+3} + … + L_1 s + L_0`` (eq. 6; the paper prints the second
  term as ``L_{(m+3)k} s^3``, a typo for ``s^{m+3}``) → :attr:`ObserverGains.L` of shape (m+4, n);
- controller: ``s^4 + H_3 s^3 + H_2 s^2 + H_1 s + H_0`` (eqs. 12–13) → :attr:`ControllerGains.H`
  of shape (4, n).

The paper's values (Section 4): GPIO m = 5, ``L`` from ``(s + 40)^9``; ``H`` from ``(s + 9)^4``;
ADRC's ESO (m = 1) ``L`` from ``(s + 40)^5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["binomial", "hurwitz_check", "ObserverGains", "ControllerGains", "DISCRETIZATIONS"]

#: How a GPIO's continuous design (these gains) becomes the sampled observer
#: (:func:`flexjoint.observers.discretize`): exact zero-order hold, forward Euler, or the matched
#: discretization (poles mapped by e^{λ dt}). Defined here, with the gains and without the
#: observer's compiled code, so the command line can offer the names without loading it.
DISCRETIZATIONS = ("zoh", "euler", "matched")


def binomial(order: int, bandwidth: ArrayLike) -> np.ndarray:
    """Non-leading coefficients of ``(s + ω)^order``, ascending.

    Parameters
    ----------
    order : int
        Polynomial degree, ≥ 1.
    bandwidth : float or array_like, shape (n,)
        ``ω`` (rad/s), > 0; one per joint for an array.

    Returns
    -------
    ndarray, shape (order,) or (order, n)
        ``c[i] = C(order, i) ω^(order−i)``: ``c[0] = ω^order``, …, ``c[order−1] = order·ω``.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"order must be an integer ≥ 1, got {order!r}")
    w = np.asarray(bandwidth, dtype=float)
    if w.ndim > 1:
        raise ValueError(f"bandwidth must be a scalar or shape (n,), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(f"bandwidth must be finite and > 0 (rad/s), got {bandwidth!r}")
    return np.array([math.comb(int(order), i) * w ** (order - i) for i in range(int(order))])


def _routh_first_column(p: np.ndarray) -> np.ndarray:
    """First column of the Routh array of a polynomial, coefficients *descending* (p[0] ≠ 0)."""
    deg = len(p) - 1
    width = deg // 2 + 1
    rows = np.zeros((deg + 1, width + 1))
    rows[0, : len(p[0::2])] = p[0::2]
    rows[1, : len(p[1::2])] = p[1::2]
    for r in range(2, deg + 1):
        a, b = rows[r - 2], rows[r - 1]
        if b[0] == 0.0:  # a zero pivot: not strictly Hurwitz
            rows[r:, 0] = 0.0
            break
        rows[r, :-1] = (b[0] * a[1:] - a[0] * b[1:]) / b[0]
    return rows[:, 0]


def hurwitz_check(coeffs: ArrayLike, name: str, margin: float = 0.0) -> np.ndarray:
    """Check that ``s^N + c[N−1] s^{N−1} + … + c[0]`` is Hurwitz for every joint.

    The decision is the Routh–Hurwitz criterion (all entries of the first column of the Routh
    array positive), run on the polynomial with its variable scaled by ``ρ = |c0|^{1/N}`` (the
    geometric mean of the root moduli), so that gains such as ``ω_o^9 ≈ 2.6·10¹⁴`` do not spoil
    the arithmetic. With ``margin > 0`` the shifted polynomial ``p(s − margin)`` is tested, i.e.
    every root must satisfy ``Re s < −margin``.

    Parameters
    ----------
    coeffs : array_like, shape (N,) or (N, n)
        Ascending non-leading coefficients (as :func:`binomial` returns), one column per joint.
    name : str
        Argument name used in the error message.
    margin : float, optional
        Required stability margin (rad/s), ≥ 0.

    Returns
    -------
    ndarray, shape (N, n)
        The coefficients as a float64 array (a 1-D input becomes one column).

    Raises
    ------
    ValueError
        Naming ``name``, the offending joint, its roots and why (non-finite, wrong shape, or a
        non-positive Routh entry).
    """
    c = np.array(coeffs, dtype=float)
    if c.ndim == 1:
        c = c[:, None]
    if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
        raise ValueError(f"{name}: expected coefficients of shape (order, n), got {np.shape(coeffs)}")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name}: coefficients must be finite, got {c.tolist()}")
    margin = float(margin)
    if not np.isfinite(margin) or margin < 0:
        raise ValueError(f"margin must be finite and ≥ 0 (rad/s), got {margin!r}")
    order = c.shape[0]
    for k in range(c.shape[1]):
        desc = np.concatenate(([1.0], c[::-1, k]))  # s^N + … descending
        if margin > 0:
            desc = _shift(desc, -margin)  # q(s) = p(s − margin)
        rho = abs(desc[-1]) ** (1.0 / order) if desc[-1] != 0 else 1.0
        scaled = desc / rho ** np.arange(order + 1)  # p(ρ s̃)/ρ^N
        first = _routh_first_column(scaled)
        if not np.all(first > 1e-12 * np.max(np.abs(scaled))):
            roots = np.roots(np.concatenate(([1.0], c[::-1, k])))
            worst = int(np.argmax(first <= 1e-12 * np.max(np.abs(scaled))))
            need = "Re s < 0" if margin == 0 else f"Re s < −{margin}"
            raise ValueError(
                f"{name}: joint {k}: s^{order} + ... with coefficients (ascending) {c[:, k].tolist()} "
                f"is not Hurwitz ({need}): Routh first column entry {worst} is {first[worst]:.3g} "
                f"≤ 0; roots {np.sort_complex(roots).round(6).tolist()}"
            )
    return c


def _shift(desc: np.ndarray, a: float) -> np.ndarray:
    """Coefficients (descending) of ``p(s + a)`` by Horner's rule on polynomials."""
    out = np.zeros(1)
    for coef in desc:
        out = np.polymul(out, [1.0, a])
        out[-1] += coef
    return out[-len(desc):]


def _per_joint_bandwidth(bandwidth: ArrayLike, n: int | None, name: str) -> np.ndarray:
    w = np.asarray(bandwidth, dtype=float)
    if w.ndim == 0:
        if n is None:
            raise ValueError(f"{name} is a scalar: pass n (number of joints) to broadcast it")
        w = np.full(_check_n(n), float(w))
    elif w.ndim != 1 or (n is not None and w.shape[0] != _check_n(n)):
        raise ValueError(f"{name} must be a scalar or shape ({n if n is not None else 'n'},), got shape {w.shape}")
    return w


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (number of joints) must be an integer ≥ 1, got {n!r}")
    return int(n)


@dataclass(frozen=True)
class ObserverGains:
    """GPIO coefficients ``L_0 … L_{m+3}`` of eq. (6), per joint.

    Attributes
    ----------
    m : int
        GPIO order (number of disturbance states ξ_0 … ξ_{m−1}); the ESO of eq. (23) is m = 1.
    L : ndarray, shape (m+4, n), read-only
        ``L[i]`` multiplies ``s^i`` in ``s^{m+4} + L_{m+3} s^{m+3} + … + L_0`` (Hurwitz checked).
        In eq. (6) the output error ``Λ̂_0 − Λ_0`` is injected into state ``k`` of
        ``(Λ̂_0, …, Λ̂_3, ξ̂_0, …, ξ̂_{m−1})`` with gain ``L_{m+3−k}``.
    """

    m: int
    L: np.ndarray

    def __post_init__(self) -> None:
        if isinstance(self.m, bool) or not isinstance(self.m, (int, np.integer)) or self.m < 1:
            raise ValueError(f"m (GPIO order) must be an integer ≥ 1, got {self.m!r}")
        L = np.array(self.L, dtype=float)
        if L.ndim != 2 or L.shape[0] != self.m + 4:
            raise ValueError(f"L must have shape (m+4, n) = ({self.m + 4}, n) for m = {self.m}, got {L.shape}")
        L = hurwitz_check(L, "L")
        L.setflags(write=False)
        object.__setattr__(self, "m", int(self.m))
        object.__setattr__(self, "L", L)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.L.shape[1]

    @classmethod
    def from_bandwidth(cls, m: int, bandwidth: ArrayLike, n: int | None = None) -> "ObserverGains":
        """All m+4 observer poles at ``−ω_o``: ``L`` from ``(s + ω_o)^{m+4}``.

        Parameters
        ----------
        m : int
            GPIO order (paper: 5; ESO: 1).
        bandwidth : float or array_like, shape (n,)
            ``ω_o`` (rad/s), paper: 40.
        n : int, optional
            Number of joints; required when ``bandwidth`` is a scalar.
        """
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
            raise ValueError(f"m (GPIO order) must be an integer ≥ 1, got {m!r}")
        w = _per_joint_bandwidth(bandwidth, n, "bandwidth (ω_o)")
        return cls(int(m), binomial(int(m) + 4, w))

    @classmethod
    def from_coefficients(cls, L: ArrayLike) -> "ObserverGains":
        """Explicit coefficients, shape (m+4, n) (or (m+4,) for one joint); m = rows − 4."""
        L = np.array(L, dtype=float)
        if L.ndim == 1:
            L = L[:, None]
        if L.ndim != 2 or L.shape[0] < 5:
            raise ValueError(f"L must have shape (m+4, n) with m ≥ 1, got {L.shape}")
        return cls(L.shape[0] - 4, L)


@dataclass(frozen=True)
class ControllerGains:
    """Tracking-loop coefficients ``H_0 … H_3`` of eqs. (12), (13) and (22), per joint.

    Attributes
    ----------
    H : ndarray, shape (4, n), read-only
        ``H[i]`` multiplies ``s^i`` in ``s^4 + H_3 s^3 + H_2 s^2 + H_1 s + H_0`` (Hurwitz checked);
        in eq. (13) ``H_i`` weighs the error ``Λ_r^(i) − Λ̂_i`` (``H_0``: ``Λ_r − Λ_0``, measured).
    """

    H: np.ndarray

    def __post_init__(self) -> None:
        H = np.array(self.H, dtype=float)
        if H.ndim != 2 or H.shape[0] != 4:
            raise ValueError(f"H must have shape (4, n), got {H.shape}")
        H = hurwitz_check(H, "H")
        H.setflags(write=False)
        object.__setattr__(self, "H", H)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.H.shape[1]

    @classmethod
    def from_bandwidth(cls, bandwidth: ArrayLike, n: int | None = None) -> "ControllerGains":
        """All four closed-loop error poles at ``−ω_c``: ``H`` from ``(s + ω_c)^4``.

        Parameters
        ----------
        bandwidth : float or array_like, shape (n,)
            ``ω_c`` (rad/s), paper: 9.
        n : int, optional
            Number of joints; required when ``bandwidth`` is a scalar.
        """
        return cls(binomial(4, _per_joint_bandwidth(bandwidth, n, "bandwidth (ω_c)")))

    @classmethod
    def from_coefficients(cls, H: ArrayLike) -> "ControllerGains":
        """Explicit coefficients, shape (4, n) (or (4,) for one joint)."""
        H = np.array(H, dtype=float)
        return cls(H[:, None] if H.ndim == 1 else H)
