"""The closed loop's named structures: what a run holds fixed (:class:`LoopModel`), what a period
advances (:class:`LoopState`), the log (:class:`LoopLog`), one chunk's signals
(:class:`SignalGrid`) and the scratch (:class:`LoopWorkspace`), with the loop's status codes and
counter slots.

They are numba-compatible NamedTuples of arrays (like :class:`flexjoint._kernels.KernelModel`):
the loop (:mod:`flexjoint.simulate.loop`) takes every array out of them once per call and
addresses the rest by index. Joints last; n joints, nb bodies, N = m + 4 observer states.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .. import _kernels as _k
from .._kernels import calls as _calls

__all__ = ["LoopModel", "LoopState", "LoopLog", "SignalGrid", "LoopWorkspace", "ST_OK",
           "ST_NONFINITE", "ST_BOUND", "ST_TRACKING", "ST_NOMINAL_MASS", "C_PERIOD", "C_ROW",
           "C_STATUS", "C_JOINT", "workspace"]

#: Loop status codes (``LoopState.counters[C_STATUS]``).
ST_OK, ST_NONFINITE, ST_BOUND, ST_TRACKING, ST_NOMINAL_MASS = 0, 1, 2, 3, 4
#: Counter slots: absolute period index of the next period, log rows written, status, joint.
C_PERIOD, C_ROW, C_STATUS, C_JOINT = 0, 1, 2, 3


class LoopModel(NamedTuple):
    """What stays fixed during a run (joints last; n joints, nb bodies, N = m + 4 observer states).

    Attributes
    ----------
    plant, nominal : KernelModel
        Link-side model of the true plant (its masses are scaled by ``SignalGrid.mass_scale``)
        and of the controller (M_0, Γ̂).
    K0, J0, B : (n,)
        Nominal stiffness [N·m/rad], motor inertia [kg·m²]; motor damping [N·m·s/rad] (also the
        plant's).
    Ad, Bd : (n, N, N), (n, N, 2)
        Discrete GPIO matrices (:class:`flexjoint.observers.GPIO`).
    law : int
        ``flexjoint.controllers.LAW_*`` code (``LAW_PYTHON`` for a law written in Python).
    params : (N_PARAMS, n)
        The law's numeric parameters (:attr:`flexjoint.controllers.Controller.params`).
    compensate : bool
        Model compensation (Γ̂) on.
    flat_K, flat_J, flat_s : (3, n), (3, n), (3, nb)
        Nominal parameter jets (value, rate, 2nd rate) for the nominal flatness map of Γ̂.
    tau_limit : (n,)
        Saturation |τ_j| ≤ tau_limit_j [N·m] (inf: none).
    dt : float
        Control period [s].
    substeps : int
        RK4 steps per period.
    state_bound : float
        Stop when any |x_c| exceeds it.
    tracking_bound : (n,)
        Stop when |q_r,j − q_j| exceeds it [rad] (inf: never).
    quantization : float
        Measurement quantization step [rad] (0: none).
    log_every : int
        Log every k-th period.
    recursive_alpha0 : bool
        α_0 products by O(n) recursions (an ABA for M_0⁻¹·, an RNEA for M_0·) instead of the
        Cholesky factor of M_0(y) (:func:`flexjoint.simulate.loop.uses_recursive_alpha0`).
    """

    plant: Any
    nominal: Any
    K0: np.ndarray
    J0: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    law: int
    params: np.ndarray
    compensate: bool
    flat_K: np.ndarray
    flat_J: np.ndarray
    flat_s: np.ndarray
    tau_limit: np.ndarray
    dt: float
    substeps: int
    state_bound: float
    tracking_bound: np.ndarray
    quantization: float
    log_every: int
    recursive_alpha0: bool


class LoopState(NamedTuple):
    """What one period advances (updated in place).

    Attributes
    ----------
    x : (4n,)
        Plant state ``(q, q̇, θ, θ̇)`` at the current period's start.
    z : (n, N)
        GPIO state (row j: Λ̂_0…Λ̂_3, ξ̂_0… of joint j).
    ctrl : (N_STATE, n)
        Controller state (row ``S_TAU_V`` = τ_v).
    tau_prev : (n,)
        Torque applied in the previous period [N·m].
    variation : (n,)
        ``Σ_{i<k} |τ_i − τ_{i−1}|`` so far [N·m].
    counters : (4,) int64
        ``[C_PERIOD]`` absolute index of the next period, ``[C_ROW]`` log rows written,
        ``[C_STATUS]`` ``ST_*`` code, ``[C_JOINT]`` joint (or state component) that stopped it.
    error_at_stop : (1,)
        |e| [rad] of the joint that lost tracking.
    """

    x: np.ndarray
    z: np.ndarray
    ctrl: np.ndarray
    tau_prev: np.ndarray
    variation: np.ndarray
    counters: np.ndarray
    error_at_stop: np.ndarray


class LoopLog(NamedTuple):
    """Log buffers, one row per logged period (R rows).

    Attributes
    ----------
    t : (R,)
        ``k dt`` [s].
    x : (R, 4n)
        Plant state at ``t``.
    tau_cmd, tau : (R, n)
        Commanded and applied torque [N·m], held over ``[t, t + dt)``.
    z : (R, n, N)
        GPIO state at ``t``.
    S, tau_v : (R, n)
        Sliding variable (CSMC's S of eq. 12, SMC/BLSMC's σ; else 0) and τ_v.
    variation : (R, n)
        Torque variation before ``t``, ``Σ_{i<k} |τ_i − τ_{i−1}|`` [N·m].
    """

    t: np.ndarray
    x: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    z: np.ndarray
    S: np.ndarray
    tau_v: np.ndarray
    variation: np.ndarray


class SignalGrid(NamedTuple):
    """One chunk's signals (L periods): reference on the period grid, plant signals on the RK4
    half-step grid ``t_k + i h/2`` (``h = dt/substeps``, ``2·substeps·L + 1`` points).

    Attributes
    ----------
    reference : (L, 5, n)
        ``q_r … q_r⁗`` at ``t_k``.
    stiffness, motor_inertia : (G, n)
        True K(t), J(t).
    mass_scale : (G, nb)
        True per-body mass scale.
    d1, d2 : (G, n)
        Link- and motor-side disturbance torques [N·m].
    noise : (L, n)
        Measurement noise [rad].
    """

    reference: np.ndarray
    stiffness: np.ndarray
    motor_inertia: np.ndarray
    mass_scale: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    noise: np.ndarray


class LoopWorkspace(NamedTuple):
    """Scratch of one loop (allocated once per run; never per period).

    Attributes
    ----------
    aba : tuple
        :func:`flexjoint._kernels.aba_workspace` (ABA and CRBA scratch).
    stages : (6, 4n)
        RK4 rows: stage derivatives k1…k4 (rows 0–3), the stage state (row 4) and the state at
        the substep's start (row 5).
    q_st, v_st, link_torque, qdd, spring : (n,)
        One plant evaluation: stage link position and velocity, link-side torque ``K(θ − q) +
        d1``, link acceleration (ABA) and spring torque ``K(θ − q)`` [N·m].
    s_st : (nb,)
        Body mass scales at the stage time.
    ref_now : (5, n)
        The period's reference jets ``q_r … q_r⁗`` (a copy of one row of the signal grid).
    y : (n,)
        Measured link position.
    chol : (n, n)
        Cholesky factor L of M_0(y) (lower; ``M_0 = L Lᵀ``).
    ones : (nb,)
        Unit mass scale (the nominal model).
    v, tau_cmd, tau, u, gamma, tmp : (n,)
        Virtual input τ_eq + τ_v [rad/s⁴], commanded and applied torque [N·m], observer input
        α_0(τ − Γ̂) [rad/s⁴], Γ̂ [N·m], scratch.
    z_next : (n, N)
        Next GPIO state.
    flat_in, flat_out : (5, n)
        Jets (y, Λ̂_1, Λ̂_2, Λ̂_3, 0) into and (θ, θ̇, θ̈, τ, Γ) out of the nominal flatness map.
    zero_d1, zero_d2 : (3, n), (n,)
        Zero disturbances for the nominal map.
    calls : (2, :data:`flexjoint._kernels.calls.SLOTS`) int64
        The tables of the chain's ABA (the plant's stages) and CRBA (``M_0(y)``) calls
        (:func:`flexjoint._kernels.calls.table_into`), filled by the loop body on each call.
    """

    aba: Any
    stages: np.ndarray
    q_st: np.ndarray
    v_st: np.ndarray
    link_torque: np.ndarray
    qdd: np.ndarray
    spring: np.ndarray
    s_st: np.ndarray
    ref_now: np.ndarray
    y: np.ndarray
    chol: np.ndarray
    ones: np.ndarray
    v: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    gamma: np.ndarray
    tmp: np.ndarray
    z_next: np.ndarray
    flat_in: np.ndarray
    flat_out: np.ndarray
    zero_d1: np.ndarray
    zero_d2: np.ndarray
    calls: np.ndarray


def workspace(n, nb, nz):
    """A :class:`LoopWorkspace` for n joints, nb bodies, N = nz observer states.

    Built by NumPy (the arrays' numba types are those of compiled code's own: C-ordered,
    writable, aligned): compiled, this constructor of 24 arrays was 1.9–2.2 s of a first run's
    compile, on the command's critical path."""
    return LoopWorkspace(_k.aba_workspace.py_func(n), np.zeros((6, 4 * n)), np.zeros(n), np.zeros(n),
                         np.zeros(n), np.zeros(n), np.zeros(n), np.ones(nb), np.zeros((5, n)),
                         np.zeros(n), np.zeros((n, n)), np.ones(nb), np.zeros(n), np.zeros(n),
                         np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, nz)),
                         np.zeros((5, n)), np.zeros((5, n)), np.zeros((3, n)), np.zeros(n),
                         np.zeros((2, _calls.SLOTS), np.int64))
