"""Fixed-step sampled closed loop: plant (RK4) + GPIO + control law, zero-order hold.

One control period ``dt`` (default 0.1 ms, the paper's sampling period) is, in order:

1. measure ``y = q(t_k)`` (+ optional noise, quantization);
2. the law computes ``τ_cmd = α0(y)⁻¹ (τ_eq + τ_v)`` from the observer's estimates (eq. 13/22),
   ``τ = sat(τ_cmd)`` is applied and held (ZOH) over ``[t_k, t_k + dt)``;
3. the CSMC's ``S`` (eq. 12) is computed with the applied τ and ``τ_v`` is integrated;
4. the GPIO (eq. 6) advances with ``u = α0(y) τ`` and ``y`` held over the period (its exact ZOH
   or forward-Euler discretization);
5. the true plant (eq. 1, time-varying K(t), J(t), mass scales, d1(t), d2(t) evaluated at the RK4
   stage times) advances by RK4 with ``substeps`` steps.

The whole loop runs compiled (numba) in chunks; between chunks the scenario's signals are
evaluated vectorized on the chunk's time grid, a progress bar advances and divergence is checked.
The true lumped disturbance ξ and the true Λ1…Λ3 need no feedback and are computed after the run
from the logged states by the exact reverse flatness map (:func:`flexjoint.flatness.reverse`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from . import _kernels as _k
from ._io import atomic_open
from . import controllers as _ctl
from . import observers as _obs

__all__ = ["SimulationResult", "SimulationDiverged", "simulate", "initial_state"]



class SimulationDiverged(RuntimeError):
    """Raised (only with ``on_divergence="raise"``) when the state leaves the allowed region."""


# ----------------------------------------------------------------------------------------------
# compiled pieces


@njit(cache=True)
def _plant_rhs(km, x, tau, Kt, Jt, B, st, d1, d2, out, ws, sc):
    """ẋ of eq. (1) into ``out``; ``ws`` the ABA workspace, ``sc`` (3, n) scratch."""
    n = tau.shape[0]
    q = x[:n]
    v = x[n : 2 * n]
    spring, link, a = sc[0], sc[1], sc[2]
    for i in range(n):
        spring[i] = Kt[i] * (x[2 * n + i] - q[i])
        link[i] = spring[i] + d1[i]
    _k.aba_into(km, q, v, link, st, True, ws, a)
    for i in range(n):
        out[i] = v[i]
        out[n + i] = a[i]
        out[2 * n + i] = x[3 * n + i]
        out[3 * n + i] = (tau[i] + d2[i] - B[i] * x[3 * n + i] - spring[i]) / Jt[i]


@njit(cache=True)
def _rk4_period(km, x, tau, B, Kg, Jg, sg, d1g, d2g, g0, nsub, h, ws):
    """Advance x over one period with ``nsub`` RK4 steps; signals on the half-step grid.

    ``ws`` = (ABA workspace, (6, 4n) stage buffers, (3, n) scratch)."""
    m = x.shape[0]
    aw, st, sc = ws
    k1, k2, k3, k4, xt = st[0], st[1], st[2], st[3], st[4]
    for j in range(nsub):
        b = g0 + 2 * j
        _plant_rhs(km, x, tau, Kg[b], Jg[b], B, sg[b], d1g[b], d2g[b], k1, aw, sc)
        for c in range(m):
            xt[c] = x[c] + 0.5 * h * k1[c]
        _plant_rhs(km, xt, tau, Kg[b + 1], Jg[b + 1], B, sg[b + 1], d1g[b + 1], d2g[b + 1], k2,
                   aw, sc)
        for c in range(m):
            xt[c] = x[c] + 0.5 * h * k2[c]
        _plant_rhs(km, xt, tau, Kg[b + 1], Jg[b + 1], B, sg[b + 1], d1g[b + 1], d2g[b + 1], k3,
                   aw, sc)
        for c in range(m):
            xt[c] = x[c] + h * k3[c]
        _plant_rhs(km, xt, tau, Kg[b + 2], Jg[b + 2], B, sg[b + 2], d1g[b + 2], d2g[b + 2], k4,
                   aw, sc)
        for c in range(m):
            x[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])


@njit(cache=True)
def _rk4_workspace(n):
    return (_k.aba_workspace(n), np.empty((6, 4 * n)), np.empty((3, n)))


@njit(cache=True)
def _alpha0(km0, K0, J0, y, ones0):
    """α0(y) = M0(y)⁻¹ K0 J0⁻¹ (n, n), eq. (4) with the nominal model."""
    M0 = _k.crba(km0, y, ones0)
    return np.linalg.solve(M0, np.diag(K0 / J0))


@njit(cache=True)
def _measure(x, noise_row, quant, y):
    for i in range(y.shape[0]):
        yi = x[i] + noise_row[i]
        if quant > 0.0:
            yi = quant * np.round(yi / quant)
        y[i] = yi


@njit(cache=True)
def _saturate(tau_cmd, tau_lim, tau):
    for i in range(tau.shape[0]):
        tau[i] = min(tau_lim[i], max(-tau_lim[i], tau_cmd[i]))


@njit(cache=True)
def _sliding(code, params, y, ref, z, alpha_tau, S):
    """Logged sliding variable: CSMC's S (eq. 12, applied torque) or SMC/BLSMC's σ."""
    if code == _ctl.LAW_CSMC:
        _ctl._tau_eq(params, y, ref, z, S)
        for i in range(S.shape[0]):
            S[i] -= alpha_tau[i]
    elif code == _ctl.LAW_SMC or code == _ctl.LAW_BLSMC:
        for i in range(S.shape[0]):
            S[i] = _ctl._sigma(params, i, y, ref, z)


@njit(cache=True)
def _check_state(x, bound):
    """0 ok, 1 non-finite, 2 beyond the bound."""
    big = False
    for c in range(x.shape[0]):
        if not np.isfinite(x[c]):
            return 1
        if abs(x[c]) > bound:
            big = True
    return 2 if big else 0


@njit(cache=True)
def _run_chunk(km, km0, K0, J0, B, x, z, cstate, Ad, Bd, code, params, tau_lim, dt, nsub,
               ref, Kg, Jg, sg, d1g, d2g, noise, quant, bound, log_every, log_offset,
               L_t, L_x, L_tc, L_ta, L_z, L_S, L_tv, t0, k0):
    """Run ``ref.shape[0]`` periods of a built-in law. Returns (steps done, status, rows).

    status: 0 ok, 1 non-finite state, 2 state bound exceeded.
    """
    n = K0.shape[0]
    steps = ref.shape[0]
    h = dt / nsub
    y = np.empty(n)
    tau = np.empty(n)
    S = np.zeros(n)
    znew = np.empty_like(z)
    ones0 = np.ones(km0.mass.shape[0])
    ws = _rk4_workspace(n)
    row = log_offset
    for k in range(steps):
        _measure(x, noise[k], quant, y)
        alpha0 = _alpha0(km0, K0, J0, y, ones0)
        tau_cmd = _ctl.law_command(code, params, y, ref[k], z, alpha0, cstate)
        _saturate(tau_cmd, tau_lim, tau)
        alpha_tau = alpha0 @ tau
        if (k0 + k) % log_every == 0:  # state at t_k, torque held over [t_k, t_k + dt)
            _sliding(code, params, y, ref[k], z, alpha_tau, S)
            L_t[row] = (k0 + k) * dt  # not t0 + k dt: the same times whatever the chunking
            L_x[row] = x
            L_tc[row] = tau_cmd
            L_ta[row] = tau
            L_S[row] = S
            L_tv[row] = cstate[_ctl.S_TAU_V]
            L_z[row] = z
            row += 1
        _ctl.law_update(code, params, dt, y, ref[k], z, alpha0, tau_cmd, tau, cstate)
        _obs.gpio_step(Ad, Bd, z, alpha_tau, y, znew)
        z[:, :] = znew
        _rk4_period(km, x, tau, B, Kg, Jg, sg, d1g, d2g, 2 * nsub * k, nsub, h, ws)
        status = _check_state(x, bound)
        if status != 0:
            return k + 1, status, row
    return steps, 0, row


def _run_chunk_python(controller, km, km0, K0, J0, B, x, z, cstate, Ad, Bd, tau_lim, dt,
                      nsub, ref, Kg, Jg, sg, d1g, d2g, noise, quant, bound, log_every,
                      log_offset, L_t, L_x, L_tc, L_ta, L_z, L_S, L_tv, t0, k0):
    """Same loop for a user law written in Python (``Controller.compute``/``update``)."""
    n = K0.shape[0]
    h = dt / nsub
    y = np.empty(n)
    tau = np.empty(n)
    znew = np.empty_like(z)
    ones0 = np.ones(km0.mass.shape[0])
    ws = _rk4_workspace(n)
    row = log_offset
    for k in range(ref.shape[0]):
        t = (k0 + k) * dt
        _measure(x, noise[k], quant, y)
        alpha0 = _alpha0(km0, K0, J0, y, ones0)
        tau_cmd = np.asarray(controller.compute(t, y.copy(), ref[k], z, alpha0, cstate), float)
        _saturate(tau_cmd, tau_lim, tau)
        alpha_tau = alpha0 @ tau
        if (k0 + k) % log_every == 0:
            L_t[row] = t
            L_x[row] = x
            L_tc[row] = tau_cmd
            L_ta[row] = tau
            L_S[row] = 0.0
            L_tv[row] = cstate[0] if cstate.shape[0] else 0.0
            L_z[row] = z
            row += 1
        new_state = controller.update(t, y.copy(), ref[k], z, alpha0, tau_cmd, tau.copy(),
                                      cstate, dt)
        if new_state is not None and new_state is not cstate:
            cstate[...] = new_state  # Controller.update returns the new state (built-ins copy)
        _obs.gpio_step(Ad, Bd, z, alpha_tau, y, znew)
        z[:, :] = znew
        _rk4_period(km, x, tau, B, Kg, Jg, sg, d1g, d2g, 2 * nsub * k, nsub, h, ws)
        status = _check_state(x, bound)
        if status != 0:
            return k + 1, status, row
    return ref.shape[0], 0, row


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
        Observer state ``Λ̂0…Λ̂3, ξ̂0…ξ̂_{m−1}`` per joint.
    S : (T, n)
        Sliding variable (CSMC: eq. 12 with the applied torque; SMC/BLSMC: σ); zeros for ADRC.
    tau_v : (T, n)
        CSMC's integral term τ_v (eq. 13).
    true_jets : (T, 5, n)
        True ``q, q̇, q̈, q⃛, q⁗`` (reverse flatness map of the logged state).
    xi : (T, n)
        True lumped disturbance ξ = q⁗ − α0 τ (eq. 4).
    status : str
        ``"ok"`` or a message naming the time and signal where the run stopped.
    meta : dict
        Robot, controller, observer, scenario, dt, wall time, versions.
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

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def ok(self) -> bool:
        return self.status == "ok"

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

    def to_npz(self, path: str | os.PathLike) -> Path:
        """Write all arrays and the metadata (JSON) to ``path`` atomically."""
        with atomic_open(path) as fh:
            np.savez_compressed(
                fh, **{k: getattr(self, k) for k in self._ARRAYS},
                joint_names=np.array(self.joint_names), status=np.array(self.status),
                meta=np.array(json.dumps(self.meta, default=str)),
            )
        return Path(path)

    @classmethod
    def from_npz(cls, path: str | os.PathLike) -> "SimulationResult":
        with np.load(path, allow_pickle=False) as f:
            kw = {k: f[k] for k in cls._ARRAYS}
            return cls(**kw, joint_names=tuple(str(s) for s in f["joint_names"]),
                       status=str(f["status"]), meta=json.loads(str(f["meta"])))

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
# driver


def _signal_grid(sig, tg, shape, default):
    if sig is None:
        return np.broadcast_to(np.asarray(default, float), (tg.shape[0],) + shape).copy()
    if callable(sig) or hasattr(sig, "jets"):
        val = np.asarray(sig(tg), float)
    else:
        val = np.asarray(sig, float)
    val = np.broadcast_to(val, (tg.shape[0],) + shape) if val.shape != (tg.shape[0],) + shape \
        else val
    return np.ascontiguousarray(val, dtype=float)


def initial_state(robot, scenario, start: str = "rest") -> np.ndarray:
    """Plant state at t = 0: ``"rest"`` (q = q_r(0), q̇ = 0, θ at static equilibrium) or
    ``"reference"`` (exactly on the reference through the flatness map, with the true
    parameters and disturbances at t = 0)."""
    from . import flatness

    n = robot.n
    r = np.asarray(scenario.reference.jets(0.0, 4), float)
    plant = scenario.true_plant(robot) if hasattr(scenario, "true_plant") else None
    params = flatness.parameters_of(plant if plant is not None else robot, 0.0)
    d1 = _d1_jets(scenario, np.array([0.0]), n)[0]
    d2 = _signal_grid(scenario.d2, np.array([0.0]), (n,), 0.0)[0]
    if start == "reference":
        jets = r
    elif start == "rest":
        jets = np.zeros((5, n))
        jets[0] = r[0]
        d1 = d1.copy()
        d1[1:] = 0.0
    else:
        raise ValueError(f"start must be 'rest' or 'reference', got {start!r}")
    fw = flatness.forward(robot, jets, d1, d2, params=params)
    return np.concatenate([jets[0], jets[1], fw.theta, fw.dtheta])


def _d1_jets(scenario, tg, n):
    if scenario.d1 is None:
        return np.zeros((tg.shape[0], 3, n))
    if hasattr(scenario.d1, "jets"):
        return np.moveaxis(np.asarray(scenario.d1.jets(tg, 2), float), 0, 1)
    out = np.zeros((tg.shape[0], 3, n))
    out[:, 0] = _signal_grid(scenario.d1, tg, (n,), 0.0)
    return out


def simulate(robot, controller, scenario, *, observer=None, dt: float | None = None,
             duration: float | None = None, x0=None, start: str | None = None,
             substeps: int = 1, log_every: int = 1, noise_std: float = 0.0,
             quantization: float = 0.0, seed: int = 0, state_bound: float = 1e6,
             on_divergence: str = "stop", progress: bool | None = None,
             chunk: int = 5000, compute_xi: bool = True) -> SimulationResult:
    """Run the sampled closed loop of eq. (1) with a GPIO-based law (fixed step, ZOH).

    Parameters
    ----------
    robot : FlexibleJointRobot
        The *nominal* robot: the controller's model (α0, M0) and the plant's link geometry.
    controller
        A built-in law from :mod:`flexjoint.controllers` (CSMC, ADRC, SMC, BLSMC).
    scenario : flexjoint.scenarios.Scenario
        Reference, disturbances, parameter variation, torque limit, duration, dt, start.
    observer : flexjoint.observers.GPIO, optional
        Default: the controller's own observer.
    dt : float, optional
        Control (sampling) period [s]; default the scenario's (1e-4).
    duration : float, optional
        Simulated time [s]; default the scenario's.
    x0 : (4n,), optional
        Initial plant state; default from ``start``.
    start : {"rest", "reference"}, optional
        Initial state when ``x0`` is not given (default: the scenario's).
    substeps : int
        RK4 steps per control period.
    log_every : int
        Log every k-th period (memory: ~ (10n + n(m+4)) floats per row).
    noise_std, quantization : float
        Measurement noise standard deviation [rad] (seeded) and quantization step [rad].
    state_bound : float
        A run stops when any state component exceeds this magnitude.
    on_divergence : {"stop", "raise"}
        Stop and return what was computed (status names time and signal), or raise.
    progress : bool, optional
        Progress bar (default: on for runs longer than 5 s when stderr is a terminal).
    compute_xi : bool
        Compute the true ξ and jets after the run (reverse flatness map).
    """
    t_wall = time.perf_counter()
    n = robot.n
    dt = float(scenario.dt if dt is None else dt)
    duration = float(scenario.duration if duration is None else duration)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt}")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be positive, got {duration}")
    if int(substeps) < 1 or int(log_every) < 1:
        raise ValueError("substeps and log_every must be integers ≥ 1")
    if on_divergence not in ("stop", "raise"):
        raise ValueError(f"on_divergence must be 'stop' or 'raise', got {on_divergence!r}")
    substeps, log_every = int(substeps), int(log_every)
    if getattr(controller, "n", n) != n:
        raise ValueError(f"controller is built for n = {controller.n} joints; robot "
                         f"'{robot.name}' has n = {n}")
    compiled = controller.law_code != _ctl.LAW_PYTHON
    params = np.ascontiguousarray(controller.params, dtype=float) if compiled else None
    obs = observer if observer is not None else controller.make_observer(n, dt)
    if abs(obs.dt - dt) > 1e-15 * dt:
        raise ValueError(f"observer.dt = {obs.dt} differs from the control period dt = {dt}")
    Ad = np.ascontiguousarray(obs.Ad, float)
    Bd = np.ascontiguousarray(obs.Bd, float)
    nz = Ad.shape[1]
    steps = int(round(duration / dt))
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise ValueError(f"duration ({duration} s) must be a positive integer multiple of dt ({dt} s)")
    km = robot.kernel_model
    K0 = np.ascontiguousarray(robot.K, float)
    J0 = np.ascontiguousarray(robot.J, float)
    B = np.ascontiguousarray(robot.B, float)
    nb = robot.links.n_bodies
    plant = scenario.true_plant(robot) if hasattr(scenario, "true_plant") else None
    lim = scenario.torque_limit
    tau_lim = np.full(n, np.inf) if lim is None else np.broadcast_to(np.asarray(lim, float),
                                                                      (n,)).copy()
    if x0 is None:
        x0 = initial_state(robot, scenario, start or getattr(scenario, "start", "rest"))
    x = np.array(x0, dtype=float)
    if x.shape != (4 * n,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be a finite array of shape ({4 * n},), got {x.shape}")
    z = np.ascontiguousarray(obs.initial_state(x[:n]), dtype=float)
    cstate = np.ascontiguousarray(controller.reset(n), dtype=float)
    rng = np.random.default_rng(seed)
    n_log = (steps + log_every - 1) // log_every
    L_t = np.full(n_log, np.nan)
    L_x = np.full((n_log, 4 * n), np.nan)
    L_tc = np.full((n_log, n), np.nan)
    L_ta = np.full((n_log, n), np.nan)
    L_z = np.full((n_log, n, nz), np.nan)
    L_S = np.full((n_log, n), np.nan)
    L_tv = np.full((n_log, n), np.nan)
    if progress is None:
        progress = duration > 5.0 and sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"simulate {robot.name}", unit="step", unit_scale=True,
                   leave=False)
    status = "ok"
    row = 0
    k0 = 0
    while k0 < steps:
        L = min(chunk, steps - k0)
        t0 = k0 * dt
        tk = dt * np.arange(k0, k0 + L)  # exact multiples, independent of the chunk size
        ref = np.ascontiguousarray(np.moveaxis(scenario.reference.jets(tk, 4), 0, 1), float)
        tg = (dt / (2 * substeps)) * np.arange(2 * substeps * k0, 2 * substeps * (k0 + L) + 1)
        if plant is not None:
            Kg = _signal_grid(plant.stiffness, tg, (n,), K0)
            Jg = _signal_grid(plant.motor_inertia, tg, (n,), J0)
            sg = _signal_grid(plant.mass_scale, tg, (nb,), 1.0)
        else:
            Kg = np.broadcast_to(K0, (tg.shape[0], n)).copy()
            Jg = np.broadcast_to(J0, (tg.shape[0], n)).copy()
            sg = np.ones((tg.shape[0], nb))
        d1g = _signal_grid(scenario.d1, tg, (n,), 0.0)
        d2g = _signal_grid(scenario.d2, tg, (n,), 0.0)
        noise = rng.normal(0.0, noise_std, (L, n)) if noise_std > 0 else np.zeros((L, n))
        common = (km, km, K0, J0, B, x, z, cstate, Ad, Bd)
        tail = (tau_lim, dt, substeps, ref, Kg, Jg, sg, d1g, d2g, noise, float(quantization),
                float(state_bound), log_every, row, L_t, L_x, L_tc, L_ta, L_z, L_S, L_tv, t0, k0)
        if compiled:
            done, code, row = _run_chunk(*common, int(controller.law_code), params, *tail)
        else:
            done, code, row = _run_chunk_python(controller, *common, *tail)
        k0 += done
        if bar is not None:
            bar.update(done)
        if code != 0:
            t_bad = k0 * dt
            bad = np.where(~np.isfinite(x) | (np.abs(x) > state_bound))[0]
            names = [f"{('q', 'dq', 'theta', 'dtheta')[c // n]}[{robot.joint_names[c % n]}]"
                     for c in bad[:4]]
            what = "non-finite" if code == 1 else f"beyond |x| ≤ {state_bound:g}"
            status = (f"diverged at t = {t_bad:.4f} s: {', '.join(names)} {what}; "
                      f"kept the {row} samples logged before")
            break
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t_wall
    sl = slice(0, row)
    t_log = L_t[sl]
    Xl = L_x[sl]
    ref_log = np.moveaxis(scenario.reference.jets(t_log, 4), 0, 1) if row else np.zeros((0, 5, n))
    true_jets = np.full((row, 5, n), np.nan)
    xi = np.full((row, n), np.nan)
    if compute_xi and row:
        from . import flatness

        d1j = _d1_jets(scenario, t_log, n)
        d2l = _signal_grid(scenario.d2, t_log, (n,), 0.0)
        rv = flatness.reverse(robot, Xl, L_ta[sl], d1j, d2l, plant=plant, t=t_log)
        true_jets, xi = rv.jets, rv.xi
    meta = {
        "robot": robot.name, "n": n, "controller": getattr(controller, "name", type(controller).__name__),
        "observer": {"m": int(nz - 4), "discretization": getattr(obs, "discretization", "?")},
        "dt": dt, "duration": duration, "steps_done": int(k0), "substeps": substeps,
        "log_every": log_every, "noise_std": noise_std, "quantization": quantization,
        "seed": seed, "wall_time_s": wall, "x0": x0.tolist() if hasattr(x0, "tolist") else x0,
        "scenario": getattr(scenario, "name", type(scenario).__name__),
    }
    res = SimulationResult(
        t=t_log, q=Xl[:, :n], dq=Xl[:, n:2 * n], theta=Xl[:, 2 * n:3 * n], dtheta=Xl[:, 3 * n:],
        tau_cmd=L_tc[sl], tau=L_ta[sl], ref=ref_log, estimates=L_z[sl], S=L_S[sl],
        tau_v=L_tv[sl], true_jets=true_jets, xi=xi, joint_names=tuple(robot.joint_names),
        status=status, meta=meta,
    )
    if status != "ok" and on_divergence == "raise":
        raise SimulationDiverged(status)
    return res
