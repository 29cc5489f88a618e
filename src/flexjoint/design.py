r"""Controller design from the robot: input-gain margins of the sampled GPIO + law loop.

The analysis here is the linear, frozen-time view of the closed loop of eq. (4),
``Λ⁗ = α τ + ξ``, with the nominal ``α0`` the law inverts:

:func:`input_gain_margin`
    the interval of input-gain ratios ``r = α/α0`` for which the GPIO(m) + eq. (13) loop on the
    chain ``Λ⁗ = r α0 τ`` is stable;
:func:`alpha_ratio`
    the eigenvalues of ``α(t) α0⁻¹`` a scenario's parameter variation produces along its
    reference;
:func:`frozen_growth_rate`
    the largest real part of the full flexible plant + GPIO + law, linearized with the
    parameters frozen at t.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["input_gain_margin", "alpha_ratio", "frozen_growth_rate"]




def _chain_closed_loop(m: int, omega_o: float, omega_c: float, g: float) -> np.ndarray:
    """Continuous closed loop of one joint on the chain Λ⁗ = g·α0 τ (ξ = (g − 1)α0τ), GPIO of
    order m and eq. (13)'s linear part (τ_v = 0, regulation): state (Λ0…Λ3, z)."""
    from .gains import ControllerGains, ObserverGains
    from .observers import continuous_matrices

    L = ObserverGains.from_bandwidth(m, omega_o, 1).L[:, 0]
    H = ControllerGains.from_bandwidth(omega_c, 1).H[:, 0]
    F, G = continuous_matrices(L, m)
    N = m + 4
    kx = np.zeros(4)
    kx[0] = -H[0]
    kz = np.zeros(N)
    kz[1:4] = -H[1:4]
    kz[4] = -1.0
    A = np.zeros((4 + N, 4 + N))
    A[0:3, 1:4] = np.eye(3)
    A[3, :4] += g * kx
    A[3, 4:] += g * kz
    A[4:, 4:] = F + np.outer(G[:, 0], kz)
    A[4:, :4] += np.outer(G[:, 0], kx) + np.outer(G[:, 1], np.eye(4)[0])
    return A


def input_gain_margin(m: int, omega_o: float = 40.0, omega_c: float = 9.0) -> tuple[float, float]:
    """Interval of input-gain ratios ``g = α/α0`` around 1 for which the GPIO(m) + eq. (13) loop on
    the chain ``Λ⁗ = α τ`` is stable (frozen, unsaturated, τ_v = 0 as eq. 14 says).

    With ``α ≠ α0`` the lumped disturbance holds ``(α − α0)τ``: the observer feeds back on the
    law's own torque. Higher orders m estimate ξ with more phase lead and a resonant peak near
    ω_o, which shrinks this interval. Found on a 0.005 grid, refined by bisection (1e-4).
    """
    def stable(g):
        return np.linalg.eigvals(_chain_closed_loop(m, omega_o, omega_c, g)).real.max() < 0

    if not stable(1.0):
        return (math.nan, math.nan)

    def edge(direction):
        g_in = 1.0
        while True:
            g_out = g_in + direction * 0.005
            if g_out <= 0.0 or g_out > 10.0:
                return max(g_out, 0.0)
            if not stable(g_out):
                break
            g_in = g_out
        for _ in range(20):
            mid = 0.5 * (g_in + g_out)
            g_in, g_out = (mid, g_out) if stable(mid) else (g_in, mid)
        return 0.5 * (g_in + g_out)

    return (edge(-1.0), edge(+1.0))


def alpha_ratio(robot, scenario, t: np.ndarray) -> np.ndarray:
    """Eigenvalues (real parts, sorted) of ``α(t) α0⁻¹`` along the reference ``q = q_r(t)``,
    ``α = M(q)⁻¹ K J⁻¹`` with the scenario's true K(t), J(t), masses; shape (T, n)."""
    plant = scenario.true_plant(robot)
    qr = scenario.reference(t)
    out = np.empty((t.size, robot.n))
    a0d = np.diag(robot.K / robot.J)
    for i, ti in enumerate(t):
        K, J, _, s = plant.parameters(float(ti))
        M = robot.mass_matrix(qr[i], mass_scale=s)
        M0 = robot.mass_matrix(qr[i])
        a = np.linalg.solve(M, np.diag(np.asarray(K) / np.asarray(J)))
        a0 = np.linalg.solve(M0, a0d)
        out[i] = np.sort(np.linalg.eigvals(a @ np.linalg.inv(a0)).real)
    return out


def frozen_growth_rate(robot, scenario, t: np.ndarray, m: int = 5, omega_o: float = 40.0,
                       omega_c: float = 9.0) -> np.ndarray:
    """Largest real part [1/s] of the closed loop linearized at ``q = q_r(t)`` with the parameters
    frozen at t: the full flexible plant of eq. (1) (true M, K, J, B, gravity stiffness ∂G/∂q,
    Coriolis dropped), per-joint GPIO(m) and eq. (13)'s linear part with τ_v = 0 and no
    saturation. Positive: the frozen loop is unstable. Shape (T,)."""
    from .gains import ControllerGains, ObserverGains
    from .observers import continuous_matrices

    n = robot.n
    plant = scenario.true_plant(robot)
    qr = scenario.reference(t)
    L = ObserverGains.from_bandwidth(m, omega_o, 1).L[:, 0]
    H = ControllerGains.from_bandwidth(omega_c, 1).H[:, 0]
    F, G = continuous_matrices(L, m)
    N = m + 4
    nx, nz = 4 * n, n * N
    Kq = -H[0] * np.eye(n)
    Kz = np.zeros((n, nz))
    for j in range(n):
        Kz[j, j * N + 1:j * N + 4] = -H[1:4]
        Kz[j, j * N + 4] = -1.0
    iq, iv, ith, iw = (slice(k * n, (k + 1) * n) for k in range(4))
    out = np.empty(t.size)
    for i, ti in enumerate(t):
        K, J, B, s = (np.asarray(v, float) for v in plant.parameters(float(ti)))
        q = qr[i]
        M = robot.mass_matrix(q, mass_scale=s)
        a0i = np.linalg.inv(np.linalg.solve(robot.mass_matrix(q), np.diag(robot.K / robot.J)))
        Gq = np.empty((n, n))
        h = 1e-6
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            Gq[:, k] = (robot.gravity(q + e, mass_scale=s) - robot.gravity(q - e, mass_scale=s)) / (2 * h)
        Mi = np.linalg.inv(M)
        Ji = np.diag(1.0 / J)
        A = np.zeros((nx + nz, nx + nz))
        A[iq, iv] = np.eye(n)
        A[iv, iq] = Mi @ (-np.diag(K) - Gq)
        A[iv, ith] = Mi @ np.diag(K)
        A[ith, iw] = np.eye(n)
        A[iw, iq] = Ji @ (np.diag(K) + a0i @ Kq)
        A[iw, ith] = -Ji @ np.diag(K)
        A[iw, iw] = -Ji @ np.diag(B)
        A[iw, nx:] = Ji @ a0i @ Kz
        for j in range(n):
            r = slice(nx + j * N, nx + (j + 1) * N)
            A[r, r] += F
            A[r, nx:] += np.outer(G[:, 0], Kz[j])
            A[r, iq] += np.outer(G[:, 0], Kq[j]) + np.outer(G[:, 1], np.eye(n)[j])
        out[i] = np.linalg.eigvals(A).real.max()
    return out
