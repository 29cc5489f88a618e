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

Design from the robot (this module's second half):

:func:`elastic_modes`
    the natural frequencies of the arm linearized at a configuration, and their range over the
    workspace;
:func:`residual_stiffness`, :func:`compensated_stiffness_interval`
    with model compensation: the stiffness left acting on the observer's error, and the interval
    of it (relative to ω_o²) the GPIO's error loop tolerates;
:func:`start_torque_ratio`
    the share of the torque limits the start from rest asks for at a tracking bandwidth (R2);
:func:`sampled_margin`
    the input-gain interval of the *sampled* loop (the discrete GPIO the simulator runs, the
    exact ZOH chain, the law), by the eigenvalues of the discrete closed loop;
:func:`design`
    observer and tracking gains from the modes by named rules, the sampling check and the
    margin against a scenario's parameter variation, as a :class:`Design`.

The design rules
----------------

:func:`design` chooses the gains by these rules (constants in :class:`DesignRules`; a gain
given explicitly replaces its rule and is only evaluated):

R1, observer bandwidth vs the modes: ``ω_o ≥ 3 max(ω_e,max, ω_g,max)``.
    The GPIO estimates ξ of eq. (4), ``ξ = q⁗ − α0 τ``. Even with an exact model and no
    disturbance ξ holds ``−α0 Γ``, and Γ carries terms ``K (M⁻¹ + J⁻¹) q̈ ≈ ω_e² q̈``: seen
    from the chain ``q⁗ = α0 τ + ξ``, ξ closes a stiffness loop at the elastic frequencies.
    An observer slower than the fastest of them returns ξ̂ with a lag of a large fraction of
    a period at ω_e,max and the law's cancellation turns into feedback with the wrong phase.
    (ur5, K = 1000, J = 0.5, ω_e,max = 255 rad/s, nominal: tracks at ω_o = 400, diverges at
    300, i.e. needs ≈ 1.6 ω_e,max; the factor 3 leaves about a factor 2.) Gravity's
    stiffness enters ξ the same way (``α0 J K⁻¹ ∂G/∂q q̈ = M⁻¹ ∂G/∂q q̈``), so its rate
    ``ω_g = √|λ(M⁻¹ ∂G/∂q)|`` (:attr:`ElasticModes.gravity_highest`) counts as a mode here; it
    matters on soft arms (the generated spatial chains), not on stiff ones. With
    ``compensation="model"`` R1m replaces R1.
R1m, observer bandwidth with model compensation: ``ω_o ≥ 2 √(μ_max / b_m)`` (and
    ``2 √(μ_min / a_m)`` when gravity makes ``μ_min < 0``).
    The law removes ``α0 Γ̂`` with ``Γ̂ = Γ(q, Λ̂_1, Λ̂_2, Λ̂_3)``: the flatness map on the
    estimates, not on the true derivatives. What stays in ξ is
    ``α0 (Γ̂ − Γ) ≈ W (Λ̂_2 − q̈)`` (plus damping, Coriolis and ``Ṁ`` terms of order B/J and q̇),
    with ``W = α0 (J + M) + M⁻¹ ∂G/∂q`` (:func:`residual_stiffness`), whose eigenvalues μ are
    the squared elastic frequencies shifted by gravity's stiffness. So the compensation does not
    remove the elastic loop; it moves it from the plant onto the observer's own error: the
    GPIO estimates a ξ that is fed by its error ``Λ̂_2 − q̈`` through the gain μ. That loop is
    independent of the law (separation) and of ω_c; per eigenvalue of W it is stable iff
    ``a_m < μ/ω_o² < b_m`` (:func:`compensated_stiffness_interval`; m = 5: b ≈ 1.42, so
    ``ω_o > 0.84 √μ_max``, against ≈ 1.3–2.3 ω_e,max for the plain law, where the loop also
    involves ω_c). Checked against the smallest ω_o a simulation needs (bisection, nominal
    arm-scenario reference, 3 s, max |e| over the last second ≤ 1e-4 rad, shared machine),
    needed/edge with K = 1000, J = 0.5, B = 1 on every joint: ur5 1.01 (217 vs 214 rad/s),
    ur10 1.00, z1 0.97, xarm7 1.02, so100 1.01, panda (fingers locked) 0.88; the physical
    two-link 1.11; the generated spatial chains n = 2, 4, 8: ≤ 0.85, 0.69, ≤ 0.58 (the edge is
    the workspace's largest μ; a run near one configuration may need less). The plain law's
    need, by contrast, is 1.2–1.6 ω_e,max on the same stiff arms.
    The factor 2 over the edge is the margin R1 keeps
    over its own measured need; it covers the ±10 % variation of K, J and masses of the arm
    scenario (μ ∝ K(1/M + 1/J) rises by at most 1.1/0.9, √ of it 1.11), the terms the
    linearization leaves out, and gives the error loop a damping ratio of ≈ 0.23 instead of 0
    at the edge. μ is taken over the same configurations as the modes. R3 still applies: with
    ``r = α/α0 ≠ 1`` the residual is ``(r − 1) v + r μ (Λ̂_2 − Λ̈)`` (v the law's virtual
    input), the same input-gain loop as without compensation. Linearized ur5 loop (m = 5,
    ω_c = 23.5): at R1m's 428 rad/s alone it grows at +8.7 1/s for r = 0.8 and the largest
    μ; at R3's 1194 rad/s it is stable for r ∈ [0.8, 1.1] and μ up to 1.22 μ_max.
R2, tracking bandwidth: ``ω_c = max(6 ω_r, min(0.7 ω_e,min, 2 ω_o,R1 / ρ, ω_start))``.
    ω_r is the reference's fastest component (:func:`reference_bandwidth`); six times it keeps
    the reference well inside the loop's bandwidth (the paper's 9 rad/s for its 1.5 rad/s
    component). With exact cancellation the error obeys ``H(s) e = ξ̃`` (the estimation
    residual), so raising ω_c reduces the error as ω_c⁻⁴: where the modes are fast ω_c rises
    to 0.7 of the lowest mode, which keeps the tracking bandwidth below every elastic mode (the
    springs still transmit the link motion quasi-statically, the motor motion stays close to
    the link motion and the torque demand small). The residual that decides the error on stiff
    arms is the sampling's, proportional to dt (ur10, K = 1000, J = 0.5, B = 1, nominal 3 s at
    its design dt = 2e-5 s: the wrist's max |e| over the last second 1.02e-4 rad, 5.1e-5 at
    dt = 1e-5, unchanged by ω_o; 1.8e-5 at ω_c = 35 rad/s, the ω_c⁻⁴ of the error loop; before
    R6). When the lowest mode is slower than 6 ω_r ω_c stays at 6 ω_r: simulation of the
    generated chains shows tracking above the lowest mode works as long as R1 and R3 hold,
    while ω_c below it loses the reference.
    ``2 ω_o,R1 / ρ`` (``r1_slack``) keeps R3 from lifting the observer past twice what the modes
    ask (R1; ρ is R3's ratio): a link-side disturbance step asks joint i's motor for
    ``≈ (ω_o / √(K_i/J_i))² d_1,i`` at once (the GPIO sees the step's second derivative through its
    bandwidth), so an ω_o that the margin alone raised costs torque at every step.
    ``spatial-chain-32`` (modes 555–1268 rad/s): 0.7 ω_e,min = 388 rad/s made R3 ask for
    ω_o = 19 727 rad/s, 5.2 times R1's, and the arm scenario lost tracking at its d1 step
    (t = 4.006 s); at 2 R1/ρ = 150 rad/s, ω_o = 7608 rad/s, it tracks to 2.9e-6 rad. R1's own
    factor 3 keeps about 2 over the measured need, so twice R1 is the observer's slack again.
    Where even 6 ω_r makes R3 ask for more than twice R1 (arms whose modes sit in a narrow, low
    band: the two-link with K = 1000, J = 0.5, modes 45–69 rad/s, where 2 R1/ρ = 8.2 rad/s) the
    clause does not apply: it could only take ω_c to 6 ω_r, and that two-link then missed its
    nominal 1e-4 rad (1.9e-4, its start saturated 2.9 % of the samples) where 0.7 ω_e,min =
    31.8 rad/s tracks to 1.9e-5 rad.
    ``ω_start`` bounds the mode term by the start: the arm starts at rest while the reference
    moves, and the error loop's transient ``(s + ω_c)⁴`` from ``ė(0) = q̇_r(0)`` (…) asks the
    motors for a torque that grows with ω_c (:func:`start_torque_ratio`, the ideal transient
    through the exact flatness map; it matches the closed loop's own start peak to 0.3 %).
    ``ω_start`` is the largest ω_c whose start asks for at most half of every limit
    (``start_torque_share``), leaving the rest to the observer's own transient, the parameter
    variation and the disturbances. Where the modes sit in a narrow band (the chain family)
    0.7 ω_e,min is hundreds to thousands of rad/s and the start from it saturated every joint
    within milliseconds (``planar-chain-32`` at ω_c = 220 rad/s: 1.5× its limits, lost at
    0.008 s; at 154 rad/s, 1.0×, lost at 0.018 s; at ω_start = 85 rad/s it tracks to 6e-7 rad); on the stiff arms of the corpus it
    lowers ω_c by a fifth to two fifths (ur5 32.9 → 25.3 rad/s) and their nominal errors stay at
    0.6–3e-6 rad (so101 4.8e-5). Where even 6 ω_r's start asks for more than the share (gravity
    or the reference already take half the limits: baxter, talos_arm, bravo7, pr2) the clause
    does not apply: the start saturates at any bandwidth, those arms track through it at
    0.7 ω_e,min, and a lower ω_c only costs precision (pr2 at 9 rad/s: nominal 1.5e-4 rad, the
    arm scenario lost). The physical two-link's start asks for 3.9× its limits at
    ω_c = 6 ω_r = 9 rad/s, saturates for a moment and tracks (the design notes it).
R3, input-gain margin: ``ω_o ≥ ρ ω_c``, ρ the smallest ratio in [5, 200] whose margin holds
    the scenario's range of ``r = α/α0`` widened by 5 %.
    With ``α ≠ α0`` the observer feeds back on the law's own torque (:func:`input_gain_margin`);
    the continuous margin depends on ``ω_o/ω_c`` only, widening with it (m = 5: (0.87, 1.23) at
    the paper's 40/9, ≈ (0.76, 1.34) at 60).
R4, sliding gain: ``λ = 2500 (ω_c / 9)⁴``.
    Unsaturated, τ_v chatters by ±λ dt around zero (eq. 14) and that ripple reaches the error
    through ``H(s)``, as ``λ dt / ω_c⁴``; keeping λ/ω_c⁴ at the paper's value keeps the ripple
    at the paper's 3.8·10⁻⁵ rad (dt = 1e-4) while the reaching rate scales with the loop.
R5, sampling: ``ω_o dt ≤ 0.2`` and ``ω_e,max dt ≤ 0.5``.
    At ``ω_o dt = 0.2`` the sampled margin (:func:`sampled_margin`, the real discrete loop)
    is within ≈ 6 % of the continuous one; beyond it shrinks fast (m = 5, ω_o/ω_c = 60:
    upper edge 1.33 continuous, 1.16 at ``ω_o dt = 0.5``). RK4's phase error on the fastest
    spring mode is ``(ω dt)⁵/120`` per step, 2.6·10⁻⁴ at ``ω dt = 0.5``. When ``dt`` breaks either, the
    design keeps the gains the modes need, sets ``dt_ok = False`` and proposes
    ``dt_suggested`` (a 1-2-5 value that satisfies both). ``pole_spread`` reports the
    conditioning of the discrete GPIO.
    The design's own dt (:func:`design_with_dt`, what ``flexjoint simulate`` and a case with dt
    unset run at) is :data:`BASE_DT` = 1e-4 s when it carries the gains, else ``dt_suggested``;
    every such value divides 1e-4 s, so a duration of whole 1e-4 s periods is a whole number of
    the design's periods too.
R6, disturbance lead: ``ξ̂`` taken half a control period ahead (``disturbance_lead = 0.5``, GPIO
    m ≥ 2; 0 for the ESO). The command is held over the period while ξ moves, so the cancellation
    of ``ξ̂_0(t_k)`` is late by dt/2 on average, an error ≈ (dt/2) ξ̇ that no bandwidth removes;
    ``ξ̂_0 + (dt/2) ξ̂_1`` (the GPIO's ξ̇ estimate) cancels it to first order
    (:mod:`flexjoint.controllers`). It matters where ξ is large and fast: ``planar-chain-8``'s
    nominal error 8.1e-3 → 1.9e-5 rad at dt = 1e-4 s.
R7, the observer's start: ``ξ̂_0`` starts at the nominal model's ξ at rest at the first
    measurement, ``−α_0 G_0`` (``observer_start = "gravity"``; zero with model compensation, whose
    Γ̂ holds gravity). From ξ̂_0 = 0 the law commands no gravity torque until the observer has
    found it: the springs of a long chain carry a ξ so large that the first milliseconds of
    commands saturate, and ``spatial-chain-32`` lost tracking at 0.02 s; with R7 it tracks.

About 930 lines, over the house's ~600, of which ≈110 are the rules above: the margins and
growth rates of the first half are what the design of the second half evaluates, through the same
closed-loop matrices; the rules' reasons stay beside the code that applies them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from . import controllers as ctl, flatness
from .errors import InvalidArgument, InvalidArgumentType
from .gains import ControllerGains, ObserverGains, binomial
from .observers import continuous_matrices, discretize
from .robot import FlexibleJointRobot
from .scenarios import arm_scenario, joint_limits, nominal_configuration
from .signals import Sinusoids

__all__ = ["input_gain_margin", "alpha_ratio", "frozen_growth_rate", "elastic_modes", "ElasticModes",
           "residual_stiffness", "compensated_stiffness_interval", "sampled_margin", "design", "Design",
           "DesignRules", "design_with_dt", "BASE_DT"]

#: The sampling period [s] the design is checked at when none is given: the paper's 0.1 ms.
BASE_DT = 1e-4


def _law_rows(H: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The linear part of eq. (13) with τ_v = 0 on one joint, regulation (Λ_r ≡ 0), as rows acting
    on the chain state (Λ0…Λ3) and on the GPIO state (Λ̂0…Λ̂3, ξ̂0…): ``v = kx·Λ + kz·z`` with
    ``kx = (−H0, 0, 0, 0)`` (Λ0 is the measured q) and ``kz = (0, −H1, −H2, −H3, −1, 0, …)``."""
    kx = np.zeros(4)
    kx[0] = -H[0]
    kz = np.zeros(N)
    kz[1:4] = -H[1:4]
    kz[4] = -1.0
    return kx, kz


def _chain_closed_loop(m: int, omega_o: float, omega_c: float, g: float) -> np.ndarray:
    """Continuous closed loop of one joint on the chain Λ⁗ = g·α0 τ (ξ = (g − 1)α0τ), GPIO of
    order m and eq. (13)'s linear part (τ_v = 0, regulation): state (Λ0…Λ3, z)."""
    L = ObserverGains.from_bandwidth(m, omega_o, 1).L[:, 0]
    H = ControllerGains.from_bandwidth(omega_c, 1).H[:, 0]
    F, G = continuous_matrices(L, m)
    N = m + 4
    kx, kz = _law_rows(H, N)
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

    return _stable_interval(stable)


def _compensated_closed_loop(m: int, omega_o: float, omega_c: float, mu: float) -> np.ndarray:
    """Continuous closed loop of one mode with model compensation, state (Λ0…Λ3, z).

    Plant ``Λ⁗ = u + μ (Λ̂_2 − Λ̈)``: the nominal flatness map evaluated on the estimates removes
    ``α0 Γ(q, Λ̂_1, Λ̂_2, Λ̂_3)`` instead of ``α0 Γ(q, q̇, q̈, q⃛)``, leaving the stiffness ``μ``
    (an eigenvalue of :func:`residual_stiffness`) acting on the observer's error; the observer
    input is ``u`` (eq. 13's linear part, regulation, τ_v = 0)."""
    A = _chain_closed_loop(m, omega_o, omega_c, 1.0)
    A[3, 2] -= mu
    A[3, 4 + 2] += mu
    return A


def compensated_stiffness_interval(m: int) -> tuple[float, float]:
    r"""Interval ``(a, b)`` of ``μ/ω_o²`` for which the compensated loop of one mode is stable.

    With model compensation the plant seen by the GPIO(m) + eq. (13) loop is
    ``Λ⁗ = u + μ (Λ̂_2 − Λ̈)`` (:func:`_compensated_closed_loop`), μ an eigenvalue of
    :func:`residual_stiffness`. The residual is a feedback on the estimation error only, so the
    loop separates: its eigenvalues are the law's ``−ω_c`` (four) and those of the observer's
    error loop, which depend on ``μ/ω_o²`` and m alone (not on ω_c). Because the observer and the
    law are the same on every joint, the n-joint linear loop splits into one such loop per
    eigenvalue of W. Found by doubling outwards from 0 and 40 bisections (relative 1e-12);
    m = 5: b ≈ 1.41, i.e. stable for ``ω_o > 0.84 √μ``.
    """
    def stable(x):
        ev = np.linalg.eigvals(_scaled(_compensated_closed_loop(m, 1.0, 0.1, x), 1.0, m))
        return ev.real.max() < 0

    def edge(sign):
        inside, out = 0.0, sign * 0.25
        while stable(out):
            inside, out = out, 2 * out
            if abs(out) > 1e6:
                return sign * math.inf
        for _ in range(40):
            mid = 0.5 * (inside + out)
            inside, out = (mid, out) if stable(mid) else (inside, mid)
        return inside

    return edge(-1.0), edge(+1.0)


def _scaled(A: np.ndarray, rho: float, m: int) -> np.ndarray:
    """``A`` of a (Λ0…Λ3, z) loop in the basis scaled by ``ρ^{−k}`` (same eigenvalues)."""
    d = np.concatenate((rho ** -np.arange(4.0), rho ** -np.arange(float(m + 4))))
    return d[:, None] * A / d[None, :]


def _stable_interval(stable, step: float = 0.005, r_max: float = 10.0, iters: int = 20) -> tuple[float, float]:
    """Interval around r = 1 where ``stable(r)`` holds: a ``step`` grid outwards from 1, then
    ``iters`` bisections of the last bracket (width step·2⁻ⁱᵗᵉʳˢ). (nan, nan) if r = 1 is unstable;
    an edge beyond ``r_max`` (or below 0) is returned as the first grid point past it."""
    if not stable(1.0):
        return (math.nan, math.nan)

    def edge(direction):
        g_in = 1.0
        while True:
            g_out = g_in + direction * step
            if g_out <= 0.0 or g_out > r_max:
                return max(g_out, 0.0)
            if not stable(g_out):
                break
            g_in = g_out
        for _ in range(iters):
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


# --------------------------------------------------------------------------------------------
# elastic modes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ElasticModes:
    """Elastic natural frequencies of a flexible-joint arm (undamped, gravity stiffness left out).

    Attributes
    ----------
    q : ndarray (n,)
        The configuration of :attr:`at_q` [rad or m].
    at_q : ndarray (n,)
        The n elastic frequencies at ``q``, ascending [rad/s].
    lowest, highest : float
        Smallest and largest elastic frequency over ``q`` and the sampled configurations [rad/s].
    q_lowest, q_highest : ndarray (n,)
        Where they occur.
    samples : int
        Configurations sampled uniformly within the joint limits (besides ``q``).
    gravity_highest : float
        Largest ``√|λ(M⁻¹ ∂G/∂q)|`` over the same configurations [rad/s]: the rate gravity's
        stiffness (left out of the modes) adds to the link side; a design input, not a mode.
    residual_stiffness : (float, float)
        Smallest and largest real part of the eigenvalues of ``W(q) = α0(q)(J + M(q)) +
        M(q)⁻¹ ∂G/∂q`` over the same configurations [rad²/s²]: the coefficient of ``q̈`` in
        ``α0 Γ`` (:func:`residual_stiffness`), which model compensation leaves acting on the
        observer's error ``Λ̂_2 − q̈``. Without gravity its eigenvalues are the squared elastic
        frequencies.
    """

    q: np.ndarray
    at_q: np.ndarray
    lowest: float
    highest: float
    q_lowest: np.ndarray
    q_highest: np.ndarray
    samples: int
    gravity_highest: float = 0.0
    residual_stiffness: tuple = (math.nan, math.nan)

    def to_dict(self) -> dict:
        """JSON-safe copy (lists and floats)."""
        return {"q": self.q.tolist(), "at_q_rad_s": self.at_q.tolist(), "lowest_rad_s": float(self.lowest),
                "highest_rad_s": float(self.highest), "q_lowest": self.q_lowest.tolist(),
                "q_highest": self.q_highest.tolist(), "samples": int(self.samples),
                "gravity_highest_rad_s": float(self.gravity_highest),
                "residual_stiffness_rad2_s2": [float(v) for v in self.residual_stiffness]}


def _modes_at(robot: Any, q: np.ndarray) -> np.ndarray:
    """The n elastic frequencies at q [rad/s]: ``Kb v = ω² Mb v``, the n rigid zeros dropped."""
    import scipy.linalg

    n = robot.n
    K = np.diag(np.asarray(robot.K, dtype=float))
    Mb = np.zeros((2 * n, 2 * n))
    Mb[:n, :n] = robot.mass_matrix(q)
    Mb[n:, n:] = np.diag(np.asarray(robot.J, dtype=float))
    Kb = np.block([[K, -K], [-K, K]])
    w2 = scipy.linalg.eigh(Kb, Mb, eigvals_only=True)  # ascending; the first n are 0 (rigid motion)
    return np.sqrt(np.clip(w2[n:], 0.0, None))


#: The largest GPIO order :func:`design` sizes (a :class:`~flexjoint.experiments.Case` takes the
#: same 1…8): the poles of (s + ω_o)^(m+3) overflow double precision long before m = 100.
MAX_ORDER = 8
#: The most configurations :func:`elastic_modes` samples (each is one eigenproblem of M⁻¹K;
#: 10⁵ take about a minute on the two-link).
MAX_SAMPLES = 100_000


def elastic_modes(robot: Any, q: ArrayLike | None = None, *, samples: int = 64, seed: int = 0) -> ElasticModes:
    r"""Natural frequencies of the arm linearized at ``q``, and their range over the workspace.

    The undamped flexible-joint arm of eq. (1) linearized at rest at ``q`` (gravity's stiffness
    ∂G/∂q and the damping B left out) is ``Mb ẍ + Kb x = 0`` with ``x = (q, θ)``,
    ``Mb = diag(M(q), J)`` and ``Kb = [[K, −K], [−K, K]]``. Its generalized eigenvalues
    ``Kb v = ω² Mb v`` are n zeros (the arm and motors turning together) and the n elastic
    frequencies returned here. A prismatic joint enters the same way (K in N/m, its M and J in
    kg). For one joint, ``ω = √(K (1/M + 1/J))``.

    Parameters
    ----------
    robot : FlexibleJointRobot
    q : array_like (n,), optional
        Default: the middle of the joint ranges (:func:`flexjoint.scenarios.nominal_configuration`).
    samples : int
        Configurations drawn uniformly within the joint limits (:func:`flexjoint.scenarios.joint_limits`)
        for :attr:`ElasticModes.lowest` / :attr:`~ElasticModes.highest` (≥ 0).
    seed : int
        Seed of the sampling.

    Returns
    -------
    ElasticModes
    """
    n = int(robot.n)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 0 <= samples <= MAX_SAMPLES:
        raise InvalidArgument("samples", f"must be an integer in 0…{MAX_SAMPLES} (configurations), got {samples!r}")
    if q is None:
        q = nominal_configuration(robot)
    q = np.asarray(q, dtype=float)
    if q.shape != (n,) or not np.all(np.isfinite(q)):
        raise InvalidArgument("q", f"must be a finite configuration of shape ({n},), got shape {q.shape}")
    lo, hi = joint_limits(robot)
    configs = np.vstack([q[None], np.random.default_rng(seed).uniform(lo, hi, size=(int(samples), n))])
    w = np.array([_modes_at(robot, c) for c in configs])
    i_lo, i_hi = int(np.argmin(w[:, 0])), int(np.argmax(w[:, -1]))
    wg = max(_gravity_rate(robot, c) for c in configs)
    mu = np.array([residual_stiffness(robot, c) for c in configs])
    return ElasticModes(q=q, at_q=w[0], lowest=float(w[i_lo, 0]), highest=float(w[i_hi, -1]),
                        q_lowest=configs[i_lo], q_highest=configs[i_hi], samples=int(samples),
                        gravity_highest=float(wg), residual_stiffness=(float(mu.min()), float(mu.max())))


def _gravity_jacobian(robot: Any, q: np.ndarray) -> np.ndarray:
    """``∂G/∂q`` (n, n) [N·m/rad] by central differences (h = 1e-6: truncation O(h²) and rounding
    O(ε/h) relative, far below what a design rate needs)."""
    n = robot.n
    h = 1e-6
    Gq = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        Gq[:, k] = (robot.gravity(q + e) - robot.gravity(q - e)) / (2 * h)
    return Gq


def _gravity_rate(robot: Any, q: np.ndarray) -> float:
    """``√ max|λ(M(q)⁻¹ ∂G/∂q)|`` [rad/s]."""
    Gq = _gravity_jacobian(robot, q)
    return float(np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(robot.mass_matrix(q), Gq))).max()))


def residual_stiffness(robot: Any, q: ArrayLike) -> tuple[float, float]:
    r"""Smallest and largest real eigenvalue part of ``W(q) = α0 (J + M) + M⁻¹ ∂G/∂q`` [rad²/s²].

    The flatness map ``τ = J K⁻¹ M q⁗ + Γ`` (eq. 3) has ``Γ = (J + M) q̈ + J K⁻¹ ∂G/∂q q̈ + …``
    (the rest: damping, Coriolis and ``Ṁ`` terms, of order B/J or q̇). So ``α0 Γ = W q̈ + …`` with
    ``α0 = M⁻¹ K J⁻¹``. Without gravity ``W = M⁻¹ K J⁻¹ (J + M)`` has the eigenvalues of
    ``K (M⁻¹ + J⁻¹)``, the squared elastic frequencies (both are similar to
    ``(J + M) M⁻¹ K J⁻¹`` or its transpose, for diagonal K, J). Gravity shifts them by
    ``λ(M⁻¹ ∂G/∂q)``, either sign.
    """
    q = np.asarray(q, dtype=float)
    M = robot.mass_matrix(q)
    K = np.asarray(robot.K, dtype=float)
    J = np.asarray(robot.J, dtype=float)
    W = np.linalg.solve(M, (K / J)[:, None] * (np.diag(J) + M) + _gravity_jacobian(robot, q))
    mu = np.linalg.eigvals(W).real
    return float(mu.min()), float(mu.max())


# --------------------------------------------------------------------------------------------
# the sampled loop's margin
# --------------------------------------------------------------------------------------------


def _sampled_closed_loop(Ad: np.ndarray, Bd: np.ndarray, H: np.ndarray, dt: float, r: float,
                         rho: float) -> np.ndarray:
    """Discrete closed loop of one joint, in the basis scaled by ``ρ^{−k}`` (state k has units
    rad/s^k; scaling makes every entry O(1) while keeping the eigenvalues).

    Plant: the chain ``Λ⁗ = r u`` sampled exactly with u held (ZOH); law (eq. 13 regulating to 0,
    τ_v = 0 as eq. 14 gives unsaturated): ``u_k = −H_0 y_k − Σ_{i=1}^{3} H_i ẑ_i − ẑ_4`` on the
    measured ``y_k = Λ_0`` and the current observer state; observer
    ``z_{k+1} = A_d z_k + B_d (u_k, y_k)``. State ``(Λ_0…Λ_3, z_0…z_{N−1})``.
    """
    N = Ad.shape[0]
    Phi = np.zeros((4, 4))
    for k in range(4):
        Phi += np.eye(4, k=k) * dt**k / math.factorial(k)
    Gam = np.array([dt ** (4 - i) / math.factorial(4 - i) for i in range(4)])
    kx, kz = _law_rows(H, N)
    A = np.zeros((4 + N, 4 + N))
    A[:4, :4] = Phi + r * np.outer(Gam, kx)
    A[:4, 4:] = r * np.outer(Gam, kz)
    A[4:, :4] = np.outer(Bd[:, 0], kx)
    A[4:, 0] += Bd[:, 1]
    A[4:, 4:] = Ad + np.outer(Bd[:, 0], kz)
    d = np.concatenate((rho ** -np.arange(4.0), rho ** -np.arange(float(N))))
    return d[:, None] * A / d[None, :]


def sampled_margin(m: int, omega_o: float, omega_c: float, dt: float,
                   discretization: str = "matched") -> tuple[float, float]:
    """Interval of input-gain ratios ``r = α/α0`` for which the *sampled* loop is stable.

    The loop is what the simulator runs on one joint of the chain ``Λ⁗ = r α0 τ`` (eq. 4 with
    ``ξ = (r − 1) α0 τ``): the discrete GPIO of order m with the actual ``A_d, B_d`` at ``dt``
    (:func:`flexjoint.observers.discretize`), the plant sampled exactly with τ held, and eq. (13)'s
    linear part (``τ_v = 0``: unsaturated, eq. 14 drives it to zero whatever r is). Stable means
    every eigenvalue of the discrete closed loop inside the unit circle. For ``ω_o dt → 0`` it tends
    to the continuous :func:`input_gain_margin`. Same search as there (0.005 grid, bisection).
    """
    L = ObserverGains.from_bandwidth(m, omega_o, 1).L[:, 0]
    H = ControllerGains.from_bandwidth(omega_c, 1).H[:, 0]
    Ad, Bd = discretize(L, m, dt, discretization)

    def stable(r):
        return np.abs(np.linalg.eigvals(_sampled_closed_loop(Ad, Bd, H, dt, r, omega_o))).max() < 1.0

    return _stable_interval(stable)


def _pole_spread(m: int, omega_o: float, dt: float, discretization: str) -> float:
    """Conditioning of the discrete GPIO: the largest distance of the computed eigenvalues of
    ``A_d`` (scaled basis) from the designed pole ``e^{−ω_o dt}``, relative to the stability gap
    ``1 − e^{−ω_o dt}``. Eigenvalue computation is backward stable, so this is how far one
    rounding of the matrix moves the m+4 clustered poles; near 1 the sampled observer's poles
    are at the mercy of rounding."""
    L = ObserverGains.from_bandwidth(m, omega_o, 1).L[:, 0]
    Ad, _ = discretize(L, m, dt, discretization)
    d = omega_o ** -np.arange(float(m + 4))
    ev = np.linalg.eigvals(d[:, None] * Ad / d[None, :])
    p = math.exp(-omega_o * dt)
    return float(np.abs(ev - p).max() / (1.0 - p))


# --------------------------------------------------------------------------------------------
# the design
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignRules:
    """The named constants of :func:`design`'s rules (see its docstring for why each holds).

    Attributes
    ----------
    observer_mode_ratio : float
        R1: ``ω_o ≥ observer_mode_ratio · ω_e,max`` without model compensation.
    compensation_edge_factor : float
        R1m: with model compensation, ``ω_o ≥ compensation_edge_factor ·`` the smallest ω_o for
        which the linearized compensated loop is stable at every residual stiffness of the arm.
    reference_ratio : float
        R2: ``ω_c ≥ reference_ratio · ω_r`` (ω_r the reference's fastest component [rad/s]);
        6 × 1.5 rad/s is the paper's ω_c = 9.
    lowest_mode_fraction : float
        R2: ``ω_c ≥ lowest_mode_fraction · ω_e,min`` (a bandwidth that the lowest mode still
        transmits quasi-statically).
    r1_slack : float
        R2: ``ω_c`` no higher than the bandwidth whose R3 ratio asks for ``r1_slack`` times R1's
        observer bandwidth.
    start_torque_share : float
        R2: ``ω_c`` no higher than the bandwidth whose start from rest asks for this share of
        every torque limit (:func:`start_torque_ratio`).
    min_ratio, max_ratio : float
        R3: the search range of ``ω_o/ω_c``.
    margin_slack : float
        R3: the margin must contain the scenario's r range widened by this factor.
    lam_ref, omega_c_ref : float
        R4: ``λ = lam_ref (ω_c/omega_c_ref)^4`` (the paper's 2500 at 9 rad/s).
    omega_o_dt_max : float
        R5: ``ω_o dt`` above this costs the sampled margin more than ≈ 6 % against the continuous one.
    mode_dt_max : float
        R5: ``ω_e,max dt`` above this and RK4's phase error on the fastest spring mode,
        ``(ω dt)⁵/120`` per step, passes 2.6·10⁻⁴.
    disturbance_lead : float
        R6: ξ̂'s lead in control periods when the GPIO has a ξ̇ estimate (m ≥ 2).
    observer_start : str
        R7: the GPIO's start (:data:`flexjoint.controllers.OBSERVER_STARTS`).
    """

    observer_mode_ratio: float = 3.0
    compensation_edge_factor: float = 2.0
    reference_ratio: float = 6.0
    lowest_mode_fraction: float = 0.7
    r1_slack: float = 2.0
    start_torque_share: float = 0.5
    min_ratio: float = 5.0
    max_ratio: float = 200.0
    margin_slack: float = 1.05
    lam_ref: float = 2500.0
    omega_c_ref: float = 9.0
    omega_o_dt_max: float = 0.2
    mode_dt_max: float = 0.5
    disturbance_lead: float = 0.5
    observer_start: str = "gravity"


@dataclass(frozen=True)
class Design:
    """A controller design for one robot (what :func:`design` returns; frozen).

    Attributes
    ----------
    robot : str
    n : int
    scheme : {"csmc", "adrc"}
    order : int
        GPIO order m.
    dt : float
        Sampling period the design was checked at [s].
    discretization : str
    omega_o, omega_c : float
        Observer and tracking bandwidths [rad/s].
    lam : float or None
        CSMC gain λ [rad/s⁵] (None for ADRC).
    compensation : str or None
    disturbance_lead : float
        ξ̂'s lead in control periods (R6; 0 with the ESO).
    observer_start : str
        The GPIO's start (R7).
    modes : ElasticModes
    reference_bandwidth : float
        ω_r, the reference's fastest component [rad/s].
    rules : dict
        gain name → the rule (or "given") that set it, with its numbers.
    omega_o_dt, mode_dt : float
        ``ω_o dt`` and ``ω_e,max dt``.
    pole_spread : float
        Conditioning of the discrete GPIO (see :func:`_pole_spread`); ≪ 1 is well conditioned.
    dt_ok : bool
    dt_suggested : float or None
        A sampling period that carries these gains when ``dt`` does not [s].
    margin : (float, float)
        r interval of the sampled loop (:func:`sampled_margin`).
    margin_continuous : (float, float)
        The same for the continuous loop (:func:`input_gain_margin`).
    r_range : (float, float)
        Smallest and largest eigenvalue of ``α α0⁻¹`` along the scenario (:func:`alpha_ratio`).
    margin_ok : bool
        ``margin`` contains ``r_range``.
    torque_ratio : float
        ``max_j max_t |τ_r,j(t)| / τ_max,j``: the torque the reference itself needs (exact flatness
        map, nominal parameters, no disturbance) against the scenario's limits; above 1 no law can
        track the reference unsaturated (NaN without limits).
    start_torque_ratio : float
        The same for the start from rest at ``omega_c`` (:func:`start_torque_ratio`; NaN without
        limits or with a start on the reference).
    scenario : str
    notes : tuple of str
    """

    robot: str
    n: int
    scheme: str
    order: int
    dt: float
    discretization: str
    omega_o: float
    omega_c: float
    lam: float | None
    compensation: str | None
    modes: ElasticModes
    reference_bandwidth: float
    rules: dict = field(default_factory=dict)
    omega_o_dt: float = math.nan
    mode_dt: float = math.nan
    pole_spread: float = math.nan
    dt_ok: bool = True
    dt_suggested: float | None = None
    margin: tuple = (math.nan, math.nan)
    margin_continuous: tuple = (math.nan, math.nan)
    r_range: tuple = (math.nan, math.nan)
    margin_ok: bool = True
    torque_ratio: float = math.nan
    start_torque_ratio: float = math.nan
    scenario: str = ""
    notes: tuple = ()
    disturbance_lead: float = 0.0
    observer_start: str = "zero"

    def controller(self):
        """The law: ``CSMC.from_bandwidth`` or ``ADRC.from_bandwidth`` with these gains."""
        extra = {} if self.compensation is None else {"compensation": self.compensation}
        if self.disturbance_lead:
            extra["disturbance_lead"] = self.disturbance_lead
        if self.observer_start != "zero":
            extra["observer_start"] = self.observer_start
        if self.scheme == "csmc":
            return ctl.CSMC.from_bandwidth(self.n, omega_c=self.omega_c, omega_o=self.omega_o, m=self.order,
                                           lam=self.lam, **extra)
        return ctl.ADRC.from_bandwidth(self.n, omega_c=self.omega_c, omega_o=self.omega_o, m=self.order, **extra)

    def to_dict(self) -> dict:
        """JSON-safe dict (floats, lists, strings; NaN → None)."""
        def f(x):
            return None if x is None or not math.isfinite(float(x)) else float(x)

        return {
            "robot": self.robot, "n": self.n, "scheme": self.scheme, "order": self.order, "dt": self.dt,
            "discretization": self.discretization, "omega_o": f(self.omega_o), "omega_c": f(self.omega_c),
            "lam": f(self.lam), "compensation": self.compensation, "disturbance_lead": self.disturbance_lead,
            "observer_start": self.observer_start,
            "elastic_modes_rad_s": [f(self.modes.lowest), f(self.modes.highest)],
            "modes": self.modes.to_dict(), "reference_bandwidth_rad_s": f(self.reference_bandwidth),
            "rules": dict(self.rules), "omega_o_dt": f(self.omega_o_dt), "mode_dt": f(self.mode_dt),
            "pole_spread": f(self.pole_spread), "dt_ok": bool(self.dt_ok), "dt_suggested": f(self.dt_suggested),
            "margin": [f(v) for v in self.margin], "margin_continuous": [f(v) for v in self.margin_continuous],
            "r_range": [f(v) for v in self.r_range], "margin_ok": bool(self.margin_ok),
            "torque_ratio": f(self.torque_ratio), "start_torque_ratio": f(self.start_torque_ratio),
            "scenario": self.scenario, "notes": list(self.notes),
        }


def reference_bandwidth(reference: Any, duration: float) -> float:
    """The fastest component ω_r [rad/s] of a reference signal: the largest frequency with a
    non-zero amplitude for :class:`~flexjoint.signals.Sinusoids`; otherwise
    ``max_j √(max|q⁗_j| / max|q̈_j|)`` on 2001 samples over ``[0, duration]`` (exact for one sinusoid)."""
    if isinstance(reference, Sinusoids):
        active = np.abs(reference.amplitudes) > 0
        return float(np.max(reference.frequencies[active])) if active.any() else 0.0
    jets = reference.jets(np.linspace(0.0, float(duration), 2001), 4)
    q2, q4 = np.abs(jets[2]).max(axis=0), np.abs(jets[4]).max(axis=0)
    ok = q2 > 0
    return float(np.sqrt(q4[ok] / q2[ok]).max()) if ok.any() else 0.0



#: Samples of the start transient (:func:`start_torque_ratio`) over ``0 ≤ ω_c t ≤ 16``, where the
#: error of ``(s + ω_c)⁴`` has fallen to ≈ 5·10⁻⁴ of its peak.
START_POINTS = 256
_START_SPAN = 16.0


@functools.lru_cache(maxsize=4)
def _unit_error_flow(points: int) -> tuple[np.ndarray, np.ndarray]:
    """``(s, Φ)``: ``Φ[k] = exp(A_1 s_k)``, A_1 the companion matrix of ``(s + 1)⁴``, on
    ``s ∈ [0, 16]`` (:func:`start_torque_ratio` scales it to any ω_c)."""
    import scipy.linalg

    A1 = np.zeros((4, 4))
    A1[:3, 1:] = np.eye(3)
    A1[3] = -binomial(4, np.ones(1))[:, 0]
    grid = np.linspace(0.0, _START_SPAN, int(points))
    flow = np.array([scipy.linalg.expm(A1 * v) for v in grid])
    flow.setflags(write=False)
    return grid, flow


def start_torque_ratio(robot: Any, scenario: Any, omega_c: float, *, points: int = START_POINTS) -> float:
    r"""The share of the torque limits the start from rest asks for at tracking bandwidth ω_c.

    The arm starts at rest on ``q_r(0)`` (``start="rest"``) while the reference moves, so the
    tracking error starts at ``e = 0`` with ``ė, ë, e⃛ = q̇_r(0), q̈_r(0), q⃛_r(0)`` and, with exact
    cancellation, decays as the law's error loop ``(d/dt + ω_c)⁴ e = 0`` (eqs. 12–13). The link
    then follows ``q = q_r − e``; its jets through the exact flatness map (eq. 3, nominal
    parameters, no disturbance) give the torque the motors need. With ``x = (e, ė, ë, e⃛)``,
    ``x(t) = D exp(A_1 ω_c t) D⁻¹ x(0)``, ``D = diag(1, ω_c, ω_c², ω_c³)`` and ``A_1`` the
    companion matrix of ``(s + 1)⁴``; ``e⁗ = −Σ_k H_k e^{(k)}``.

    Parameters
    ----------
    robot : FlexibleJointRobot
    scenario : Scenario
        Reference and torque limits.
    omega_c : float
        Tracking bandwidth [rad/s], > 0.
    points : int
        Samples over ``0 ≤ ω_c t ≤ 16``.

    Returns
    -------
    float
        ``max_j max_t |τ_j(t)| / τ_max,j`` over joints with a finite limit; NaN when no joint has
        one or the scenario starts on the reference (no transient).
    """
    w = float(omega_c)
    if not (math.isfinite(w) and w > 0):
        raise InvalidArgument("omega_c", f"must be a finite number > 0 [rad/s], got {omega_c!r}")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise InvalidArgument("points", f"must be an integer ≥ 2, got {points!r}")
    lim = np.asarray(scenario.torque_limits, dtype=float)
    if getattr(scenario, "start", "rest") != "rest" or not np.any(np.isfinite(lim)):
        return math.nan
    grid, flow = _unit_error_flow(int(points))
    t = grid / w
    R = np.ascontiguousarray(np.moveaxis(scenario.reference.jets(t, 4), 0, 1))  # (T, 5, n)
    scale = w ** np.arange(4.0)
    x0 = np.vstack([np.zeros(R.shape[2]), R[0, 1], R[0, 2], R[0, 3]]) / scale[:, None]  # D⁻¹ x(0)
    X = scale[None, :, None] * np.einsum("tab,bn->tan", flow, x0)  # (T, 4, n)
    H = binomial(4, np.array([w]))[:, 0]
    e4 = -np.einsum("k,tkn->tn", H, X)
    E = np.concatenate([X, e4[:, None]], axis=1)
    tau = np.abs(flatness.forward(robot, np.ascontiguousarray(R - E)).tau).max(axis=0)
    return float(np.max(np.where(np.isfinite(lim), tau / lim, 0.0)))


def _start_bandwidth(robot: Any, scenario: Any, lo: float, hi: float, share: float) -> float:
    """R2's start clause: the largest ω in ``[lo, hi]`` whose :func:`start_torque_ratio` is at
    most ``share`` (bisection on log ω to 0.1 %); ``hi`` when it already holds there (or no limit
    applies), and ``hi`` too when even ``lo`` (the reference's own term) does not hold it: the
    start then saturates at any bandwidth and the clause would only cost precision (``pr2`` from
    31 to 9 rad/s: nominal 5.7e-6 → 1.5e-4 rad, the arm scenario lost)."""
    if not start_torque_ratio(robot, scenario, hi) > share or start_torque_ratio(robot, scenario, lo) > share:
        return hi
    a, b = math.log(lo), math.log(hi)
    while b - a > 1e-3:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if start_torque_ratio(robot, scenario, math.exp(mid)) <= share else (a, mid)
    return math.exp(a)


def _ratio_for_margin(m: int, r_lo: float, r_hi: float, rules: DesignRules) -> tuple[float, bool]:
    """R3: the smallest ``ω_o/ω_c`` in [min_ratio, max_ratio] whose continuous margin holds
    ``[r_lo/slack, r_hi·slack]`` (the margin depends on the ratio only); bisection on log ratio."""
    lo_need, hi_need = r_lo / rules.margin_slack, r_hi * rules.margin_slack

    def holds(ratio):
        a, b = input_gain_margin(m, ratio, 1.0)
        return a < lo_need and b > hi_need

    if holds(rules.min_ratio):
        return rules.min_ratio, True
    if not holds(rules.max_ratio):
        return rules.max_ratio, False
    a, b = math.log(rules.min_ratio), math.log(rules.max_ratio)
    for _ in range(12):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if holds(math.exp(mid)) else (mid, b)
    return math.exp(b), True


def _nice_dt_below(x: float) -> float:
    """The largest 1-2-5 × 10^k value ≤ x."""
    k = math.floor(math.log10(x))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10.0**k <= x * (1 + 1e-12):
            return mant * 10.0**k
    return 10.0 ** (k - 1) * 5.0


#: The laws :func:`design` tunes (``paper.SCHEMES`` maps every law name to its factory).
DESIGNED_SCHEMES = ("csmc", "adrc")


def design(robot: Any, *, scheme: str = "csmc", order: int | None = None, dt: float = 1e-4,
           scenario: Any = None, omega_o: float | None = None, omega_c: float | None = None,
           lam: float | None = None, compensation: str | None = None, discretization: str = "matched",
           samples: int = 64, seed: int = 0, rules: DesignRules | None = None,
           disturbance_lead: float | None = None, observer_start: str | None = None) -> Design:
    r"""Observer and tracking gains from the robot's elastic modes, checked as sampled.

    The rules R1, R1m, R2–R7 and why each holds are in the module docstring ("The design
    rules"); their constants are in :class:`DesignRules`. A gain given explicitly replaces its
    rule and is only evaluated.

    Parameters
    ----------
    robot : FlexibleJointRobot
    scheme : {"csmc", "adrc"}
    order : int, optional
        GPIO order m; default 5 for CSMC (the paper's), 1 (the ESO) for ADRC.
    dt : float
        Sampling period [s].
    scenario : Scenario, optional
        Supplies the reference (R2) and the parameter variation (R3); default
        :func:`flexjoint.scenarios.arm_scenario` of the robot at ``dt``.
    omega_o, omega_c, lam : float, optional
        Explicit gains [rad/s, rad/s, rad/s⁵]; each replaces its rule.
    compensation : {None, "model"}
        Passed to the law (see :meth:`Design.controller`); "model" replaces R1 by R1m.
    discretization : {"matched", "zoh", "euler"}
        The GPIO discretization checked.
    samples, seed : int
        Workspace sampling of :func:`elastic_modes`.
    rules : DesignRules, optional
    disturbance_lead : float, optional
        ξ̂'s lead in control periods; default R6 (``rules.disturbance_lead`` with m ≥ 2, else 0).
    observer_start : {"zero", "gravity"}, optional
        The GPIO's start; default R7 (``rules.observer_start``).

    Returns
    -------
    Design

    Raises
    ------
    InvalidArgumentType
        ``robot`` is not a :class:`~flexjoint.robot.FlexibleJointRobot` (a name: load it first).
    InvalidArgument
        A scheme, order, compensation, dt or gain out of range.
    """
    if not isinstance(robot, FlexibleJointRobot):
        hint = f" (load it first: flexjoint.load({robot!r}, ...))" if isinstance(robot, str) else ""
        raise InvalidArgumentType("robot", f"expected a FlexibleJointRobot, got {type(robot).__name__}{hint}")
    rules = rules or DesignRules()
    if scheme not in DESIGNED_SCHEMES:
        raise InvalidArgument("scheme", f"must be one of {DESIGNED_SCHEMES}, got {scheme!r}")
    m = (5 if scheme == "csmc" else 1) if order is None else order
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or not 1 <= m <= MAX_ORDER:
        raise InvalidArgument("order", f"must be an integer in 1…{MAX_ORDER} (GPIO order m), got {order!r}")
    if compensation not in (None, "model"):
        raise InvalidArgument("compensation", f"must be None or 'model', got {compensation!r}")
    for name, v in (("dt", dt), ("omega_o", omega_o), ("omega_c", omega_c), ("lam", lam)):
        if v is not None and not (np.isfinite(float(v)) and float(v) > 0):
            raise InvalidArgument(name, f"must be a finite number > 0, got {v!r}")
    if disturbance_lead is None:
        lead, lead_rule = (rules.disturbance_lead, "R6: half a control period") if m >= 2 else \
            (0.0, "R6: none (the ESO has no ξ̇ estimate)")
    else:
        lead, lead_rule = ctl.check_disturbance_lead(disturbance_lead, int(m)), "given"
    start = ctl.check_observer_start(rules.observer_start if observer_start is None else observer_start)
    dt = float(dt)
    sc = scenario if scenario is not None else arm_scenario(robot, dt=dt)
    modes = elastic_modes(robot, samples=samples, seed=seed)
    w_r = reference_bandwidth(sc.reference, sc.duration)
    t = np.linspace(0.0, float(sc.duration), 201)
    ratios = alpha_ratio(robot, sc, t)
    r_range = (float(ratios.min()), float(ratios.max()))
    share = rules.start_torque_share
    gains, rule_text, notes = _choose_gains(int(m), modes, w_r, r_range, omega_o, omega_c, lam,
                                            scheme, compensation, rules,
                                            lambda lo, hi: _start_bandwidth(robot, sc, lo, hi, share))
    rule_text["disturbance_lead"] = lead_rule
    rule_text["observer_start"] = "given" if observer_start is not None else "R7: the nominal rest value"
    check = _check_sampling(int(m), gains["omega_o"], gains["omega_c"], dt, modes.highest, discretization, rules)
    margin_ok = bool(check["margin"][0] < r_range[0] and check["margin"][1] > r_range[1])
    if not margin_ok:
        notes.append(f"the scenario's r = α/α0 range [{r_range[0]:.3f}, {r_range[1]:.3f}] leaves the sampled "
                     f"margin ({check['margin'][0]:.3f}, {check['margin'][1]:.3f})")
    torque_ratio = _reference_torque_ratio(robot, sc, t)
    start_ratio = start_torque_ratio(robot, sc, gains["omega_c"])
    if start_ratio > 1.0:
        notes.append(f"the start from rest asks for {start_ratio:.3g}× the torque limit at ω_c = "
                     f"{gains['omega_c']:.4g} rad/s (exact flatness map of the ideal transient): the first "
                     "moments saturate")
    if torque_ratio > 1.0:
        notes.append(f"the reference alone needs {torque_ratio:.3g}× the torque limit (exact flatness map, "
                     "nominal parameters): no law tracks it unsaturated")
    if not check["dt_ok"]:
        notes.append(f"dt = {dt:g} s cannot carry ω_o = {gains['omega_o']:.4g} rad/s "
                     f"(ω_o·dt = {check['omega_o_dt']:.3g}, ω_e,max·dt = {check['mode_dt']:.3g}); "
                     f"use dt ≤ {check['dt_suggested']:g} s")
    return Design(robot=str(robot.name), n=int(robot.n), scheme=scheme, order=int(m), dt=dt,
                  discretization=discretization, omega_o=gains["omega_o"], omega_c=gains["omega_c"],
                  lam=gains["lam"], compensation=compensation, modes=modes, reference_bandwidth=w_r,
                  rules=rule_text, omega_o_dt=check["omega_o_dt"], mode_dt=check["mode_dt"],
                  pole_spread=check["pole_spread"], dt_ok=check["dt_ok"], dt_suggested=check["dt_suggested"],
                  margin=check["margin"], margin_continuous=check["margin_continuous"], r_range=r_range,
                  margin_ok=margin_ok, torque_ratio=torque_ratio, start_torque_ratio=start_ratio,
                  scenario=str(getattr(sc, "name", "")), notes=tuple(notes), disturbance_lead=float(lead), observer_start=start)


def design_with_dt(robot: Any, *, dt: float | None = None, **kwargs: Any) -> Design:
    """:func:`design` at ``dt``, or, with ``dt`` None, at the design's own sampling period (rule
    R5): :data:`BASE_DT` when it carries the gains, else the design again at its
    ``dt_suggested`` (the gains do not depend on dt; the margin and the checks are then those of
    the period the run uses). ``kwargs`` go to :func:`design` (``scenario`` too: its dt is not
    read by the design).

    Returns
    -------
    Design
        ``Design.dt`` [s] is the period to run at.
    """
    if dt is not None:
        return design(robot, dt=dt, **kwargs)
    d = design(robot, dt=BASE_DT, **kwargs)
    return d if d.dt_ok else design(robot, dt=d.dt_suggested, **kwargs)


def _reference_torque_ratio(robot: Any, scenario: Any, t: np.ndarray) -> float:
    """``max_j max_t |τ_r,j| / τ_max,j`` of the reference through the exact flatness map (eq. 3)
    with the nominal parameters and no disturbance; NaN when the scenario has no torque limit."""
    lim = scenario.torque_limits
    if not np.any(np.isfinite(lim)):
        return math.nan
    jets = np.ascontiguousarray(np.moveaxis(scenario.reference.jets(t, 4), 0, 1))  # (T, 5, n)
    tau = np.abs(flatness.forward(robot, jets).tau).max(axis=0)
    return float(np.max(np.where(np.isfinite(lim), tau / lim, 0.0)))


def _choose_gains(m, modes, w_r, r_range, omega_o, omega_c, lam, scheme, compensation, rules, start_limit):
    """Rules R1 (or R1m), R2–R4 of :func:`design`; returns (gains, rule descriptions, notes).
    ``start_limit(lo, hi)`` is R2's start clause (:func:`_start_bandwidth`)."""
    text, notes = {}, []
    # R3's ratio: needed by R2's slack clause and by R3 itself, not when both gains are given
    ratio, reachable = (_ratio_for_margin(m, r_range[0], r_range[1], rules)
                        if omega_c is None or omega_o is None else (math.nan, True))
    fastest = max(modes.highest, modes.gravity_highest)
    if omega_c is None:
        by_ref, by_mode = rules.reference_ratio * w_r, rules.lowest_mode_fraction * modes.lowest
        caps = []
        by_r1 = rules.r1_slack * rules.observer_mode_ratio * fastest / ratio
        if by_ref <= by_r1 < by_mode:  # below the reference's own term the clause does not apply
            by_mode = by_r1
            caps.append(f"{rules.r1_slack:g}·R1/{ratio:.3g} = {by_r1:.4g}")
        if by_mode > by_ref:
            by_start = start_limit(by_ref, by_mode)
            if by_start < by_mode:
                by_mode = by_start
                caps.append(f"start: {by_start:.4g}")
        omega_c = max(by_ref, by_mode)
        mode_term = f"{rules.lowest_mode_fraction:g}·ω_e,min = {rules.lowest_mode_fraction * modes.lowest:.4g}"
        text["omega_c"] = (f"R2: max({rules.reference_ratio:g}·ω_r = {by_ref:.4g}, "
                           + (f"min({', '.join([mode_term] + caps)})" if caps else mode_term) + ") rad/s")
    else:
        text["omega_c"] = "given"
    omega_c = float(omega_c)
    if omega_o is None:
        if not reachable:
            notes.append(f"no ω_o/ω_c ≤ {rules.max_ratio:g} gives the GPIO(m = {m}) loop a margin holding "
                         f"r ∈ [{r_range[0]:.3f}, {r_range[1]:.3f}]")
        by_margin = ratio * omega_c
        if compensation is None:
            by_modes = rules.observer_mode_ratio * fastest
            omega_o = max(by_modes, by_margin)
            which = "ω_e,max" if modes.highest >= modes.gravity_highest else "ω_g,max"
            text["omega_o"] = (f"max(R1: {rules.observer_mode_ratio:g}·{which} = {by_modes:.4g}, "
                               f"R3: {ratio:.3g}·ω_c = {by_margin:.4g}) rad/s")
        else:
            by_residual, edge = _compensated_observer_bandwidth(m, modes.residual_stiffness, rules)
            omega_o = max(by_residual, by_margin)
            text["omega_o"] = (f"max(R1m: {rules.compensation_edge_factor:g}·{edge:.4g} = {by_residual:.4g}, "
                               f"R3: {ratio:.3g}·ω_c = {by_margin:.4g}) rad/s (model compensation)")
    else:
        text["omega_o"] = "given"
    if scheme == "csmc":
        if lam is None:
            lam = rules.lam_ref * (omega_c / rules.omega_c_ref) ** 4
            text["lam"] = f"R4: {rules.lam_ref:g}·(ω_c/{rules.omega_c_ref:g})^4 = {lam:.4g} rad/s^5"
        else:
            text["lam"] = "given"
        lam = float(lam)
    else:
        lam = None
    return {"omega_o": float(omega_o), "omega_c": omega_c, "lam": lam}, text, notes


def _compensated_observer_bandwidth(m: int, mu_range: tuple, rules: "DesignRules") -> tuple[float, float]:
    """R1m of :func:`design`: ``(factor · edge, edge)`` [rad/s], the edge the smallest ω_o whose
    compensated error loop is stable for every residual stiffness μ in ``mu_range`` [rad²/s²]
    (:func:`compensated_stiffness_interval`: ``μ < b ω_o²`` and, for negative μ, ``μ > a ω_o²``)."""
    a, b = compensated_stiffness_interval(m)
    lo, hi = (float(v) for v in mu_range)
    edge = 0.0
    if math.isfinite(hi) and hi > 0 and math.isfinite(b):
        edge = max(edge, math.sqrt(hi / b))
    if math.isfinite(lo) and lo < 0 and math.isfinite(a):
        edge = max(edge, math.sqrt(lo / a))
    return rules.compensation_edge_factor * edge, edge


def _check_sampling(m, omega_o, omega_c, dt, w_max, discretization, rules) -> dict:
    """Rule R5 of :func:`design` and the sampled/continuous margins at these gains."""
    wo_dt, mode_dt = omega_o * dt, w_max * dt
    dt_ok = wo_dt <= rules.omega_o_dt_max and mode_dt <= rules.mode_dt_max
    suggested = None
    if not dt_ok:
        suggested = _nice_dt_below(min(rules.omega_o_dt_max / omega_o, rules.mode_dt_max / max(w_max, 1e-300)))
    return {"omega_o_dt": wo_dt, "mode_dt": mode_dt, "dt_ok": bool(dt_ok), "dt_suggested": suggested,
            "pole_spread": _pole_spread(m, omega_o, dt, discretization),
            "margin": sampled_margin(m, omega_o, omega_c, dt, discretization),
            "margin_continuous": input_gain_margin(m, omega_o, omega_c)}
