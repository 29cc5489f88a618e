r"""Fixed-step sampled closed loop: plant (RK4) + GPIO + control law, zero-order hold.

One control period ``k`` (``dt``, default 0.1 ms, the paper's sampling period) is, in order:

1. measure ``y = q(t_k)`` (+ optional noise, quantization); stop with "tracking lost" when
   ``|q_r,j(t_k) − q_j(t_k)|`` passes the tracking bound (see below);
2. the nominal mass matrix ``M_0(y)`` (CRBA) is factored in place (Cholesky, ``M_0 = L Lᵀ``); with
   ``compensation="model"`` the law's ``Γ̂ = Γ(y, Λ̂_1, Λ̂_2, Λ̂_3)`` comes from the nominal flatness
   map;
3. the law computes ``τ_cmd = α_0⁻¹ v + Γ̂`` with ``v = τ_eq + τ_v`` (eq. 13/22) — no solve,
   ``α_0⁻¹ v = diag(J_0/K_0) M_0 v = diag(J_0/K_0) L (Lᵀ v)``; ``τ = sat(τ_cmd)`` is applied and
   held (ZOH) over ``[t_k, t_k + dt)``; the torque variation ``Σ|τ_k − τ_{k−1}|`` is accumulated;
4. the observer input ``u = α_0(τ − Γ̂) = M_0⁻¹ (K_0/J_0 ∘ (τ − Γ̂))`` takes one Cholesky solve; the
   CSMC's ``S = τ_eq − u`` (eq. 12, applied torque) is computed and ``τ_v`` integrated;
5. the GPIO (eq. 6) advances with ``u`` and ``y`` (its matched, ZOH or Euler discretization);
6. the true plant (eq. 1, time-varying K(t), J(t), mass scales, d1(t), d2(t) at the RK4 stage
   times) advances by RK4 with ``substeps`` steps; a non-finite state or one beyond
   ``state_bound`` stops the run ("diverged").

One loop
    Steps 1–6 are one compiled (numba) function, :func:`_run_periods`, over named structures —
    :class:`LoopModel` (what does not change during a run), :class:`LoopState` (what a period
    advances), :class:`LoopLog` (the log buffers), :class:`SignalGrid` (one chunk's signals) and
    :class:`LoopWorkspace` (scratch) — with a phase mask (``PH_BEGIN`` 1–2, ``PH_COMMAND`` the
    built-in law's command, ``PH_APPLY`` saturation, variation, ``u``, log, ``PH_UPDATE`` the
    built-in law's state, ``PH_ADVANCE`` 5–6). A built-in law (a ``law_code``) runs all phases
    over a whole chunk (:func:`_run_chunk`); a law written in Python (``law_code =
    LAW_PYTHON``) runs the *same function* one period and phase at a time from a Python loop
    (:func:`_run_chunk_python`) with ``Controller.compute``/``update`` between the phases. There
    is one loop body, so the two paths cannot drift apart; a Python law pays one dispatch per
    phase and period, which is the price of calling Python at all.

    Cost: the period costs its arithmetic (CRBA, Cholesky, the law, the GPIO, four ABAs) and
    nothing else. Nothing allocates per period (every buffer lives in the workspace; the
    kernels write into given arrays). Compiled code increfs and decrefs (atomically) every array
    it binds: each array of a structure passed to a function, each slice or row view, each
    argument of a called function whose body numba cannot prune (loops with early exits, a
    call inside). So :func:`_run_periods` takes every array out of the structures once per
    call, addresses rows of the grid and of the RK4 table by index (or copies one small row into
    the workspace, e.g. the period's reference jets), writes the RK4 stages and the small steps
    out in place, and calls only leaf kernels (CRBA, Cholesky, ABA, the law, the GPIO). This
    took the two-link's period from ≈ 7.7 µs to ≈ 2.1 µs of CPU time (paper scenario, CSMC,
    GPIO m = 5; four ABAs are ≈ 1.6 µs of it); binding the kernel model and the ABA workspace in
    a call of their own costs ≈ 0.5 µs, more than one ABA. No ``fastmath``: results stay
    bit-identical to the plain evaluation order.

Signals
    The loop runs in chunks of ``chunk`` periods; before each chunk
    :meth:`flexjoint.scenarios.Scenario.sample` (the only sampler) evaluates the scenario's
    reference jets on the period grid and the true parameters and disturbances on the RK4
    half-step grid, vectorized. Times are exact multiples (``k dt``), so the results do not depend
    on the chunk size.

Chattering
    The loop accumulates the total variation ``V(t_k) = Σ_{i<k} |τ_i − τ_{i−1}|`` of the applied
    torque at every control period and logs it at the log rate (``torque_variation``, plus the end
    value ``torque_variation_end``), so the chattering index of any window on the log grid does not
    depend on ``log_every`` (:func:`flexjoint.metrics.chattering`).

Status
    ``"ok"``; ``"diverged at t = … s: …"`` (non-finite state, or beyond ``state_bound``); or
    ``"tracking lost at t = … s: joint <name>, |e| = … rad (bound …)"``. The default tracking
    bound (``tracking_bound="auto"``) of joint j is ``max(10 R_j, 10 |e_j(0)|, 0.1)`` [rad, or m
    for a prismatic joint], with ``R_j = max_t |q_r,j(t) − q_r,j(0)|`` the reference's peak
    excursion over the run (position sampled on at most 100 001 points): a loop that tracks at all
    stays within a fraction of the motion it is asked to make, while a loop whose error is ten
    times the whole motion no longer follows the reference, even when saturation keeps the state
    finite. The initial-error term keeps a run that starts off the reference from being called
    lost at once, and the 0.1 floor covers references that hold still. A float or (n,) array gives
    the bound directly; ``None`` disables the check.

Ensembles
    :func:`simulate_many` runs N :class:`Member` loops (one robot; own controller, scenario,
    initial state, seed) chunk by chunk, each chunk of all members in one compiled call that
    spreads the members over the cores (numba ``prange``), each member with its own workspace;
    every member's numbers equal those of its single :func:`simulate` run.

The true lumped disturbance ξ and the true Λ1…Λ3 need no feedback and are computed after the run
from the logged states by the exact reverse flatness map (:func:`flexjoint.flatness.reverse`).
"""

from __future__ import annotations

import json
import math
import numbers
import os
import sys
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange
from numba.typed import List as _TypedList

from . import _kernels as _k
from . import controllers as _ctl
from . import flatness as _flat
from . import observers as _obs
from ._io import atomic_open
from .errors import InvalidArgument, InvalidArgumentType, ResultFileError

__all__ = ["SimulationResult", "SimulationDiverged", "Member", "simulate", "simulate_many",
           "initial_state", "LoopModel", "LoopState", "LoopLog", "SignalGrid", "LoopWorkspace"]


class SimulationDiverged(RuntimeError):
    """Raised (only with ``on_divergence="raise"``) when a run stops early (diverged or tracking
    lost)."""


#: Loop status codes (``LoopState.counters[C_STATUS]``).
ST_OK, ST_NONFINITE, ST_BOUND, ST_TRACKING, ST_NOMINAL_MASS = 0, 1, 2, 3, 4
#: Counter slots: absolute period index of the next period, log rows written, status, joint.
C_PERIOD, C_ROW, C_STATUS, C_JOINT = 0, 1, 2, 3
#: Floor of the automatic tracking bound [rad] (or m): references that hold still.
TRACKING_FLOOR = 0.1
#: Factor of the automatic tracking bound on the reference's peak excursion.
TRACKING_FACTOR = 10.0


# ----------------------------------------------------------------------------------------------
# named structures of the loop (numba-compatible NamedTuples of arrays, like KernelModel)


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


@njit(cache=True)
def _workspace(n, nb, nz):
    """A :class:`LoopWorkspace` for n joints, nb bodies, N = nz observer states."""
    return LoopWorkspace(_k.aba_workspace(n), np.zeros((6, 4 * n)), np.zeros(n), np.zeros(n),
                         np.zeros(n), np.zeros(n), np.zeros(n), np.ones(nb), np.zeros((5, n)),
                         np.zeros(n), np.zeros((n, n)), np.ones(nb), np.zeros(n), np.zeros(n),
                         np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, nz)),
                         np.zeros((5, n)), np.zeros((5, n)), np.zeros((3, n)), np.zeros(n))


# ----------------------------------------------------------------------------------------------
# compiled steps of one period, on plain arrays
#
# Each step takes the arrays it touches, never a structure, and creates no view: rows of the
# signal grid and of the RK4 stage table are addressed by index (or copied into a small
# workspace vector when a kernel wants a 1-D argument). A compiled function increfs/decrefs
# every array it binds (a structure binds all of its arrays, a slice creates a new one); numba
# removes those atomic operations only in straight-line code, so in the per-period functions,
# which branch and call the kernels, each binding costs two atomic memory operations per call.
# Legend of the short names: x plant state (q, q̇, θ, θ̇) (4n,); z GPIO state (n, N); ctrl law
# state; y measured q; i period index within the chunk; g index on the RK4 half-step grid;
# K, J, S, d1, d2 the grid's true stiffness, motor inertia, mass scale and disturbances.


@njit(cache=True, error_model="numpy")
def _chol_mul(L, b, out):
    """``out = L Lᵀ b`` (= M_0 b from its Cholesky factor) in O(n²); ``out`` must not alias ``b``."""
    n = b.shape[0]
    for k in range(n):  # w = Lᵀ b into out
        acc = 0.0
        for r in range(k, n):
            acc += L[r, k] * b[r]
        out[k] = acc
    for i in range(n - 1, -1, -1):  # out = L w, bottom-up: row i reads w[0..i] not yet overwritten
        acc = 0.0
        for k in range(i + 1):
            acc += L[i, k] * out[k]
        out[i] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _measure(i, x, reference, noise, tracking_bound, quantization, y, ref_now, counters,
             error_at_stop):
    """Step 1: copy the period's reference row into ``ref_now``, check tracking, measure ``y``.

    Returns ``ST_OK`` or ``ST_TRACKING`` (then ``counters`` and ``error_at_stop`` name the
    first joint beyond its bound). Inlined into the loop: as a call, the reference counting of
    its arguments costs ≈ 60 ns a period."""
    n = y.shape[0]
    for d in range(5):
        for j in range(n):
            ref_now[d, j] = reference[i, d, j]
    status = ST_OK
    for j in range(n):
        e = abs(ref_now[0, j] - x[j])
        if status == ST_OK and e > tracking_bound[j]:
            counters[C_STATUS] = ST_TRACKING
            counters[C_JOINT] = j
            error_at_stop[0] = e
            status = ST_TRACKING
        yj = x[j] + noise[i, j]
        if quantization > 0.0:
            yj = quantization * np.round(yj / quantization)
        y[j] = yj
    return status


@njit(cache=True, error_model="numpy")
def _factor_nominal(nominal, y, ones, aba_ws, chol, counters):
    """Step 2: ``M_0(y) = L Lᵀ`` into ``chol``; ``ST_OK`` or ``ST_NOMINAL_MASS`` (not SPD)."""
    _k.crba_into(nominal, y, ones, aba_ws, chol)
    if _k.cholesky_into(chol):
        return ST_OK
    counters[C_STATUS] = ST_NOMINAL_MASS
    return ST_NOMINAL_MASS


@njit(cache=True, error_model="numpy")
def _gamma_hat(nominal, y, z, flat_in, flat_out, zero_d1, zero_d2, flat_K, flat_J, B, flat_s,
               gamma):
    """Γ̂ = Γ(y, Λ̂_1, Λ̂_2, Λ̂_3) of the nominal flatness map into ``gamma`` [N·m]."""
    n = y.shape[0]
    for j in range(n):
        flat_in[0, j] = y[j]
        flat_in[1, j] = z[j, 1]
        flat_in[2, j] = z[j, 2]
        flat_in[3, j] = z[j, 3]
        flat_in[4, j] = 0.0
    _flat._forward_one(nominal, flat_in, zero_d1, zero_d2, flat_K, flat_J, B, flat_s, flat_out)
    for j in range(n):
        gamma[j] = flat_out[4, j]


@njit(cache=True, inline="always")
def _zero(a):
    """``a[:] = 0`` without a view."""
    for j in range(a.shape[0]):
        a[j] = 0.0


@njit(cache=True, error_model="numpy")
def _torque_command(J0, K0, chol, v, gamma, tmp, tau_cmd):
    """Step 3 after the law: ``τ_cmd = diag(J_0/K_0) M_0 v + Γ̂`` into ``tau_cmd``."""
    _chol_mul(chol, v, tmp)
    for j in range(v.shape[0]):
        tau_cmd[j] = J0[j] / K0[j] * tmp[j] + gamma[j]


@njit(cache=True, error_model="numpy")
def _log_period(log, row, t, law, params, y, ref_now, x, z, ctrl, tau_cmd, tau, u):
    """Write log row ``row`` (but its torque variation): time, state, torques, GPIO state,
    sliding variable, τ_v."""
    n = y.shape[0]
    log.t[row] = t
    for a in range(x.shape[0]):
        log.x[row, a] = x[a]
    for j in range(n):
        log.tau_cmd[row, j] = tau_cmd[j]
        log.tau[row, j] = tau[j]
        for a in range(z.shape[1]):
            log.z[row, j, a] = z[j, a]
        if law == _ctl.LAW_CSMC:
            log.S[row, j] = _ctl._tau_eq_j(params, j, y, ref_now, z) - u[j]
        elif law == _ctl.LAW_SMC or law == _ctl.LAW_BLSMC:
            log.S[row, j] = _ctl._sigma(params, j, y, ref_now, z)
        else:
            log.S[row, j] = 0.0
        log.tau_v[row, j] = ctrl[_ctl.S_TAU_V, j]


@njit(cache=True, error_model="numpy", inline="always")
def _state_status(x, state_bound, counters):
    """``ST_OK``, ``ST_NONFINITE`` or ``ST_BOUND`` (first offending component in ``C_JOINT``;
    a non-finite one first). Inlined into the loop (see :func:`_measure`)."""
    status = ST_OK
    for c in range(x.shape[0]):
        if status != ST_NONFINITE and not np.isfinite(x[c]):
            counters[C_JOINT] = c
            status = ST_NONFINITE
    for c in range(x.shape[0]):
        if status == ST_OK and abs(x[c]) > state_bound:
            counters[C_JOINT] = c
            status = ST_BOUND
    if status != ST_OK:
        counters[C_STATUS] = status
    return status


#: Phases of :func:`_run_periods` (bit mask): steps 1–2, the built-in law's command (3), steps
#: 3–4 after the command, the built-in law's state update, the GPIO sample (5), the plant's RK4
#: period with the state check (6). ``PH_ADVANCE`` is steps 5–6; ``PH_CONTROL`` is every step
#: of the controller (1–5), what a plant outside the loop is driven by.
PH_BEGIN, PH_COMMAND, PH_APPLY, PH_UPDATE, PH_OBSERVE, PH_PLANT = 1, 2, 4, 8, 16, 32
PH_ADVANCE = PH_OBSERVE | PH_PLANT
PH_CONTROL = PH_BEGIN | PH_COMMAND | PH_APPLY | PH_UPDATE | PH_OBSERVE
PH_ALL = PH_CONTROL | PH_PLANT


@njit(cache=True, error_model="numpy")
def _run_periods(model, state, log, grid, ws, i0, i1, phases):
    """Periods ``i0 … i1 − 1`` of the chunk, the phases in ``phases`` (``PH_*``); the status.

    The one loop body: the compiled chunk is ``phases = PH_ALL`` over the whole chunk; a law
    written in Python runs one period at a time as ``PH_BEGIN``, its ``compute``, ``PH_APPLY``,
    its ``update``, ``PH_ADVANCE``. Every array is taken out of the structures once per call,
    here, and the period reads and writes them by index (legend above); the plant's RK4 stages
    and the small steps are written out in place rather than called, because a call that binds
    the kernel model and the ABA workspace (22 arrays) costs ≈ 0.5 µs of reference counting,
    more than an ABA of the two-link. Longer than 80 lines for that reason.
    """
    plant, nominal, B, K0, J0, Ad, Bd = (model.plant, model.nominal, model.B, model.K0, model.J0,
                                         model.Ad, model.Bd)
    law, params, tau_limit, tracking_bound = (model.law, model.params, model.tau_limit,
                                              model.tracking_bound)
    dt, substeps, state_bound = model.dt, model.substeps, model.state_bound
    quantization, log_every = model.quantization, model.log_every
    reference, noise = grid.reference, grid.noise
    K, J, S, d1, d2 = grid.stiffness, grid.motor_inertia, grid.mass_scale, grid.d1, grid.d2
    x, z, ctrl, tau_prev, variation = state.x, state.z, state.ctrl, state.tau_prev, state.variation
    counters, error_at_stop = state.counters, state.error_at_stop
    aba_ws, st, q, v_st, s = ws.aba, ws.stages, ws.q_st, ws.v_st, ws.s_st
    spring, link_torque, qdd, ref_now = ws.spring, ws.link_torque, ws.qdd, ws.ref_now
    y, chol, ones, v, tau_cmd, tau, u = ws.y, ws.chol, ws.ones, ws.v, ws.tau_cmd, ws.tau, ws.u
    gamma, tmp, z_next = ws.gamma, ws.tmp, ws.z_next
    n, nb, nx, nz = y.shape[0], s.shape[0], x.shape[0], z.shape[1]
    h = dt / substeps  # RK4 step
    with_gravity = _k.plain(True)
    status = ST_OK
    for i in range(i0, i1):
        if phases & PH_BEGIN:  # 1–2: measure, tracking check, M_0(y) = L Lᵀ, Γ̂
            status = _measure(i, x, reference, noise, tracking_bound, quantization, y, ref_now,
                              counters, error_at_stop)
            if status != ST_OK:
                break
            _k.crba_into(nominal, y, ones, aba_ws, chol)
            if not _k.cholesky_into(chol):
                counters[C_STATUS] = ST_NOMINAL_MASS
                status = ST_NOMINAL_MASS
                break
            if model.compensate:
                _gamma_hat(nominal, y, z, ws.flat_in, ws.flat_out, ws.zero_d1, ws.zero_d2,
                           model.flat_K, model.flat_J, B, model.flat_s, gamma)
            else:
                for j in range(n):
                    gamma[j] = 0.0
        if phases & PH_COMMAND:  # 3: the law's v; τ_cmd = diag(J_0/K_0) M_0 v + Γ̂
            _ctl.law_virtual_input(law, params, y, ref_now, z, ctrl, v)
            _chol_mul(chol, v, tmp)
            for j in range(n):
                tau_cmd[j] = J0[j] / K0[j] * tmp[j] + gamma[j]
        if phases & PH_APPLY:  # 3–4: saturation, variation, u = α_0(τ − Γ̂), log
            k = counters[C_PERIOD]
            logged = k % log_every == 0
            row = counters[C_ROW]
            for j in range(n):
                if logged:  # V(t_k) = Σ_{i<k}: before this period's jump
                    log.variation[row, j] = variation[j]
                t = tau_cmd[j]
                if t == t:  # a NaN command stays NaN (min/max would turn it into −τ_max): the
                    t = min(tau_limit[j], max(-tau_limit[j], t))  # plant state then diverges
                tau[j] = t
                if k != 0:
                    variation[j] += abs(t - tau_prev[j])
                tau_prev[j] = t
                tmp[j] = K0[j] / J0[j] * (t - gamma[j])
            _k.cho_solve_into(chol, tmp, u)
            if logged:  # not t0 + i dt: the same times whatever the chunking
                _log_period(log, row, k * dt, law, params, y, ref_now, x, z, ctrl, tau_cmd, tau,
                            u)
                counters[C_ROW] = row + 1
        if phases & PH_UPDATE:
            _ctl.law_state_update(law, params, dt, y, ref_now, z, u, tau_cmd, tau, ctrl)
        if phases & PH_OBSERVE:  # 5: GPIO sample
            _obs.gpio_step(Ad, Bd, z, u, y, z_next)
            for j in range(n):
                for a in range(nz):
                    z[j, a] = z_next[j, a]
        if phases & PH_PLANT:  # 6: plant RK4 with the held τ; table rows 0–3 k1…k4, 4 stage
            # state, 5 start state
            for sub in range(substeps):
                g0 = 2 * (substeps * i + sub)  # grid index of the substep's start (mid, end)
                for a in range(nx):
                    st[5, a] = x[a]
                for c in range(4):  # stage c + 1 evaluates ẋ at row src into row c
                    src = 5 if c == 0 else 4
                    g = g0 + (0 if c == 0 else (2 if c == 3 else 1))
                    for j in range(n):  # eq. (1) with the true K(t), J(t), scales, d1, d2
                        q[j] = st[src, j]
                        v_st[j] = st[src, n + j]
                        spring[j] = K[g, j] * (st[src, 2 * n + j] - st[src, j])
                        link_torque[j] = spring[j] + d1[g, j]
                    for b in range(nb):
                        s[b] = S[g, b]
                    _k.aba_into(plant, q, v_st, link_torque, s, with_gravity, aba_ws, qdd)
                    for j in range(n):
                        st[c, j] = st[src, n + j]
                        st[c, n + j] = qdd[j]
                        st[c, 2 * n + j] = st[src, 3 * n + j]
                        st[c, 3 * n + j] = ((tau[j] + d2[g, j] - B[j] * st[src, 3 * n + j]
                                             - spring[j]) / J[g, j])
                    if c < 2:  # next stage state: x + h/2 k1, x + h/2 k2, x + h k3
                        for a in range(nx):
                            st[4, a] = st[5, a] + 0.5 * h * st[c, a]
                    elif c == 2:
                        for a in range(nx):
                            st[4, a] = st[5, a] + h * st[c, a]
                for a in range(nx):
                    x[a] += h / 6.0 * (st[0, a] + 2.0 * st[1, a] + 2.0 * st[2, a] + st[3, a])
            counters[C_PERIOD] += 1
            status = _state_status(x, state_bound, counters)
            if status != ST_OK:
                break
    return status


@njit(cache=True, nogil=True)
def _run_chunk(model, state, log, grid, ws):
    """All periods of one chunk with a built-in law; returns the status (``ST_*``)."""
    # np.int64(…): a literal 0 or PH_ALL would be typed Literal[int] and compile a second copy
    # of the loop besides the one the Python-law path uses (≈ 8 s of compile each)
    return _run_periods(model, state, log, grid, ws, np.int64(0), grid.reference.shape[0],
                        np.int64(PH_ALL))


# steps 1–3 on the structures (benchmarks and tests time or check them alone)


@njit(cache=True)
def _period_begin(model, state, grid, i, ws):
    """Steps 1–2 of period ``i`` of the chunk: measure, check tracking, factor M_0(y), Γ̂.

    Returns the status (``ST_OK``, ``ST_TRACKING`` or ``ST_NOMINAL_MASS``)."""
    status = _measure(i, state.x, grid.reference, grid.noise, model.tracking_bound,
                      model.quantization, ws.y, ws.ref_now, state.counters, state.error_at_stop)
    if status == ST_OK:
        status = _factor_nominal(model.nominal, ws.y, ws.ones, ws.aba, ws.chol, state.counters)
    if status == ST_OK and model.compensate:
        _gamma_hat(model.nominal, ws.y, state.z, ws.flat_in, ws.flat_out, ws.zero_d1, ws.zero_d2,
                   model.flat_K, model.flat_J, model.B, model.flat_s, ws.gamma)
    elif status == ST_OK:
        _zero(ws.gamma)
    return status


@njit(cache=True)
def _builtin_command(model, state, grid, i, ws):
    """Step 3 for a built-in law: ``τ_cmd = diag(J_0/K_0) M_0 v + Γ̂`` into ``ws.tau_cmd``."""
    _ctl.law_virtual_input(model.law, model.params, ws.y, ws.ref_now, state.z, state.ctrl, ws.v)
    _torque_command(model.J0, model.K0, ws.chol, ws.v, ws.gamma, ws.tmp, ws.tau_cmd)


@njit(cache=True)
def _period_apply(model, state, log, grid, i, ws):
    """Steps 3–4 after the command: saturate, accumulate the torque variation, the observer
    input ``u = α_0(τ − Γ̂)``, and log the period (state and torque at ``t_k``)."""
    return _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_APPLY))


@njit(cache=True)
def _check_state(model, state):
    """``ST_OK``, ``ST_NONFINITE`` or ``ST_BOUND`` (first offending component in ``C_JOINT``)."""
    return _state_status(state.x, model.state_bound, state.counters)


@njit(cache=True, parallel=True, nogil=True)
def _run_chunks_parallel(models, states, logs, grids, workspaces, statuses):
    """:func:`_run_chunk` of every member at once, members spread over the cores."""
    for i in prange(len(models)):
        b = np.int64(i)
        if statuses[b] == ST_OK and grids[b].reference.shape[0] > 0:
            statuses[b] = _run_chunk(models[b], states[b], logs[b], grids[b], workspaces[b])


def _alpha0_matrix(model, ws) -> np.ndarray:
    """α_0(y) = M_0⁻¹ K_0 J_0⁻¹ (n, n) from the period's Cholesky factor (Python-law path)."""
    n = ws.y.shape[0]
    out = np.empty((n, n))
    col = np.empty(n)
    for j in range(n):
        e = np.zeros(n)
        e[j] = model.K0[j] / model.J0[j]
        _k.cho_solve_into(ws.chol, e, col)
        out[:, j] = col
    return out


def _run_chunk_python(controller, model, state, log, grid, ws):
    """The same periods for a law written in Python (``Controller.compute``/``update``)."""
    gamma_kw = getattr(controller, "compensation", None) == "model"
    for i in range(grid.reference.shape[0]):
        status = _run_periods(model, state, log, grid, ws, i, i + 1, PH_BEGIN)
        if status != ST_OK:
            return status
        t = float(state.counters[C_PERIOD]) * model.dt
        alpha0 = _alpha0_matrix(model, ws)
        ref = grid.reference[i]
        kw = {"gamma_hat": ws.gamma.copy()} if gamma_kw else {}
        tau_cmd = np.asarray(controller.compute(t, ws.y.copy(), ref, state.z.copy(), alpha0,
                                                state.ctrl.copy(), **kw), dtype=float)
        if tau_cmd.shape != ws.tau_cmd.shape:
            raise InvalidArgument("controller", f"{type(controller).__name__}.compute returned shape "
                                  f"{tau_cmd.shape}; it must return the torque command ({ws.y.shape[0]},)")
        ws.tau_cmd[:] = tau_cmd
        _run_periods(model, state, log, grid, ws, i, i + 1, PH_APPLY)
        new_state = controller.update(t, ws.y.copy(), ref, state.z.copy(), alpha0, ws.tau_cmd.copy(),
                                      ws.tau.copy(), state.ctrl.copy(), model.dt, **kw)
        if new_state is not None:
            new_state = np.asarray(new_state, dtype=float)
            if new_state.shape != state.ctrl.shape:
                raise InvalidArgument("controller", f"{type(controller).__name__}.update returned shape "
                                      f"{new_state.shape}; the state from reset() has {state.ctrl.shape}")
            state.ctrl[...] = new_state  # Controller.update returns the new state
        status = _run_periods(model, state, log, grid, ws, i, i + 1, PH_ADVANCE)
        if status != ST_OK:
            return status
    return ST_OK


# ----------------------------------------------------------------------------------------------
# a plant outside the loop: the loop's structures behind a one-element typed list (a "handle"),
# so that one period costs one cheap dispatch from Python (unboxing the structures themselves,
# ~70 arrays, costs tens of µs a call)


def _handle(run, grid) -> _TypedList:
    """The structures of ``run`` with the chunk's ``grid`` as one compiled-side object."""
    handle = _TypedList()
    handle.append((run.model, run.state, run.log, grid, run.ws))
    return handle


@njit(cache=True, error_model="numpy")
def _control_period(handle, i, ring):
    """Every controller step of period ``i`` of the chunk (``PH_CONTROL``: measure the state's
    ``q``, M_0(y), Γ̂, the law, saturation, log, the law's update, the GPIO sample) and the
    period count; the status. ``ring``: log into row 0 every period (a loop without a log).
    Straight-line code (no branch here), so numba drops the reference counting of the
    structures taken out of the handle."""
    model, state, log, grid, ws = handle[0]
    state.counters[C_ROW] = state.counters[C_ROW] * (1 - ring)
    status = _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_CONTROL))
    state.counters[C_PERIOD] += status == ST_OK
    return status


@njit(cache=True, error_model="numpy")
def _measured_period(handle, i):
    """:func:`_control_period` of a loop without a log (``ring``) whose measured ``q`` was just
    written into the state: ``ST_NONFINITE`` (and nothing done) when it is not finite."""
    model, state, log, grid, ws = handle[0]
    x = state.x
    finite = True
    for j in range(ws.y.shape[0]):
        finite = finite and np.isfinite(x[j])
    if not finite:
        return ST_NONFINITE
    state.counters[C_ROW] = 0
    status = _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_CONTROL))
    state.counters[C_PERIOD] += status == ST_OK
    return status


@njit(cache=True, error_model="numpy")
def _plant_period(handle, i):
    """The plant's RK4 period ``i`` of the chunk under the held ``ws.tau`` (``PH_PLANT``: the
    period count and the state check included); the status."""
    model, state, log, grid, ws = handle[0]
    return _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_PLANT))


@njit(cache=True, error_model="numpy")
def _state_check(handle, check):
    """``ST_OK``, ``ST_NONFINITE`` or ``ST_BOUND`` of the state's first ``check`` components."""
    model, state, log, grid, ws = handle[0]
    return _state_status(state.x[:check], model.state_bound, state.counters)


def _take_state(plant, q, x: np.ndarray, n: int) -> None:
    """The plant's state into the loop's ``x`` after a step: its full state where it has one,
    else its measured ``q`` (the rest of ``x`` stays NaN)."""
    state = plant.state
    if state is not None:
        x[:] = state
    else:
        x[:n] = q


def _run_external(run: _Run, plant, grid: SignalGrid) -> int:
    """One chunk against a plant outside the loop, one period at a time: the loop's controller
    steps on the plant's state (:func:`_control_period`), then ``plant.step`` under the applied
    torque, then the state check; the status."""
    handle = _handle(run, grid)
    x, n, tau = run.state.x, run.robot.n, run.ws.tau
    check = run.checked or x.shape[0]
    for i in range(grid.reference.shape[0]):
        code = _control_period(handle, i, False)
        if code != ST_OK:
            return code
        q = plant.step(tau.copy())  # a copy: the plant may keep what it is given
        _take_state(plant, q, x, n)
        code = _state_check(handle, check)
        if code != ST_OK:
            return code
    return ST_OK


def _check_plant(plant, run: _Run) -> None:
    """A plant for ``simulate(plant=…)``: the protocol, the run's joints and control period."""
    from .plant import Plant  # the protocol only (no dependency of the loop)

    if not isinstance(plant, Plant):
        raise InvalidArgumentType("plant", f"must implement flexjoint.plant.Plant (n, dt, t, state, "
                                  f"reset(x0, t0), step(tau)), got {type(plant).__name__}")
    if int(plant.n) != run.robot.n:
        raise InvalidArgument("plant", f"has n = {plant.n} joints; the robot has n = {run.robot.n}")
    if not abs(float(plant.dt) - run.model.dt) <= 1e-12 * run.model.dt:
        raise InvalidArgument("plant", f"steps dt = {plant.dt} s; the run's control period is "
                              f"dt = {run.model.dt} s")
    if run.model.law == _ctl.LAW_PYTHON:
        raise InvalidArgument("plant", "a law written in Python runs only against flexjoint's own "
                              "plant (plant=None); use a built-in law (CSMC, ADRC, SMC, BLSMC)")
    if run.model.substeps != 1:
        raise InvalidArgument("substeps", "belongs to the plant when plant= is given (e.g. "
                              "MuJoCoPlant(substeps=…)); leave it 1")


def _reset_plant(run: _Run, plant) -> None:
    """Put ``plant`` in the run's initial state; the loop's ``x`` then holds what it reports."""
    n, x = run.robot.n, run.state.x
    q = np.asarray(plant.reset(run.x0.copy(), 0.0), dtype=float)
    if plant.state is None:
        x[n:] = np.nan
        run.checked = n
    _take_state(plant, q, x, n)


def _plant_run(robot, scenario, dt: float, substeps: int, state_bound: float) -> _Run:
    """The structures of flexjoint's own plant alone (:class:`flexjoint.control_loop.FlexjointPlant`):
    the nominal robot's link model with the scenario's true K(t), J(t), mass scales and
    disturbances; the controller's fields are zeros the plant phase never reads."""
    n, nb = robot.n, robot.links.n_bodies
    run = _Run()
    run.robot, run.scenario, run.controller, run.observer = robot, scenario, None, None
    run.opts = _Options(int(substeps), 1, 0.0, 0.0, float(state_bound), None, "stop", 5000, False)
    run.rng = np.random.default_rng(0)
    run.steps, run.x0, run.seed = 0, np.zeros(4 * n), 0
    km = type(robot.kernel_model)(*(np.array(a) if isinstance(a, np.ndarray) else a
                                    for a in robot.kernel_model))
    z3 = np.zeros((3, n))
    run.model = LoopModel(km, km, np.array(robot.K, dtype=float), np.array(robot.J, dtype=float),
                          np.array(robot.B, dtype=float), np.zeros((n, 4, 4)), np.zeros((n, 4, 2)), 0,
                          np.zeros((_ctl.N_PARAMS, n)), False, z3, z3.copy(), np.zeros((3, nb)),
                          np.full(n, np.inf), float(dt), int(substeps), float(state_bound),
                          np.full(n, np.inf), 0.0, 1)
    run.state = LoopState(np.zeros(4 * n), np.zeros((n, 4)), np.zeros((1, n)), np.zeros(n),
                          np.zeros(n), np.zeros(4, np.int64), np.zeros(1))
    run.log = _ring_log(n, 4)
    run.ws = _workspace(n, nb, 4)
    return run


def _ring_log(n: int, nz: int) -> LoopLog:
    """A one-row log (a loop that keeps only its latest period)."""
    return LoopLog(np.zeros(1), np.zeros((1, 4 * n)), np.zeros((1, n)), np.zeros((1, n)),
                   np.zeros((1, n, nz)), np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n)))


# ----------------------------------------------------------------------------------------------
# result


@dataclass
class SimulationResult:
    """Logged closed-loop signals (python-control style: named arrays, joints last).

    Attributes
    ----------
    t : (T,)
        Sample times [s] (every ``log_every``-th control period).
    q, dq, theta, dtheta : (T, n)
        Link position [rad], velocity [rad/s], motor position [rad], velocity [rad/s].
    tau_cmd, tau : (T, n)
        Commanded and applied (saturated) motor torque [N·m], held over the period.
    ref : (T, 5, n)
        Reference jets ``q_r, q̇_r, …, q_r⁗``.
    estimates : (T, n, m+4)
        Observer state ``Λ̂0…Λ̂3, ξ̂0…ξ̂_{m−1}`` per joint (with model compensation ξ̂ estimates
        ``ξ + α0 Γ̂``, the part of ξ the nominal model does not explain).
    S : (T, n)
        Sliding variable (CSMC: eq. 12 with the applied torque; SMC/BLSMC: σ); zeros for ADRC.
    tau_v : (T, n)
        CSMC's integral term τ_v (eq. 13).
    true_jets : (T, 5, n)
        True ``q, q̇, q̈, q⃛, q⁗`` (reverse flatness map of the logged state).
    xi : (T, n)
        True lumped disturbance ξ = q⁗ − α0 τ (eq. 4).
    joint_names : tuple of str
    status : str
        ``"ok"``, ``"diverged at t = … s: …"`` or ``"tracking lost at t = … s: …"``.
    meta : dict
        Robot, controller, observer, scenario, dt, wall time, versions.
    torque_variation : (T, n) or None
        ``V(t_k) = Σ_{i<k} |τ_i − τ_{i−1}|`` [N·m], accumulated at every control period (not
        from the log), logged before period k's own change.
    torque_variation_end : (n,) or None
        V at the end of the run [N·m] (all periods done).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    ref: np.ndarray
    estimates: np.ndarray
    S: np.ndarray
    tau_v: np.ndarray
    true_jets: np.ndarray
    xi: np.ndarray
    joint_names: tuple
    status: str = "ok"
    meta: dict = field(default_factory=dict)
    torque_variation: np.ndarray | None = None
    torque_variation_end: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def t_end(self) -> float:
        """End of the simulated interval [s]: periods done × dt (from ``meta``), else the last
        sample plus one logging interval."""
        if "steps_done" in self.meta and "dt" in self.meta:
            return float(self.meta["steps_done"]) * float(self.meta["dt"])
        if self.t.size >= 2:
            return float(self.t[-1] + (self.t[-1] - self.t[-2]))
        return float(self.t[-1]) if self.t.size else 0.0

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``e = q_r − q`` (T, n) [rad]."""
        return self.ref[:, 0] - self.q

    @property
    def xi_hat(self) -> np.ndarray:
        """Observer's ξ̂0 (T, n)."""
        return self.estimates[:, :, 4]

    _ARRAYS = ("t", "q", "dq", "theta", "dtheta", "tau_cmd", "tau", "ref", "estimates", "S",
               "tau_v", "true_jets", "xi")
    _OPTIONAL = ("torque_variation", "torque_variation_end")

    def animate(self, path: str | os.PathLike, robot: Any = None, **kw: Any):
        """An animated GIF of the run (:func:`flexjoint.animation.animate`: the arm at ``q`` and
        at the reference, the spring deflection θ − q); returns ``(path, frames)``."""
        from .animation import animate  # matplotlib's animation writer: only when drawing

        return animate(self, path, robot, **kw)

    def to_npz(self, path: str | os.PathLike) -> Path:
        """Write all arrays and the metadata (JSON) to ``path`` atomically."""
        extra = {k: getattr(self, k) for k in self._OPTIONAL if getattr(self, k) is not None}
        with atomic_open(path) as fh:
            np.savez_compressed(
                fh, **{k: getattr(self, k) for k in self._ARRAYS}, **extra,
                joint_names=np.array(self.joint_names), status=np.array(self.status),
                meta=np.array(json.dumps(self.meta, default=str)),
            )
        return Path(path)

    @classmethod
    def from_npz(cls, path: str | os.PathLike) -> "SimulationResult":
        """Read a file written by :meth:`to_npz`.

        Raises
        ------
        ResultFileError
            The file is missing, empty, truncated, not an npz of this class (foreign), or its
            arrays disagree in shape (inconsistent); the message names the file.
        """
        path = Path(path)

        def bad(what: str) -> ResultFileError:
            return ResultFileError(f"{path}: {what}; expected a result written by "
                                   "SimulationResult.to_npz (flexjoint simulate's result.npz)")

        if not path.is_file():
            raise bad("no such file" if not path.exists() else "not a regular file")
        if path.stat().st_size == 0:
            raise bad("the file is empty")
        try:
            f = np.load(path, allow_pickle=False)
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise bad(f"unreadable or truncated ({type(exc).__name__})") from None
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise bad("not an npz archive (a single .npy array)")
        try:
            names = set(f.files)
            missing = [k for k in (*cls._ARRAYS, "joint_names", "status", "meta") if k not in names]
            if missing:
                raise bad(f"foreign npz: missing {', '.join(missing)}")
            kw = {k: np.asarray(f[k]) for k in cls._ARRAYS}
            opt = {k: np.asarray(f[k]) for k in cls._OPTIONAL if k in names}
            joint_names = tuple(str(s) for s in np.atleast_1d(f["joint_names"]))
            status, meta_text = str(f["status"]), str(f["meta"])
        except ResultFileError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            # truncated members, object arrays, corrupt data
            raise bad("a member is truncated, corrupt or not a plain numeric/text array") from None
        finally:
            f.close()
        try:
            meta = json.loads(meta_text)
        except json.JSONDecodeError:
            raise bad("the metadata is not valid JSON") from None
        res = cls(**kw, joint_names=joint_names, status=status,
                  meta=meta if isinstance(meta, dict) else {}, **opt)
        problem = res._inconsistency()
        if problem:
            raise bad(f"inconsistent arrays: {problem}")
        return res

    def _inconsistency(self) -> str:
        """'' if the arrays agree in shape, else what disagrees."""
        if self.t.ndim != 1 or self.q.ndim != 2:
            return f"t has shape {self.t.shape} and q {self.q.shape} (need (T,) and (T, n))"
        T, n = self.q.shape
        want = {"t": (T,), "dq": (T, n), "theta": (T, n), "dtheta": (T, n), "tau_cmd": (T, n),
                "tau": (T, n), "ref": (T, 5, n), "S": (T, n), "tau_v": (T, n),
                "true_jets": (T, 5, n), "xi": (T, n)}
        if self.torque_variation is not None:
            want["torque_variation"] = (T, n)
        if self.torque_variation_end is not None:
            want["torque_variation_end"] = (n,)
        for k, shape in want.items():
            if getattr(self, k).shape != shape:
                return f"{k} has shape {getattr(self, k).shape}, expected {shape}"
        e = self.estimates
        if e.ndim != 3 or e.shape[:2] != (T, n) or e.shape[2] < 5:
            return f"estimates has shape {e.shape}, expected ({T}, {n}, m+4)"
        if len(self.joint_names) != n:
            return f"{len(self.joint_names)} joint names for n = {n} joints"
        for k in self._ARRAYS:
            if getattr(self, k).dtype.kind != "f":
                return f"{k} is not a float array (dtype {getattr(self, k).dtype})"
        return ""

    def to_pandas(self):
        """One row per logged sample, labelled columns (``q[joint]``, ``tau[joint]``, …)."""
        import pandas as pd  # optional dependency

        cols: dict[str, np.ndarray] = {"t": self.t}
        for j, name in enumerate(self.joint_names):
            cols[f"q_ref[{name}]"] = self.ref[:, 0, j]
            for key in ("q", "dq", "theta", "dtheta", "tau_cmd", "tau", "S", "tau_v", "xi"):
                cols[f"{key}[{name}]"] = getattr(self, key)[:, j]
            cols[f"e[{name}]"] = self.error[:, j]
            cols[f"xi_hat[{name}]"] = self.xi_hat[:, j]
        return pd.DataFrame(cols).set_index("t")

    def plot(self, kind: str = "tracking", ax=None):
        """Figure of the run: ``"tracking"`` (positions, errors, torques, Fig. 3/4) or
        ``"estimates"`` (Λ̂0…Λ̂3 and ξ̂0 against the true values, Fig. 5/6)."""
        from . import plots

        if kind == "tracking":
            return plots.tracking_figure(self)
        if kind == "estimates":
            return plots.estimates_figure(self)
        raise ValueError(f"kind must be 'tracking' or 'estimates', got {kind!r}")


# ----------------------------------------------------------------------------------------------
# driver: validation, one run's structures, chunk signals, result


def initial_state(robot, scenario, start: str = "rest") -> np.ndarray:
    """Plant state at t = 0: ``"rest"`` (q = q_r(0), q̇ = 0, θ at static equilibrium) or
    ``"reference"`` (exactly on the reference through the flatness map, with the true
    parameters and disturbances at t = 0)."""
    if start not in ("rest", "reference"):
        raise InvalidArgument("start", f"must be 'rest' or 'reference', got {start!r}")
    n = robot.n
    s0 = scenario.sample(np.array([0.0]), robot)
    r = s0.reference_jets[:, 0]
    params = _flat.parameters_of(scenario.true_plant(robot), 0.0)
    d1 = s0.d1_jets[:, 0].copy()
    d2 = s0.d2[0]
    if start == "reference":
        jets = r
    else:
        jets = np.zeros((5, n))
        jets[0] = r[0]
        d1[1:] = 0.0
    fw = _flat.forward(robot, jets, d1, d2, params=params)
    return np.concatenate([jets[0], jets[1], fw.theta, fw.dtheta])


@dataclass(frozen=True)
class Member:
    """One closed loop of an ensemble (:func:`simulate_many`); the robot is shared.

    Parameters
    ----------
    controller : Controller
        A built-in law (CSMC, ADRC, SMC, BLSMC; compiled): a law written in Python cannot run on
        the compiled worker threads.
    scenario : flexjoint.scenarios.Scenario
        Reference, disturbances, true-parameter variation (the member's parameter errors), torque
        limit, duration and dt.
    observer : flexjoint.observers.GPIO, optional
        Default: the controller's own observer for the scenario's dt.
    x0 : (4n,), optional
        Initial plant state; default from ``start``.
    start : {"rest", "reference"}, optional
        Default: the scenario's.
    seed : int
        Seed of the measurement noise.
    duration : float, optional
        Simulated time [s]; default the scenario's.
    """

    controller: Any
    scenario: Any
    observer: Any = None
    x0: Any = None
    start: str | None = None
    seed: int = 0
    duration: float | None = None


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_int(name: str, v, low: int = 1) -> int:
    if not _is_int(v):
        raise InvalidArgument(name, f"must be an integer ≥ {low}, got {v!r} ({type(v).__name__}); "
                              "a fractional value is not rounded")
    if int(v) < low:
        raise InvalidArgument(name, f"must be an integer ≥ {low}, got {v}")
    return int(v)


def _check_nonneg(name: str, v, unit: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InvalidArgumentType(name, f"must be a number [{unit}], got {v!r}") from None
    if not math.isfinite(f) or f < 0:
        raise InvalidArgument(name, f"must be finite and ≥ 0 [{unit}], got {v!r}")
    return f


def _check_robot(robot) -> None:
    if isinstance(robot, (str, os.PathLike)):
        raise InvalidArgumentType("robot", f"got the name/path {str(robot)!r}; load the robot first: "
                                  f"flexjoint.load({str(robot)!r})")
    for attr in ("n", "kernel_model", "K", "J", "B", "links", "joint_names"):
        if not hasattr(robot, attr):
            raise InvalidArgumentType("robot", f"must be a FlexibleJointRobot (flexjoint.load(...)), "
                                      f"got {type(robot).__name__}")


def _check_controller(controller, n: int, argument: str = "controller") -> None:
    if controller is None:
        raise InvalidArgumentType(argument, "is None; give a control law, e.g. "
                                  f"flexjoint.controllers.CSMC.from_bandwidth({n})")
    if not isinstance(controller, _ctl.Controller):
        raise InvalidArgumentType(argument, f"must be a flexjoint.controllers.Controller (CSMC, ADRC, "
                                  f"SMC, BLSMC or a subclass), got {type(controller).__name__}")
    if controller.n != n:
        raise InvalidArgument(argument, f"is built for n = {controller.n} joints; the robot has n = {n}")


def _check_scenario(scenario, robot, argument: str = "scenario") -> None:
    from .scenarios import Scenario

    if not isinstance(scenario, Scenario):
        raise InvalidArgumentType(argument, "must be a flexjoint.scenarios.Scenario (e.g. "
                                  f"scenarios.paper_scenario(robot)), got {type(scenario).__name__}")
    if scenario.n != robot.n:
        raise InvalidArgument(argument, f"is for n = {scenario.n} joints; robot '{robot.name}' has "
                              f"n = {robot.n}")
    nb = robot.links.n_bodies
    if scenario.mass_scale is not None and scenario.mass_scale.shape != (nb,):
        raise InvalidArgument(argument, f"mass_scale has shape {scenario.mass_scale.shape}; robot "
                              f"'{robot.name}' has {nb} bodies")


class _Options(NamedTuple):
    """Validated options shared by every run of a call."""

    substeps: int
    log_every: int
    noise_std: float
    quantization: float
    state_bound: float
    tracking_bound: Any
    on_divergence: str
    chunk: int
    compute_xi: bool


def _options(substeps, log_every, noise_std, quantization, state_bound, tracking_bound,
             on_divergence, chunk, compute_xi, progress) -> _Options:
    substeps = _check_int("substeps", substeps)
    log_every = _check_int("log_every", log_every)
    chunk = _check_int("chunk", chunk)
    noise_std = _check_nonneg("noise_std", noise_std, "rad")
    quantization = _check_nonneg("quantization", quantization, "rad")
    try:
        sb = float(state_bound)
    except (TypeError, ValueError):
        raise InvalidArgumentType("state_bound", f"must be a number, got {state_bound!r}") from None
    if not sb > 0:  # inf allowed (no bound), NaN refused
        raise InvalidArgument("state_bound", f"must be > 0 (inf: no bound), got {state_bound!r}")
    if on_divergence not in ("stop", "raise"):
        raise InvalidArgument("on_divergence", f"must be 'stop' or 'raise', got {on_divergence!r}")
    if progress not in (None, True, False):
        raise InvalidArgumentType("progress", f"must be None, True or False, got {progress!r}")
    if compute_xi not in (True, False):
        raise InvalidArgumentType("compute_xi", f"must be True or False, got {compute_xi!r}")
    return _Options(substeps, log_every, noise_std, quantization, sb, tracking_bound, on_divergence,
                    chunk, bool(compute_xi))


def _tracking_bound(spec, scenario, robot, x0, steps: int, dt: float) -> np.ndarray:
    """Per-joint tracking bound [rad] (module docstring, "Status"); inf disables it."""
    n = robot.n
    if spec is None:
        return np.full(n, np.inf)
    if isinstance(spec, str):
        if spec != "auto":
            raise InvalidArgument("tracking_bound", f"must be 'auto', None or a positive bound [rad] "
                                  f"(scalar or ({n},)), got {spec!r}")
        idx = np.round(np.linspace(0, steps - 1, min(steps, 100_001))).astype(np.int64)
        idx = idx[np.r_[True, idx[1:] != idx[:-1]]]  # sorted: np.unique without its hash pass
        q_r = np.asarray(scenario.reference(idx * dt), float).reshape(idx.size, n)
        excursion = np.abs(q_r - q_r[0]).max(axis=0)
        e0 = np.abs(q_r[0] - x0[:n])
        return np.maximum(TRACKING_FACTOR * np.maximum(excursion, e0), TRACKING_FLOOR)
    try:
        b = np.broadcast_to(np.asarray(spec, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InvalidArgument("tracking_bound", f"must be 'auto', None or positive [rad] of shape () "
                              f"or ({n},), got {spec!r}") from None
    if np.any(np.isnan(b)) or np.any(b <= 0):
        raise InvalidArgument("tracking_bound", f"must be > 0 [rad] (inf allowed), got {spec!r}")
    return b


def _memory_limit_bytes() -> float:
    """Half the machine's physical memory (the log must fit with room to spare)."""
    try:
        return 0.5 * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8e9


class _Run:
    """One closed loop's validated inputs and its loop structures (built by :func:`_prepare`)."""

    robot: Any
    controller: Any
    scenario: Any
    observer: Any
    model: LoopModel
    state: LoopState
    log: LoopLog
    ws: LoopWorkspace
    steps: int
    x0: np.ndarray
    rng: np.random.Generator
    seed: int
    opts: _Options
    status: str = "ok"
    code: int = ST_OK
    checked: int = 0  # state components the divergence check reads (0: all; a plant without a
    # state reports only q)


def _prepare(robot, controller, scenario, observer, dt, duration, x0, start, seed, opts,
             arg="") -> _Run:
    """Validate one run's arguments and build its loop structures (no work before this passes)."""
    n = robot.n
    _check_controller(controller, n, arg + "controller")
    _check_scenario(scenario, robot, arg + "scenario")
    dt = float(scenario.dt if dt is None else dt)
    duration = float(scenario.duration if duration is None else duration)
    if not (math.isfinite(dt) and dt > 0):
        raise InvalidArgument("dt", f"must be a positive number of seconds, got {dt}")
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidArgument(arg + "duration", f"must be a positive number of seconds, got {duration}")
    if duration / dt > 1e12:
        raise InvalidArgument(arg + "duration", f"{duration} s at dt = {dt} s is {duration / dt:.3g} "
                              "periods; too many to run")
    steps = int(round(duration / dt))
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidArgument(arg + "duration", f"({duration} s) must be a positive integer multiple of "
                              f"dt ({dt} s)")
    if not _is_int(seed):
        raise InvalidArgument(arg + "seed", f"must be an integer, got {seed!r}")
    obs = observer if observer is not None else controller.make_observer(n, dt)
    if not isinstance(obs, _obs.GPIO):
        raise InvalidArgumentType(arg + "observer", f"must be a flexjoint.observers.GPIO, got "
                                  f"{type(obs).__name__}")
    if obs.n != n or abs(obs.dt - dt) > 1e-15 * dt:
        raise InvalidArgument(arg + "observer", f"is for n = {obs.n}, dt = {obs.dt}; the run has "
                              f"n = {n}, control period dt = {dt}")
    nz = obs.order
    n_log = (steps + opts.log_every - 1) // opts.log_every
    row_bytes = 8 * (1 + 4 * n + 6 * n + n * nz + 11 * n)  # log + ref, jets, ξ after the run
    if n_log * row_bytes > _memory_limit_bytes():
        raise InvalidArgument(arg + "duration", f"{duration} s logged every {opts.log_every} period(s) "
                              f"needs {n_log * row_bytes / 1e9:.1f} GB for the log, more than half this "
                              "machine's memory; raise log_every or shorten the run")
    if x0 is None:
        start = scenario.start if start is None else start
        if start not in ("rest", "reference"):
            raise InvalidArgument(arg + "start", f"must be 'rest' or 'reference', got {start!r}")
        x0 = initial_state(robot, scenario, start)
    try:
        x = np.array(x0, dtype=float)
    except (TypeError, ValueError):
        raise InvalidArgument(arg + "x0", f"must be a finite array of shape ({4 * n},) (q, q̇, θ, θ̇), "
                              f"got {x0!r}") from None
    if x.shape != (4 * n,) or not np.all(np.isfinite(x)):
        raise InvalidArgument(arg + "x0", f"must be a finite array of shape ({4 * n},) (q, q̇, θ, θ̇), "
                              f"got shape {x.shape}")
    run = _Run()
    run.robot, run.controller, run.scenario, run.observer = robot, controller, scenario, obs
    run.steps, run.x0, run.seed, run.opts = steps, x.copy(), int(seed), opts
    run.rng = np.random.default_rng(int(seed))
    run.model = _loop_model(robot, controller, scenario, obs, dt, opts,
                            _tracking_bound(opts.tracking_bound, scenario, robot, x, steps, dt))
    ctrl_state = np.array(controller.reset(n), dtype=float, ndmin=2)
    run.state = LoopState(x, np.ascontiguousarray(obs.initial_state(x[:n]), dtype=float),
                          np.ascontiguousarray(ctrl_state), np.zeros(n), np.zeros(n),
                          np.zeros(4, np.int64), np.zeros(1))
    run.log = LoopLog(np.full(n_log, np.nan), np.full((n_log, 4 * n), np.nan),
                      np.full((n_log, n), np.nan), np.full((n_log, n), np.nan),
                      np.full((n_log, n, nz), np.nan), np.full((n_log, n), np.nan),
                      np.full((n_log, n), np.nan), np.full((n_log, n), np.nan))
    run.ws = _workspace(n, robot.links.n_bodies, nz)
    return run


def _loop_model(robot, controller, scenario, obs, dt, opts, tracking_bound) -> LoopModel:
    n, nb = robot.n, robot.links.n_bodies
    K0 = np.array(robot.K, dtype=float)
    J0 = np.array(robot.J, dtype=float)
    compensate = getattr(controller, "compensation", None) == "model"
    flat_K = np.zeros((3, n))
    flat_K[0] = K0
    flat_J = np.zeros((3, n))
    flat_J[0] = J0
    flat_s = np.zeros((3, nb))
    flat_s[0] = 1.0
    # a private copy per run: ensemble members on different threads never share an array, so the
    # reference counts the compiled code updates on every kernel call do not bounce between cores
    km = type(robot.kernel_model)(*(np.array(a) if isinstance(a, np.ndarray) else a
                                    for a in robot.kernel_model))
    return LoopModel(
        km, km, K0, J0, np.array(robot.B, dtype=float), np.array(obs.Ad, dtype=float),
        np.array(obs.Bd, dtype=float), int(controller.law_code),
        np.array(controller.params, dtype=float), bool(compensate), flat_K, flat_J, flat_s,
        np.array(scenario.torque_limits, dtype=float), float(dt), int(opts.substeps),
        float(opts.state_bound), np.ascontiguousarray(tracking_bound, dtype=float),
        float(opts.quantization), int(opts.log_every))


def _grid(run: _Run, length: int, k0: int | None = None,
          like: SignalGrid | None = None) -> SignalGrid:
    """The scenario's signals for the ``length`` periods from period ``k0`` (default: the next
    one to run) (:meth:`Scenario.sample`). Chunks must be sampled in order (the noise).

    ``like``: the grid of another run of the same scenario, robot, dt and substeps over the same
    periods; its signal arrays are shared (the loop only reads them) and only the noise is drawn.
    """
    n = run.robot.n
    if k0 is None:
        k0 = int(run.state.counters[C_PERIOD])
    if like is not None:
        return like._replace(noise=_noise(run, length, n))
    sub = run.model.substeps
    dt = run.model.dt
    tk = dt * np.arange(k0, k0 + length)  # exact multiples, independent of the chunk size
    th = (dt / (2 * sub)) * np.arange(2 * sub * k0, 2 * sub * (k0 + length) + 1)
    ref = run.scenario.sample(tk, run.robot, reference=True, plant=False).reference_jets
    s = run.scenario.sample(th, run.robot, reference=False, plant=True, d1_order=0)
    c = np.ascontiguousarray
    return SignalGrid(c(np.moveaxis(ref, 0, 1), dtype=float), c(s.stiffness, dtype=float),
                      c(s.motor_inertia, dtype=float), c(s.mass_scale, dtype=float),
                      c(s.d1_jets[0], dtype=float), c(s.d2, dtype=float),
                      _noise(run, length, n))


def _noise(run: _Run, length: int, n: int) -> np.ndarray:
    """The measurement noise of the next ``length`` periods (the run's own seeded stream)."""
    if run.opts.noise_std > 0:
        return run.rng.normal(0.0, run.opts.noise_std, (length, n))
    return np.zeros((length, n))


def _empty_grid(run: _Run) -> SignalGrid:
    n, nb = run.robot.n, run.robot.links.n_bodies
    return SignalGrid(np.zeros((0, 5, n)), np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, nb)),
                      np.zeros((1, n)), np.zeros((1, n)), np.zeros((0, n)))


def _status_text(run: _Run, code: int) -> str:
    """Status string of a stopped run (the contract: "diverged at …" / "tracking lost at …")."""
    n = run.robot.n
    names = run.robot.joint_names
    k = int(run.state.counters[C_PERIOD])
    rows = int(run.state.counters[C_ROW])
    t = k * run.model.dt
    kept = f"kept the {rows} samples logged before"
    if code == ST_TRACKING:
        j = int(run.state.counters[C_JOINT])
        return (f"tracking lost at t = {t:.4f} s: joint {names[j]}, |e| = "
                f"{run.state.error_at_stop[0]:.4g} rad (bound {run.model.tracking_bound[j]:.4g} rad); "
                f"{kept}")
    if code == ST_NOMINAL_MASS:
        return (f"diverged at t = {t:.4f} s: the nominal mass matrix M0(y) is not positive definite "
                f"at the measured q; {kept}")
    x = run.state.x[:run.checked or None]
    bound = run.model.state_bound
    bad = np.where(~np.isfinite(x) | (np.abs(x) > bound))[0]
    labels = [f"{('q', 'dq', 'theta', 'dtheta')[c // n]}[{names[c % n]}]" for c in bad[:4]]
    what = "non-finite" if code == ST_NONFINITE else f"beyond |x| ≤ {bound:g}"
    return f"diverged at t = {t:.4f} s: {', '.join(labels)} {what}; {kept}"


def _finish(run: _Run, wall: float) -> SimulationResult:
    """Cut the log, add the reference and the true ξ (reverse flatness map), build the result."""
    robot, scenario, log = run.robot, run.scenario, run.log
    n = robot.n
    rows = int(run.state.counters[C_ROW])
    sl = slice(0, rows)
    t_log = log.t[sl].copy()
    X = log.x[sl]
    true_jets = np.full((rows, 5, n), np.nan)
    xi = np.full((rows, n), np.nan)
    if rows:
        smp = scenario.sample(t_log, robot, plant=False)
        ref_log = np.ascontiguousarray(np.moveaxis(smp.reference_jets, 0, 1))
        # rows with a non-finite state or torque (the last rows of a diverged run) keep NaN
        fin = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(log.tau[sl]), axis=1)
        if run.opts.compute_xi and fin.any():
            d1j = np.moveaxis(smp.d1_jets, 0, 1)
            rv = _flat.reverse(robot, X[fin], log.tau[sl][fin], d1j[fin], smp.d2[fin],
                               plant=scenario.true_plant(robot), t=t_log[fin])
            true_jets[fin], xi[fin] = rv.jets, rv.xi
    else:
        ref_log = np.zeros((0, 5, n))
    controller = run.controller
    meta = {
        "robot": robot.name, "n": n, "controller": getattr(controller, "name", type(controller).__name__),
        "compensation": getattr(controller, "compensation", None),
        "observer": {"m": int(run.observer.m), "discretization": run.observer.discretization},
        "dt": run.model.dt, "duration": run.steps * run.model.dt,
        "steps_done": int(run.state.counters[C_PERIOD]), "substeps": run.model.substeps,
        "log_every": run.model.log_every, "noise_std": run.opts.noise_std,
        "quantization": run.opts.quantization, "seed": run.seed, "wall_time_s": wall,
        "x0": run.x0.tolist(), "scenario": scenario.name or type(scenario).__name__,
        "tracking_bound": [None if not math.isfinite(b) else float(b) for b in run.model.tracking_bound],
    }
    return SimulationResult(
        t=t_log, q=X[:, :n].copy(), dq=X[:, n:2 * n].copy(), theta=X[:, 2 * n:3 * n].copy(),
        dtheta=X[:, 3 * n:].copy(), tau_cmd=log.tau_cmd[sl].copy(), tau=log.tau[sl].copy(),
        ref=ref_log, estimates=log.z[sl].copy(), S=log.S[sl].copy(), tau_v=log.tau_v[sl].copy(),
        true_jets=true_jets, xi=xi, joint_names=tuple(robot.joint_names), status=run.status,
        meta=meta, torque_variation=log.variation[sl].copy(),
        torque_variation_end=run.state.variation.copy(),
    )


def _progress_bar(progress, duration, total, label):
    if progress is None:
        progress = duration > 5.0 and sys.stderr.isatty()
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="step", unit_scale=True, leave=False)


def _advance_run(run: _Run, grid: SignalGrid) -> int:
    """Run the next chunk of one run (compiled or Python law) on its ``grid``; the status."""
    if run.model.law == _ctl.LAW_PYTHON:
        return _run_chunk_python(run.controller, run.model, run.state, run.log, grid, run.ws)
    return _k.interruptible(_run_chunk, run.model, run.state, run.log, grid, run.ws)


def simulate(robot, controller, scenario, *, observer=None, dt: float | None = None,
             duration: float | None = None, x0=None, start: str | None = None,
             substeps: int = 1, log_every: int = 1, noise_std: float = 0.0,
             quantization: float = 0.0, seed: int = 0, state_bound: float = 1e6,
             tracking_bound: Any = "auto", on_divergence: str = "stop",
             progress: bool | None = None, chunk: int = 5000,
             compute_xi: bool = True, plant: Any = None) -> SimulationResult:
    """Run the sampled closed loop of eq. (1) with a GPIO-based law (fixed step, ZOH).

    Parameters
    ----------
    robot : FlexibleJointRobot
        The *nominal* robot: the controller's model (α0, M0, Γ̂) and the plant's link geometry.
    controller : flexjoint.controllers.Controller
        A built-in law (CSMC, ADRC, SMC, BLSMC; compiled) or a law written in Python
        (``law_code = LAW_PYTHON``; same loop, called from Python each period).
    scenario : flexjoint.scenarios.Scenario
        Reference, disturbances, parameter variation, torque limit, duration, dt, start.
    observer : flexjoint.observers.GPIO, optional
        Default: the controller's own observer.
    dt : float, optional
        Control (sampling) period [s]; default the scenario's (1e-4).
    duration : float, optional
        Simulated time [s]; default the scenario's; an integer multiple of dt.
    x0 : (4n,), optional
        Initial plant state; default from ``start``.
    start : {"rest", "reference"}, optional
        Initial state when ``x0`` is not given (default: the scenario's).
    substeps : int
        RK4 steps per control period (an integer ≥ 1).
    log_every : int
        Log every k-th period (an integer ≥ 1; memory ~ (22n + n(m+4)) floats per row).
    noise_std, quantization : float
        Measurement noise standard deviation [rad] (seeded) and quantization step [rad], ≥ 0.
    seed : int
        Seed of the measurement noise.
    state_bound : float
        A run stops ("diverged") when any state component exceeds this magnitude.
    tracking_bound : "auto", float, (n,) array or None
        A run stops ("tracking lost") when ``|q_r,j − q_j|`` exceeds it [rad]; ``"auto"``: from
        the reference (module docstring, "Status"); None: never.
    on_divergence : {"stop", "raise"}
        Stop and return what was computed (status names time and signal), or raise
        :class:`SimulationDiverged`.
    progress : bool, optional
        Progress bar (default: on for runs longer than 5 s when stderr is a terminal).
    chunk : int
        Periods per compiled call (signals are sampled per chunk; results do not depend on it).
    compute_xi : bool
        Compute the true ξ and jets after the run (reverse flatness map).
    plant : flexjoint.plant.Plant, optional
        The arm the controller drives, when it is not flexjoint's own compiled plant: any object
        with ``n``, ``dt``, ``t``, ``state``, ``reset(x0, t0)`` and ``step(tau)`` (a
        :class:`~flexjoint.mujoco.MuJoCoPlant`, a user's simulator, a hardware bridge). The
        loop resets it to the initial state, then each period runs the same compiled controller
        steps on what it reports (its full state where it has one, else ``q``; the log's other
        state columns are then NaN) and steps it under the applied torque. Its ``dt`` must be
        the run's; ``substeps`` stays 1 (sub-stepping is the plant's own); a built-in law only.
        The scenario still gives the reference and the torque limit; its disturbances and
        parameter variation reach the plant only if the plant applies them itself.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidArgument, InvalidArgumentType
        Before any work, for any invalid argument (the message names it).
    """
    t_wall = time.perf_counter()
    _check_robot(robot)
    opts = _options(substeps, log_every, noise_std, quantization, state_bound, tracking_bound,
                    on_divergence, chunk, compute_xi, progress)
    run = _prepare(robot, controller, scenario, observer, dt, duration, x0, start, seed, opts)
    if plant is not None:
        _check_plant(plant, run)
        _reset_plant(run, plant)
    bar = _progress_bar(progress, run.steps * run.model.dt, run.steps, f"simulate {robot.name}")
    # A compiled law runs with the GIL released, so the next chunk's signals are sampled on a
    # helper thread meanwhile (in chunk order: the same numbers, noise included).
    pool = (ThreadPoolExecutor(1) if run.model.law != _ctl.LAW_PYTHON and run.steps > opts.chunk
            and plant is None else None)
    try:
        upcoming = None
        while run.state.counters[C_PERIOD] < run.steps:
            k0 = int(run.state.counters[C_PERIOD])
            length = min(opts.chunk, run.steps - k0)
            # this chunk's grid before the next one's: the noise is drawn in chunk order
            grid = _grid(run, length) if upcoming is None else upcoming.result()
            k1 = k0 + length
            upcoming = (pool.submit(_grid, run, min(opts.chunk, run.steps - k1), k1)
                        if pool is not None and k1 < run.steps else None)
            code = _advance_run(run, grid) if plant is None else _run_external(run, plant, grid)
            if bar is not None:
                bar.update(int(run.state.counters[C_PERIOD]) - k0)
            if code != ST_OK:
                run.code, run.status = code, _status_text(run, code)
                break
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
    res = _finish(run, time.perf_counter() - t_wall)
    if plant is not None:
        res.meta["plant"] = type(plant).__name__
    if not res.ok and opts.on_divergence == "raise":
        raise SimulationDiverged(res.status)
    return res


def simulate_many(robot, members, *, substeps: int = 1, log_every: int = 1,
                  noise_std: float = 0.0, quantization: float = 0.0, state_bound: float = 1e6,
                  tracking_bound: Any = "auto", on_divergence: str = "stop",
                  progress: bool | None = None, chunk: int = 20000,
                  compute_xi: bool = True) -> list[SimulationResult]:
    """Run N independent closed loops on one robot in one compiled call per chunk, on all cores.

    Each member (:class:`Member`: controller, scenario, observer, x0, start, seed, duration) is
    the loop :func:`simulate` would run with the same arguments; the members advance chunk by
    chunk, each chunk of all members in one compiled call whose iterations (members) numba spreads
    over the cores (``prange``), each member with its own state, log and workspace. Every member's
    numbers equal those of its single :func:`simulate` run (same loop code, same signals).

    Parameters
    ----------
    robot : FlexibleJointRobot
        Shared by all members (their parameter errors come from their scenarios).
    members : sequence of Member
        At least one; built-in laws only.
    substeps, log_every, noise_std, quantization, state_bound, tracking_bound, on_divergence,
    progress, chunk, compute_xi
        As for :func:`simulate`, shared by all members. ``on_divergence="raise"`` raises after
        all members ran if any stopped early.

    Returns
    -------
    list of SimulationResult
        One per member, in order; ``meta["wall_time_s"]`` is the ensemble's wall time.
    """
    t_wall = time.perf_counter()
    _check_robot(robot)
    if isinstance(members, Member) or not hasattr(members, "__iter__"):
        raise InvalidArgumentType("members", "must be a sequence of simulate.Member, got "
                                  f"{type(members).__name__}")
    members = list(members)
    if not members:
        raise InvalidArgument("members", "is empty; give at least one simulate.Member")
    opts = _options(substeps, log_every, noise_std, quantization, state_bound, tracking_bound,
                    on_divergence, chunk, compute_xi, progress)
    runs = []
    for b, m in enumerate(members):
        arg = f"members[{b}]."
        if not isinstance(m, Member):
            raise InvalidArgumentType(f"members[{b}]", f"must be a simulate.Member, got {type(m).__name__}")
        if m.controller is not None and getattr(m.controller, "law_code", None) == _ctl.LAW_PYTHON:
            raise InvalidArgument(arg + "controller", f"{type(m.controller).__name__} is a law written "
                                  "in Python; ensembles run compiled laws only (use simulate for it)")
        runs.append(_prepare(robot, m.controller, m.scenario, m.observer, None, m.duration, m.x0,
                             m.start, m.seed, opts, arg))
    total = sum(r.steps for r in runs)
    bar = _progress_bar(progress, max(r.steps * r.model.dt for r in runs), total,
                        f"simulate_many {robot.name} ×{len(runs)}")
    models, states, logs, workspaces = (_TypedList([getattr(r, a) for r in runs])
                                        for a in ("model", "state", "log", "ws"))
    statuses = np.zeros(len(runs), np.int64)

    def sample(starts: dict[int, int]) -> dict[int, SignalGrid]:
        """Each listed member's grid for the chunk from its period ``starts[b]``; members of one
        scenario at the same periods share its signal arrays (a Monte-Carlo over seeds or
        controllers samples the scenario once per chunk)."""
        grids, first = {}, {}
        for b, k in starts.items():
            r = runs[b]
            if k >= r.steps:
                continue
            length = min(opts.chunk, r.steps - k)
            key = (id(r.scenario), k, length, r.model.dt, r.model.substeps)
            grids[b] = _grid(r, length, k, like=first.get(key))
            first.setdefault(key, grids[b])
        return grids

    # The members' next chunk is sampled on a helper thread while this one runs on the cores
    # (GIL released), for every member still running; one that stops leaves its grid unused.
    pool = ThreadPoolExecutor(1)
    try:
        upcoming = None
        while True:
            active = [b for b, r in enumerate(runs)
                      if statuses[b] == ST_OK and r.state.counters[C_PERIOD] < r.steps]
            if not active:
                break
            starts = {b: int(runs[b].state.counters[C_PERIOD]) for b in active}
            before = sum(int(r.state.counters[C_PERIOD]) for r in runs)
            current = sample(starts) if upcoming is None else upcoming.result()
            grids = _TypedList([current[b] if b in starts else _empty_grid(r)
                                for b, r in enumerate(runs)])
            upcoming = pool.submit(sample, {b: k + grids[b].reference.shape[0]
                                            for b, k in starts.items()})
            _k.interruptible(_run_chunks_parallel, models, states, logs, grids, workspaces,
                             statuses)
            if bar is not None:
                bar.update(sum(int(r.state.counters[C_PERIOD]) for r in runs) - before)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t_wall
    results = []
    for b, r in enumerate(runs):
        if statuses[b] != ST_OK:
            r.code, r.status = int(statuses[b]), _status_text(r, int(statuses[b]))
        results.append(_finish(r, wall))
    if opts.on_divergence == "raise" and any(not res.ok for res in results):
        bad = next(b for b, res in enumerate(results) if not res.ok)
        raise SimulationDiverged(f"members[{bad}]: {results[bad].status}")
    return results
