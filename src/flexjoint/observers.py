r"""Generalized proportional-integral observer (GPIO, eq. 6) of order m; the ESO (eq. 23) is m = 1.

Per joint j the observer runs on the chain of eq. (5), ``Λ⁗ = ατ + ξ`` with ``ξ^(m) ≈ 0``. Its
state, input and measurement are

- ``z = (Λ̂_0, Λ̂_1, Λ̂_2, Λ̂_3, ξ̂_0, …, ξ̂_{m−1})`` (length ``N = m + 4``; units rad·s⁻ᵏ for
  ``Λ̂_k`` and rad·s⁻⁴⁻ᵏ for ``ξ̂_k``),
- ``u = (α_0 τ)_j``, the joint's component of the n-vector ``α_0(q) τ`` (rad/s⁴), with the
  torque actually applied,
- ``y = q_j``, the measured link position (rad).

Continuous time: ``ż = (A_0 − l c) z + b u + l y`` with ``A_0`` the shift matrix, ``c = e_0ᵀ``,
``b = e_3`` and ``l_k = L_{m+3−k}`` (eq. 6). Its characteristic polynomial is
``s^{m+4} + L_{m+3} s^{m+3} + … + L_0``.

Discretizations (sampling period ``dt``), all of the form, per joint,

.. math:: z_{k+1} = A_d z_k + B_d \begin{bmatrix} u_k \\ y_k \end{bmatrix}

``"zoh"``
    Exact discretization of the continuous observer for ``(u, y)`` held constant over the
    sample: ``[[A_d, B_d], [0, I]] = expm([[F, G], [0, 0]] dt)``. The matrix exponential is taken
    in the coordinate-scaled basis ``z̃_k = z_k / ρ^k`` (``ρ = L_0^{1/N}``, equal to ω_o for
    bandwidth gains), where the augmented matrix has entries of order ρ instead of ω_o⁹ ≈ 2.6·10¹⁴;
    see :func:`discretize`. The plant's ``y`` is *not* held between samples, so on sampled data
    this observer lags the true state by about half a sample (an O(dt) residual, even on an exact
    chain).
``"euler"``
    Forward Euler: ``A_d = I + F dt``, ``B_d = G dt`` (first-order accurate).
``"matched"``
    A discrete GPIO built on the exact sampled chain (``Φ = expm(A_0 dt)``, ``Γ``) with the
    predictor form ``z_{k+1} = Φ z_k + Γ u_k + K (y_k − c z_k)`` and ``K`` placing the poles of
    ``Φ − K c`` at ``e^{λ_i dt}``, the images of the continuous poles (the same poles as
    ``"zoh"``; the discrete ESO of Miklosovic, Radke & Gao, ACC 2006, generalized to order m). On a
    chain with polynomial ξ of degree < m and ZOH input it is exact: the estimation error obeys
    ``e_{k+1} = (Φ − K c) e_k`` and decays to rounding level.

Loop order within a sample (what the compiled loop should do): at ``t_k`` measure ``y_k``; the
controller uses the current ``z_k``; apply and saturate ``τ_k``; then
``z_{k+1} = A_d z_k + B_d (u_k, y_k)`` with ``u_k = (α_0(y_k) τ_k,applied)``.

Layout: the state of all joints is ``z`` of shape ``(n, m+4)`` (joint-major, row j is joint j's
``(Λ̂_0, …, ξ̂_{m−1})``), matching ``Ad`` ``(n, m+4, m+4)`` and ``Bd`` ``(n, m+4, 2)``:
``z_{k+1}[j] = Ad[j] @ z_k[j] + Bd[j] @ (u_j, y_j)``.
"""

from __future__ import annotations

import functools
import math
import threading
from typing import NamedTuple

import numba
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from threadpoolctl import ThreadpoolController

from .gains import ObserverGains

__all__ = ["GPIO", "ESO", "GPIOEstimates", "discretize", "gpio_step", "DISCRETIZATIONS"]

#: Accepted ``discretization`` names.
from .gains import DISCRETIZATIONS  # noqa: E402  (the names live with the gains: see there)


class GPIOEstimates(NamedTuple):
    """Named views of a GPIO state ``z`` of shape (n, m+4), joints last.

    Attributes
    ----------
    Lambda : ndarray, shape (4, n)
        ``Λ̂_0 … Λ̂_3``: link position, velocity, acceleration, jerk estimates (rad·s⁻ᵏ).
    xi : ndarray, shape (m, n)
        ``ξ̂_0 … ξ̂_{m−1}``: lumped disturbance (rad/s⁴) and its derivatives.
    """

    Lambda: np.ndarray
    xi: np.ndarray


def continuous_matrices(L_joint: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous GPIO matrices of one joint: ``F = A_0 − l c`` (N, N) and ``G = [b, l]`` (N, 2).

    Parameters
    ----------
    L_joint : ndarray, shape (m+4,)
        ``L_0 … L_{m+3}`` of the joint.
    m : int
        GPIO order.
    """
    N = m + 4
    l = np.asarray(L_joint, dtype=float)[::-1]  # l_k = L_{m+3−k}
    F = np.eye(N, k=1)
    F[:, 0] -= l
    G = np.zeros((N, 2))
    G[3, 0] = 1.0
    G[:, 1] = l
    return F, G


def _scale(L_joint: np.ndarray) -> float:
    """Frequency scale ``ρ = L_0^{1/N}`` (geometric mean of the observer pole moduli), rad/s."""
    return float(L_joint[0]) ** (1.0 / len(L_joint))


def _chain(N: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretization ``(Φ, Γ)`` of the chain ``ż = A_0 z + e_3 u`` (A_0 nilpotent)."""
    Phi = np.zeros((N, N))
    for k in range(N):
        Phi += np.eye(N, k=k) * dt**k / math.factorial(k)
    Gamma = np.zeros(N)
    for i in range(4):
        Gamma[i] = dt ** (4 - i) / math.factorial(4 - i)
    return Phi, Gamma


@functools.cache
def _blas() -> ThreadpoolController:
    """The process's BLAS libraries (found once: ≈ 3 ms)."""
    return ThreadpoolController()


_BLAS_LIMIT = threading.Lock()  # the thread limit is process-wide: one limit at a time


def _expm(M: np.ndarray) -> np.ndarray:
    """``scipy.linalg.expm`` with BLAS on one thread.

    LAPACK's solve inside ``expm`` runs on every OpenBLAS thread even for the GPIO's 11 × 11
    matrix, and OpenBLAS's threads then spin for a while after the call: during the closed loop
    that follows, on the 2-core machine, the spinning thread took the second core from the loop's
    signal sampling (a printed-plant run of 10 s took 1.45× as long).
    """
    with _BLAS_LIMIT, _blas().limit(limits=1, user_api="blas"):
        return scipy.linalg.expm(M)


def discretize(
    L_joint: ArrayLike, m: int, dt: float, method: str = "zoh", scaled: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete GPIO matrices of one joint.

    Parameters
    ----------
    L_joint : array_like, shape (m+4,)
        Observer coefficients ``L_0 … L_{m+3}`` (eq. 6).
    m : int
        GPIO order.
    dt : float
        Sampling period (s).
    method : {"zoh", "euler", "matched"}
        See the module docstring.
    scaled : bool, optional
        For ``"zoh"``: take the matrix exponential in the basis ``z̃_k = z_k/ρ^k`` (default;
        ``False`` exponentiates the raw augmented matrix, kept for the conditioning comparison).

    Returns
    -------
    Ad : ndarray, shape (m+4, m+4)
    Bd : ndarray, shape (m+4, 2)
        Columns: input ``u = (α_0 τ)_j`` and measurement ``y = q_j``.
    """
    L_joint = np.asarray(L_joint, dtype=float)
    if method not in DISCRETIZATIONS:
        raise ValueError(f"discretization must be one of {DISCRETIZATIONS}, got {method!r}")
    Ad, Bd = _discretized(L_joint.shape, L_joint.tobytes(), int(m), float(dt), method, bool(scaled))
    return Ad.copy(), Bd.copy()


@functools.lru_cache(maxsize=1024)
def _discretized(shape: tuple, L_bytes: bytes, m: int, dt: float, method: str,
                 scaled: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`discretize`'s matrices, computed once per coefficients (their exact bytes), order,
    period and method (read-only; :func:`discretize` returns copies). Every joint of a GPIO with
    shared gains, and every run of a sweep or of ``reproduce`` with the same observer, would
    otherwise take the matrix exponential and the pole placement again: 0.9 ms a joint, a third
    of a run's preparation."""
    L_joint = np.frombuffer(L_bytes, dtype=float).reshape(shape).copy()
    Ad, Bd = _discretize(L_joint, m, dt, method, scaled)
    Ad, Bd = np.array(Ad), np.array(Bd)
    for a in (Ad, Bd):
        a.setflags(write=False)
    return Ad, Bd


def _discretize(L_joint: np.ndarray, m: int, dt: float, method: str,
                scaled: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`discretize` computed (no cache)."""
    N = m + 4
    F, G = continuous_matrices(L_joint, m)
    if method == "euler":
        return np.eye(N) + F * dt, G * dt
    if method == "zoh":
        M = np.zeros((N + 2, N + 2))
        M[:N, :N] = F
        M[:N, N:] = G
        if not scaled:
            E = _expm(M * dt)
            return E[:N, :N], E[:N, N:]
        rho = _scale(L_joint)
        # z̃_k = z_k ρ^{−k}, ũ = u ρ^{−4}, ỹ = y: every entry of D M D⁻¹ is O(ρ)
        d = np.concatenate((rho ** -np.arange(N, dtype=float), [rho**-4.0, 1.0]))
        E = _expm((d[:, None] * M / d[None, :]) * dt)
        E = E / d[:, None] * d[None, :]
        return E[:N, :N], E[:N, N:]
    return _matched(L_joint, m, dt)


def _matched(L_joint: np.ndarray, m: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Predictor-form discrete GPIO on the exact sampled chain, poles ``e^{λ_i dt}``.

    Ackermann's formula in δ-form (``Φ = I + dt A_δ``) and in the scaled basis with normalized
    frequency ``s/ρ``, where all matrices are O(1) and the observability matrix is triangular
    with unit diagonal.
    """
    N = m + 4
    rho = _scale(L_joint)
    d = rho ** -np.arange(N, dtype=float)
    Ad_zoh, _ = discretize(L_joint, m, dt, "zoh")
    # δ-form of the target closed loop, scaled: eigenvalues (e^{λ dt} − 1)/(dt ρ) = O(1)
    target = (d[:, None] * Ad_zoh / d[None, :] - np.eye(N)) / (dt * rho)
    phi = np.real(np.poly(target))  # descending characteristic polynomial coefficients
    Phi, Gamma = _chain(N, dt)
    A_hat = (d[:, None] * (Phi - np.eye(N)) / d[None, :]) / (dt * rho)  # Toeplitz, O(1) entries
    obs = np.empty((N, N))
    row = np.zeros(N)
    row[0] = 1.0
    for k in range(N):
        obs[k] = row
        row = row @ A_hat
    phi_A = np.zeros((N, N))
    for coef in phi:  # Horner: φ(Â)
        phi_A = phi_A @ A_hat + coef * np.eye(N)
    K_hat = phi_A @ np.linalg.solve(obs, np.eye(N)[:, -1])
    K = dt * rho * K_hat / d  # back to raw units: K_k = dt ρ^{k+1} K̂_k
    Ad = Phi.copy()
    Ad[:, 0] -= K
    Bd = np.column_stack((Gamma, K))
    return Ad, Bd


@numba.njit(cache=True)
def gpio_step(Ad: np.ndarray, Bd: np.ndarray, z: np.ndarray, u: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """One GPIO sample for all joints (numba): ``out[j] = Ad[j] z[j] + Bd[j] (u_j, y_j)``.

    Parameters
    ----------
    Ad : float64 (n, N, N)
    Bd : float64 (n, N, 2)
    z : float64 (n, N)
        Current state.
    u : float64 (n,)
        ``α_0 τ`` with the applied torque (rad/s⁴).
    y : float64 (n,)
        Measured link positions (rad).
    out : float64 (n, N)
        Next state (must not alias ``z``).

    Notes
    -----
    The default order m = 5 (N = 9) has its own inlined copy of the sums with the size the
    constant 9, which LLVM unrolls (the same sums in the same order: the same numbers); the
    printed plant's observer step 0.080 → 0.070 µs and 0.119 → 0.102 µs (medians of 20
    alternations, 2-core EPYC, 2026-12-25 08:24 and 09:29 UTC).
    """
    N = Ad.shape[1]
    if N == 9:
        _gpio_rows(Ad, Bd, z, u, y, out, 9)
    else:
        _gpio_rows(Ad, Bd, z, u, y, out, N)


@numba.njit(cache=True, inline="always")
def _gpio_rows(Ad, Bd, z, u, y, out, N):
    """:func:`gpio_step`'s sums for an observer of N states."""
    for j in range(Ad.shape[0]):
        for a in range(N):
            acc = Bd[j, a, 0] * u[j] + Bd[j, a, 1] * y[j]
            for b in range(N):
                acc += Ad[j, a, b] * z[j, b]
            out[j, a] = acc


class GPIO:
    """Generalized proportional-integral observer of eq. (6), all joints, sampled.

    Parameters
    ----------
    n : int
        Number of joints.
    m : int
        Order (number of disturbance states); paper: 5. ``m = 1`` is the ESO of eq. (23).
    gains : ObserverGains or float or array_like (n,)
        Coefficients ``L``, or a bandwidth ``ω_o`` (rad/s) for ``(s + ω_o)^{m+4}``; paper: 40.
    dt : float
        Sampling period (s); paper: 1e-4.
    discretization : {"matched", "zoh", "euler"}
        See the module docstring; default ``"matched"`` (exact on the sampled chain; ``"zoh"``
        holds y over the sample and carries a gain-amplified bias on sampled data).

    Attributes
    ----------
    Ad : ndarray float64, shape (n, m+4, m+4), read-only
    Bd : ndarray float64, shape (n, m+4, 2), read-only
        Per-joint discrete matrices; ``Bd[j][:, 0]`` multiplies ``u_j = (α_0 τ)_j``,
        ``Bd[j][:, 1]`` multiplies ``y_j = q_j``.
    F : ndarray, shape (n, m+4, m+4)
    G : ndarray, shape (n, m+4, 2)
        Continuous matrices ``ż = F z + G (u, y)``.
    """

    def __init__(
        self,
        n: int,
        m: int,
        gains: ObserverGains | float | ArrayLike,
        dt: float,
        discretization: str = "matched",
    ) -> None:
        if not isinstance(gains, ObserverGains):
            gains = ObserverGains.from_bandwidth(m, gains, n)
        if gains.n != n or gains.m != m:
            raise ValueError(f"gains are for n={gains.n}, m={gains.m}; the GPIO was asked for n={n}, m={m}")
        dt_arr = np.asarray(dt, dtype=float)
        if dt_arr.ndim != 0 or not np.isfinite(dt_arr) or dt_arr <= 0:
            raise ValueError(f"dt must be a finite scalar > 0 (s), got {dt!r}")
        if discretization not in DISCRETIZATIONS:
            raise ValueError(f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}")
        self.n, self.m, self.order = int(n), int(m), int(m) + 4
        self.gains = gains
        self.dt = float(dt_arr)
        self.discretization = discretization
        N = self.order
        self.F = np.empty((n, N, N))
        self.G = np.empty((n, N, 2))
        self.Ad = np.empty((n, N, N))
        self.Bd = np.empty((n, N, 2))
        for j in range(n):
            self.F[j], self.G[j] = continuous_matrices(gains.L[:, j], m)
            self.Ad[j], self.Bd[j] = discretize(gains.L[:, j], m, self.dt, discretization)
        for a in (self.F, self.G, self.Ad, self.Bd):
            a.setflags(write=False)

    def initial_state(self, Lambda0: ArrayLike | None = None) -> np.ndarray:
        """Initial observer state, shape (n, m+4), float64.

        Parameters
        ----------
        Lambda0 : array_like, shape (n,) or (k, n) with k ≤ m+4, optional
            Initial ``Λ̂_0`` (e.g. the first measured q), or the first k states per joint as
            rows (e.g. the reference jets ``q_r, q̇_r, …`` of shape (5, n)); the rest is zero.
            Default all zero.
        """
        z = np.zeros((self.n, self.order))
        if Lambda0 is not None:
            a = np.asarray(Lambda0, dtype=float)
            a = a[None] if a.ndim == 1 else a
            if a.ndim != 2 or a.shape[1] != self.n or a.shape[0] > self.order or not np.all(np.isfinite(a)):
                raise ValueError(f"Lambda0 must be finite, shape (n,) or (k ≤ {self.order}, n={self.n}), got {np.shape(Lambda0)}")
            z[:, : a.shape[0]] = a.T
        return z

    def step(self, z: np.ndarray, u: ArrayLike, y: ArrayLike) -> np.ndarray:
        """One sample: ``z_{k+1}[j] = Ad[j] z_k[j] + Bd[j] (u_j, y_j)``.

        Parameters
        ----------
        z : ndarray, shape (n, m+4)
        u : array_like, shape (n,)
            ``α_0 τ`` with the applied torque (rad/s⁴).
        y : array_like, shape (n,)
            Measured link positions (rad).

        Returns
        -------
        ndarray, shape (n, m+4)
        """
        uy = np.stack((np.broadcast_to(np.asarray(u, float), (self.n,)), np.broadcast_to(np.asarray(y, float), (self.n,))))
        return np.einsum("jab,jb->ja", self.Ad, z) + np.einsum("jab,bj->ja", self.Bd, uy)

    def estimates(self, z: np.ndarray) -> GPIOEstimates:
        """Named views ``(Lambda (4, n), xi (m, n))`` of a state ``z`` (n, m+4)."""
        z = np.asarray(z)
        if z.shape != (self.n, self.order):
            raise ValueError(f"z must have shape ({self.n}, {self.order}), got {z.shape}")
        return GPIOEstimates(z[:, :4].T, z[:, 4:].T)

    def __repr__(self) -> str:
        return f"GPIO(n={self.n}, m={self.m}, dt={self.dt}, discretization={self.discretization!r})"


def ESO(n: int, gains: ObserverGains | float | ArrayLike, dt: float, discretization: str = "matched") -> GPIO:
    """Extended state observer of eq. (23): the GPIO with m = 1 (ADRC's observer; paper ω_o = 40)."""
    return GPIO(n, 1, gains, dt, discretization)
