r"""The closed loop's one body: a control period in phases, compiled, and the chunk runners.

One loop
    The period (steps 1–6 of :mod:`flexjoint.simulate`) is one compiled (numba) function,
    :func:`_run_periods`, over the named structures of :mod:`flexjoint.simulate.structures`, with
    a phase mask: ``PH_BEGIN`` (steps 1–2: measure, tracking check, ``M_0(y) = L Lᵀ``, Γ̂),
    ``PH_COMMAND`` (the built-in law's command), ``PH_APPLY`` (saturation, torque variation,
    ``u``, log), ``PH_UPDATE`` (the built-in law's state), ``PH_OBSERVE`` (step 5, the GPIO),
    ``PH_PLANT`` (step 6, the plant's RK4 advance, :func:`_plant_rk4`) and ``PH_END`` (the
    period counter and the divergence check). A built-in law (a ``law_code``) runs all phases
    over a whole chunk (:func:`_run_chunk`; :func:`_run_chunks_parallel` for an ensemble); a law
    written in Python (``law_code = LAW_PYTHON``) runs the *same function* one period and phase
    at a time (:func:`_run_chunk_python`) with ``Controller.compute``/``update`` between the
    phases. There is one loop body, so the paths cannot drift apart; a Python law pays one
    dispatch per phase and period, which is the price of calling Python at all. The plant's
    advance is its own phase and its own (inlined) function, so a plant outside the compiled
    code (:class:`flexjoint.plant.Plant`) can take its place between ``PH_OBSERVE`` and
    ``PH_END`` the way a Python law does between the other phases.

    The body is compiled twice from its one source: :func:`_run_periods`, the full body, and
    :data:`_run_periods_plain`, the same function with the calls only some runs make (the long
    chains' O(n) α0 products, the model compensation Γ̂) replaced by stand-ins, so that most runs'
    first compile does without those calls' kernels. :func:`body_for` picks the one a run takes;
    compiled callers (ensembles, the period-at-a-time stepping) call the full body.

    α0 comes from the period's Cholesky factor, with the arithmetic of the kernels' routines
    (:mod:`flexjoint._kernels.linalg`; the factor and ``α_0⁻¹ v = diag(J_0/K_0) L (Lᵀ v)`` are
    written out in the period, see "Cost", and a test holds them to those routines bit for bit):
    ``α_0⁻¹ v`` needs no solve and ``u = α_0(τ − Γ̂)`` one.

Cost
    The period costs its arithmetic (CRBA, Cholesky, the law, the GPIO, four ABAs) and nothing
    else. Nothing allocates per period (every buffer lives in the workspace; the kernels write
    into given arrays). Compiled code increfs and decrefs (atomically) every array it binds:
    each array of a structure passed to a function, each slice or row view, each argument of a
    called function whose body numba cannot prune (loops with early exits, a call inside). So
    :func:`_run_periods` takes every array out of the structures once per call, addresses rows
    of the grid and of the RK4 table by index (or copies one small row into the workspace, e.g.
    the period's reference jets), inlines the small steps and the plant's RK4 (``inline=
    "always"``), and inlines the small leaf kernels too (Cholesky, the law, the GPIO, the closed
    forms: their twins of :func:`flexjoint._kernels.inlined`; elsewhere they stay calls). A
    chain's ABA and CRBA, two thirds of the body's code when they were inlined, are calls of
    the C functions of :mod:`flexjoint._kernels.calls` instead: two integers (a table of the
    arrays, filled on entry into the workspace's ``calls``) and no reference count. An inlined body's
    parameters are still new variables, and numba's reference-count pruning removes their
    increfs and decrefs for most bodies but not all: it kept them for the measurement step's
    eight arrays, the dense α0⁻¹ product's five and the Cholesky factor (whose body held a call),
    28 atomic operations a period that took a third of the printed plant's period (counted with
    gdb on the running loop). Those three are written in the period itself; no ``NRT_incref``
    or ``NRT_decref`` is left in it.
    Calling the leaf kernels took the two-link's period from ≈ 7.7 µs to ≈ 2.1 µs of CPU time
    (paper scenario, CSMC, GPIO m = 5); inlining them took the printed plant's from 2.3 µs to
    0.7 µs: the calls' reference counts (a kernel model and an ABA workspace are 24 arrays, four
    ABAs a period) cost more than the printed plant's arithmetic; the last 28 reference counts
    took it to 0.35–0.40 µs, of which the 13 sines and cosines are a third. No ``fastmath``:
    results stay bit-identical to the plain evaluation order.

Legend of the short names: x plant state (q, q̇, θ, θ̇) (4n,); z GPIO state (n, N); ctrl law state;
y measured q; i period index within the chunk; g index on the RK4 half-step grid; K, J, S, d1, d2
the grid's true stiffness, motor inertia, mass scale and disturbances.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .. import _kernels as _k
from .. import _warmup
from .. import controllers as _ctl
from .._kernels import calls as _calls
from .. import flatness as _flat
from .. import observers as _obs
from ..errors import InvalidArgument
from .structures import (C_JOINT, C_PERIOD, C_ROW, C_STATUS, ST_BOUND, ST_NOMINAL_MASS,
                         ST_NONFINITE, ST_OK, ST_TRACKING)

__all__ = ["PH_BEGIN", "PH_COMMAND", "PH_APPLY", "PH_UPDATE", "PH_OBSERVE", "PH_PLANT", "PH_END",
           "PH_ADVANCE", "PH_CONTROL", "PH_ALL"]

#: Phases of :func:`_run_periods` (bit mask): steps 1–2, the built-in law's command (3), steps
#: 3–4 after the command, the built-in law's state update, the GPIO sample (5), the plant's RK4
#: advance (6), the period's end (counter, divergence check).
PH_BEGIN, PH_COMMAND, PH_APPLY, PH_UPDATE, PH_OBSERVE, PH_PLANT, PH_END = 1, 2, 4, 8, 16, 32, 64
#: Steps 5–6 and the period's end: what follows the law.
PH_ADVANCE = PH_OBSERVE | PH_PLANT | PH_END
#: Every step of the controller (1–5): what a plant outside the loop is driven by
#: (:mod:`flexjoint.simulate.external`).
PH_CONTROL = PH_BEGIN | PH_COMMAND | PH_APPLY | PH_UPDATE | PH_OBSERVE
PH_ALL = PH_CONTROL | PH_PLANT | PH_END

# the leaf kernels the period calls, inlined (module docstring, "Cost"); a chain's ABA and CRBA
# are calls by name instead (flexjoint._kernels.calls: compiled once, no reference counts)
_closed_fd = _k.closed_fd  # inline="always" itself
_closed_mass = _k.crba_closed_into  # inline="always" itself
_cholesky_sequential = _k.cholesky_sequential_into  # inline="always" itself
_cho_solve = _k.inlined(_k.cho_solve_into)
_law_virtual_input = _k.inlined(_ctl.law_virtual_input)
_law_state_update = _k.inlined(_ctl.law_state_update)
_gpio_step = _k.inlined(_obs.gpio_step)
# the calls only the full body makes (long chains' O(n) α0 products, the model compensation):
# module names, so that the plain body (:data:`_run_periods_plain`) can be compiled without them
_alpha0_inv_mul_rec = _k.alpha0_inv_mul_recursive
_alpha0_mul_rec = _k.alpha0_mul_recursive


@njit(cache=True, error_model="numpy", inline="always")
def _alpha0_mul(L, K0, J0, x, out):
    """:func:`flexjoint._kernels.alpha0_mul_into` with its Cholesky solve inlined (the same
    arithmetic in the same order)."""
    for i in range(x.shape[0]):
        out[i] = K0[i] / J0[i] * x[i]
    _cho_solve(L, out, out)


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


@njit(cache=True, error_model="numpy", inline="always")
def _log_period(log, row, t, law, params, y, ref_now, x, z, ctrl, tau_cmd, tau, u):
    """Write log row ``row`` (but its torque variation): time, state, torques, GPIO state,
    sliding variable, τ_v (inlined: a call would bind its thirteen arrays)."""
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
    a non-finite one first). Inlined into the loop (a call would bind its arrays)."""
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


@njit(cache=True, error_model="numpy", inline="always")
def _plant_rk4(plant, B, K, J, S, d1, d2, i, substeps, h, tau, with_gravity, x, st, q, v_st, s,
               spring, link_torque, qdd, aba_table):
    """Step 6: the true plant (eq. 1) over period ``i`` of the chunk under the held torque
    ``tau`` [N·m], ``substeps`` classical RK4 steps of ``h = dt/substeps`` [s], ``x`` in place.

    The true K(t), J(t), mass scales, d1, d2 are read from the grid at the stage times (its
    half-step points ``g``). The stage table ``st``: rows 0–3 k1…k4, row 4 the stage state, row 5
    the substep's start. Inlined into the loop (no call, no array bound twice); the one piece a
    plant outside the compiled code would replace (:class:`flexjoint.plant.Plant`'s ``step``).

    A closed-form two-link's stage is evaluated on scalars (:func:`flexjoint._kernels.closed_fd`
    on the stage's q, q̇ and spring torques, without the ABA's scratch arrays): the operations of
    :func:`flexjoint._kernels.aba_into`'s closed-form branch in the same order, so the same
    numbers, without a store and a reload through memory for each value (the printed plant's
    stage cost twice its arithmetic).
    """
    n, nb, nx = q.shape[0], s.shape[0], x.shape[0]
    closed = plant.kind != _k.CHAIN  # a closed-form two-link (n = 2, two bodies)
    m1, m2, l1, l2, grav_acc = plant.cf[0], plant.cf[1], plant.cf[2], plant.cf[3], plant.cf[4]
    for sub in range(substeps):
        g0 = 2 * (substeps * i + sub)  # grid index of the substep's start (mid, end)
        for a in range(nx):
            st[5, a] = x[a]
        for c in range(4):  # stage c + 1 evaluates ẋ at row src into row c
            src = 5 if c == 0 else 4
            g = g0 + (0 if c == 0 else (2 if c == 3 else 1))
            if closed:  # eq. (1) on scalars (aba_into's closed-form branch, the same order)
                q0, q1, v0, v1 = st[src, 0], st[src, 1], st[src, 2], st[src, 3]
                sp0 = K[g, 0] * (st[src, 4] - q0)
                sp1 = K[g, 1] * (st[src, 5] - q1)
                a0, a1 = _closed_fd(plant.kind, m1 * S[g, 0], m2 * S[g, 1], l1, l2, grav_acc, q0,
                                    q1, v0, v1, sp0 + d1[g, 0], sp1 + d1[g, 1], with_gravity)
                st[c, 0] = v0
                st[c, 1] = v1
                st[c, 2] = a0
                st[c, 3] = a1
                st[c, 4] = st[src, 6]
                st[c, 5] = st[src, 7]
                st[c, 6] = (tau[0] + d2[g, 0] - B[0] * st[src, 6] - sp0) / J[g, 0]
                st[c, 7] = (tau[1] + d2[g, 1] - B[1] * st[src, 7] - sp1) / J[g, 1]
            else:
                for j in range(n):  # eq. (1) with the true K(t), J(t), scales, d1, d2
                    q[j] = st[src, j]
                    v_st[j] = st[src, n + j]
                    spring[j] = K[g, j] * (st[src, 2 * n + j] - st[src, j])
                    link_torque[j] = spring[j] + d1[g, j]
                for b in range(nb):
                    s[b] = S[g, b]
                # the chain's ABA on (plant, q, v_st, link_torque, s, qdd) of the table
                _calls.call_chain_aba(aba_table, np.intp(with_gravity))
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


@njit(cache=True, error_model="numpy", nogil=True)
def _run_periods(model, state, log, grid, ws, i0, i1, phases):
    """Periods ``i0 … i1 − 1`` of the chunk, the phases in ``phases`` (``PH_*``); the status.

    The one loop body: the compiled chunk is ``phases = PH_ALL`` over the whole chunk; a law
    written in Python runs one period at a time as ``PH_BEGIN``, its ``compute``, ``PH_APPLY``,
    its ``update``, ``PH_ADVANCE``. Every array is taken out of the structures once per call,
    here, and the period reads and writes them by index (module docstring); the small steps and
    the plant's RK4 are inlined rather than called, because a call that binds the kernel model
    and the ABA workspace (22 arrays) costs ≈ 0.5 µs of reference counting, more than an ABA of
    the two-link. For the same reason the unpacking of the structures stays in this function.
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
    flat_in, flat_out, zero_d1, zero_d2 = ws.flat_in, ws.flat_out, ws.zero_d1, ws.zero_d2
    flat_K, flat_J, flat_s = model.flat_K, model.flat_J, model.flat_s
    log_variation, log_rows = log.variation, log.t.shape[0]
    n, nz = y.shape[0], z.shape[1]
    h = dt / substeps  # RK4 step
    with_gravity = _k.plain(True)
    # a chain's ABA (the plant's stages) and CRBA (M_0(y)) are calls of flexjoint._kernels.calls
    # on tables of the arrays they use (the workspace's, so they outlive the calls), filled here
    tables, chain_nominal = ws.calls, nominal.kind == _k.CHAIN
    if plant.kind == _k.CHAIN:
        _calls.table_into(tables[0], plant, q, v_st, link_torque, s, qdd, aba_ws)
    if chain_nominal:
        _calls.table_into(tables[1], nominal, y, y, y, ones, chol, aba_ws)
    aba_table, crba_table = tables[0].ctypes.data, tables[1].ctypes.data
    # the O(n) α_0 products (long chains) are two calls (_kernels.linalg), not code written in
    # this loop body: the body the dense path runs stays as small as it was
    recursive, zero_v = model.recursive_alpha0, zero_d2  # zero_d2: zeros nothing writes
    status = ST_OK
    for i in range(i0, i1):
        if phases & PH_BEGIN:  # 1–2: measure, tracking check, M_0(y) = L Lᵀ, Γ̂
            # step 1 (written here, not as an inlined helper: numba kept the reference counts
            # of such a helper's eight arrays, 16 atomic operations a period): the period's
            # reference row into ref_now, the tracking check, the measurement y
            for d in range(5):
                for j in range(n):
                    ref_now[d, j] = reference[i, d, j]
            for j in range(n):
                e = abs(ref_now[0, j] - x[j])
                if status == ST_OK and e > tracking_bound[j]:  # the first joint beyond its bound
                    counters[C_STATUS] = ST_TRACKING
                    counters[C_JOINT] = j
                    error_at_stop[0] = e
                    status = ST_TRACKING
                yj = x[j] + noise[i, j]
                if quantization > 0.0:
                    yj = quantization * np.round(yj / quantization)
                y[j] = yj
            if status != ST_OK:
                break
            if not recursive:  # M_0(y) = L Lᵀ: the CRBA, then the factor
                if chain_nominal:
                    _calls.call_chain_crba(crba_table, np.intp(0))
                else:
                    _closed_mass(nominal, y, ones, chol)
                if n >= _k.CHOLESKY_REASSOC_MIN:  # a call (its reassociated sums): large n only
                    factored = _k.cholesky_reassociated_into(chol)
                else:  # inlined, no call in the period (a call kept chol's reference count)
                    factored = _cholesky_sequential(chol)
                if not factored:
                    counters[C_STATUS] = ST_NOMINAL_MASS
                    status = ST_NOMINAL_MASS
                    break
            if model.compensate:
                _gamma_hat(nominal, y, z, flat_in, flat_out, zero_d1, zero_d2, flat_K, flat_J, B,
                           flat_s, gamma)
            else:
                for j in range(n):
                    gamma[j] = 0.0
        if phases & PH_COMMAND:  # 3: the law's v; τ_cmd = α_0⁻¹ v + Γ̂
            _law_virtual_input(law, params, y, ref_now, z, ctrl, v)
            if recursive:  # α_0⁻¹ v = (J_0/K_0) ∘ (M_0 v): an RNEA at zero velocity, no gravity
                _alpha0_inv_mul_rec(nominal, y, zero_v, ones, not with_gravity, aba_ws, K0, J0, v, tmp)
            else:  # α_0⁻¹ v = (J_0/K_0) ∘ (L (Lᵀ v)): _kernels.alpha0_inv_mul_into written out
                # (inlined as a helper, it kept its five arrays' reference counts)
                for a in range(n):  # Lᵀ v
                    acc = 0.0
                    for c in range(a, n):
                        acc += chol[c, a] * v[c]
                    tmp[a] = acc
                for a in range(n - 1, -1, -1):  # L (Lᵀ v), backwards in place
                    acc = 0.0
                    for c in range(a + 1):
                        acc += chol[a, c] * tmp[c]
                    tmp[a] = J0[a] / K0[a] * acc
            for j in range(n):
                tau_cmd[j] = tmp[j] + gamma[j]
        if phases & PH_APPLY:  # 3–4: saturation, variation, u = α_0(τ − Γ̂), log
            k = counters[C_PERIOD]
            # (the row bound: a caller of the phases that skips PH_END keeps k, and would log
            # every period; the compiled code has no bounds checks)
            row = counters[C_ROW]
            logged = k % log_every == 0 and row < log_rows
            for j in range(n):
                if logged:  # V(t_k) = Σ_{i<k}: before this period's jump
                    log_variation[row, j] = variation[j]
                t = tau_cmd[j]
                if t == t:  # a NaN command stays NaN (min/max would turn it into −τ_max): the
                    t = min(tau_limit[j], max(-tau_limit[j], t))  # plant state then diverges
                tau[j] = t
                if k != 0:
                    variation[j] += abs(t - tau_prev[j])
                tau_prev[j] = t
                tmp[j] = t - gamma[j]
            if recursive:  # α_0 x = M_0⁻¹ (K_0/J_0 ∘ x): an ABA at zero velocity, no gravity
                if not _alpha0_mul_rec(nominal, y, zero_v, ones, not with_gravity, aba_ws, K0, J0, tmp,
                                       u):
                    counters[C_STATUS] = ST_NOMINAL_MASS
                    status = ST_NOMINAL_MASS
                    break
            else:
                _alpha0_mul(chol, K0, J0, tmp, u)
            if logged:  # not t0 + i dt: the same times whatever the chunking
                _log_period(log, row, k * dt, law, params, y, ref_now, x, z, ctrl, tau_cmd, tau,
                            u)
                counters[C_ROW] = row + 1
        if phases & PH_UPDATE:
            _law_state_update(law, params, dt, y, ref_now, z, u, tau_cmd, tau, ctrl)
        if phases & PH_OBSERVE:  # 5: GPIO sample
            _gpio_step(Ad, Bd, z, u, y, z_next)
            for j in range(n):
                for a in range(nz):
                    z[j, a] = z_next[j, a]
        if phases & PH_PLANT:  # 6: the plant over the period with the held τ
            _plant_rk4(plant, B, K, J, S, d1, d2, i, substeps, h, tau, with_gravity, x, st, q,
                       v_st, s, spring, link_torque, qdd, aba_table)
        if phases & PH_END:
            counters[C_PERIOD] += 1
            status = _state_status(x, state_bound, counters)
            if status != ST_OK:
                break
    return status


@njit(cache=True, error_model="numpy", inline="always")
def _absent_product(km0, y, zero, s, grav, ws, K0, J0, x, out):
    """Stands in for an O(n) α0 product in the plain body (never reached: see
    :func:`body_for`); ``False``, as a failed product would."""
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _absent_gamma_hat(nominal, y, z, flat_in, flat_out, zero_d1, zero_d2, flat_K, flat_J, B,
                      flat_s, gamma):
    """Stands in for :func:`_gamma_hat` in the plain body (never reached: see :func:`body_for`)."""
    for j in range(gamma.shape[0]):
        gamma[j] = np.nan


def _variant(dispatcher, suffix: str, **names):
    """``dispatcher``'s Python function compiled again with some of its module's names replaced
    (``names``) and ``suffix`` added to its name (its own entries in numba's on-disk cache;
    ``dispatcher`` is a ``cache=True`` function)."""
    import types

    fn = dispatcher.py_func
    glb = dict(fn.__globals__)
    glb.update(names)
    twin = types.FunctionType(fn.__code__, glb, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + suffix
    twin.__module__, twin.__doc__ = fn.__module__, fn.__doc__
    options = {k: v for k, v in dispatcher.targetoptions.items() if k != "nopython"}
    return njit(**options, cache=True)(twin)  # the cache is not among a dispatcher's options


#: :func:`_run_periods` without the calls only some runs make (the O(n) α0 products of chains
#: from :data:`flexjoint._kernels.RECURSIVE_ALPHA0_MIN` joints, the model compensation Γ̂): the
#: same source and, for every run it serves, the same arithmetic, but a first compile without
#: those calls' kernels (an ABA and an RNEA of their own, the one-sample flatness map). Runs
#: that use either take the full body (:func:`body_for`).
_run_periods_plain = _variant(_run_periods, "_plain", _alpha0_inv_mul_rec=_absent_product,
                              _alpha0_mul_rec=_absent_product, _gamma_hat=_absent_gamma_hat)


def body_for(model):
    """The compiled loop body a run with this :class:`~flexjoint.simulate.structures.LoopModel`
    takes: :data:`_run_periods_plain` unless the run uses the O(n) α0 products or the model
    compensation (then :func:`_run_periods`)."""
    return _run_periods if (model.recursive_alpha0 or model.compensate) else _run_periods_plain


def loop_calls(model) -> tuple[str, ...]:
    """The C functions (:data:`flexjoint._kernels.calls.FUNCTIONS`) a run with this model calls:
    a chain's ABA and CRBA (and, with the O(n) α0 products, its RNEA); none for a closed form."""
    uses = ("loop", "alpha0-recursive") if model.recursive_alpha0 else ("loop",)
    return _calls.needed((model.plant.kind, model.nominal.kind), *uses)


def compile_body(model, state, log, grid, ws) -> None:
    """Compile (or load) the loop body a run with this model takes (:func:`body_for`), by a call
    over no period: nothing runs, no C function is called."""
    _k.interruptible(body_for(model), model, state, log, grid, ws, np.int64(0), np.int64(0), np.int64(PH_ALL))


def _run_chunk(model, state, log, grid, ws):
    """All periods of one chunk with a built-in law; returns the status (``ST_*``).

    A Python function, not a compiled wrapper: a compiled caller links the loop body's machine
    code into its own and LLVM optimizes it all again (≈ 4 s of every first compile). The
    ``np.int64`` bounds and phases are the types the Python-law path passes too (a literal would
    be typed ``Literal[int]``: a second copy of the loop). A process's first run calls the body
    over no period first, which compiles it (or loads it), and then resolves the C functions it
    calls (:func:`loop_calls`: a chain's ABA and CRBA; :func:`flexjoint._warmup.resolve_calls`),
    so that a first run compiles the body while a compile helper compiles some of those."""
    body = body_for(model)
    needs = loop_calls(model)
    if needs and not _calls.resolved(*needs):  # the body's compile before the calls'
        compile_body(model, state, log, grid, ws)
        _warmup.resolve_calls(*needs)
    return _k.interruptible(body, model, state, log, grid, ws, np.int64(0),
                            np.int64(grid.reference.shape[0]), np.int64(PH_ALL))


@njit(cache=True, parallel=True, nogil=True)
def _run_chunks_parallel(models, states, logs, grids, workspaces, statuses):
    """:func:`_run_chunk` of every member at once, members spread over the cores (``shape[0]``
    is an ``int64`` already)."""
    for i in prange(len(models)):
        b = np.int64(i)
        if statuses[b] == ST_OK and grids[b].reference.shape[0] > 0:
            statuses[b] = _run_periods(models[b], states[b], logs[b], grids[b], workspaces[b],
                                       np.int64(0), grids[b].reference.shape[0], np.int64(PH_ALL))


def _run_chunk_python(controller, model, state, log, grid, ws):
    """The same periods for a law written in Python (``Controller.compute``/``update``)."""
    gamma_kw = getattr(controller, "compensation", None) == "model"
    n = ws.y.shape[0]
    name = type(controller).__name__
    body = body_for(model)
    _warmup.resolve_calls(*loop_calls(model))
    for i in range(grid.reference.shape[0]):
        status = _k.interruptible(body, model, state, log, grid, ws, i, i + 1, PH_BEGIN)
        if status != ST_OK:
            return status
        t = float(state.counters[C_PERIOD]) * model.dt
        alpha0 = np.empty((n, n))  # a new one each period: the law may keep it
        _k.alpha0_matrix_into(ws.chol, model.K0, model.J0, alpha0)
        ref = grid.reference[i]
        kw = {"gamma_hat": ws.gamma.copy()} if gamma_kw else {}
        tau_cmd = np.asarray(controller.compute(t, ws.y.copy(), ref, state.z.copy(), alpha0,
                                                state.ctrl.copy(), **kw), dtype=float)
        if tau_cmd.shape != ws.tau_cmd.shape:
            raise InvalidArgument("controller", f"{name}.compute returned shape {tau_cmd.shape}; "
                                  f"it must return the torque command ({n},)")
        ws.tau_cmd[:] = tau_cmd
        _k.interruptible(body, model, state, log, grid, ws, i, i + 1, PH_APPLY)
        new_state = controller.update(t, ws.y.copy(), ref, state.z.copy(), alpha0, ws.tau_cmd.copy(),
                                      ws.tau.copy(), state.ctrl.copy(), model.dt, **kw)
        if new_state is not None:
            new_state = np.asarray(new_state, dtype=float)
            if new_state.shape != state.ctrl.shape:
                raise InvalidArgument("controller", f"{name}.update returned shape "
                                      f"{new_state.shape}; the state from reset() has "
                                      f"{state.ctrl.shape}")
            state.ctrl[...] = new_state  # Controller.update returns the new state
        status = _k.interruptible(body, model, state, log, grid, ws, i, i + 1, PH_ADVANCE)
        if status != ST_OK:
            return status
    return ST_OK
