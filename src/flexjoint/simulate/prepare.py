"""One run's validated inputs and loop structures: argument checks (each bad value named with what
would be valid), the initial state, the tracking bound, and the :class:`LoopModel`,
:class:`LoopState`, :class:`LoopLog` and :class:`LoopWorkspace` of a run (:func:`_prepare`).
Nothing here runs the loop; the drivers (:mod:`flexjoint.simulate.drivers`) do.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .. import _kernels as _k
from .. import _warmup
from .. import controllers as _ctl
from .. import flatness as _flat
from .. import observers as _obs
from .. import rules
from ..errors import InvalidArgument, InvalidArgumentType
from ..scenarios import Scenario
from .structures import ST_OK, LoopLog, LoopModel, LoopState, LoopWorkspace, workspace

__all__ = ["Member", "initial_state", "TRACKING_FLOOR", "TRACKING_FACTOR"]

#: Floor of the automatic tracking bound [rad] (or m): references that hold still.
TRACKING_FLOOR = 0.1
#: Factor of the automatic tracking bound on the reference's peak excursion.
TRACKING_FACTOR = 10.0
#: Periods the default bound samples the reference at (at most; evenly spaced, the first and last
#: included).
TRACKING_SAMPLES = 10_001


def initial_state(robot, scenario, start: str = "rest") -> np.ndarray:
    r"""Plant state at t = 0, ``x = (q, q̇, θ, θ̇)`` (4n,), with the true parameters and
    disturbances at t = 0.

    ``"rest"``: the links still at the reference's start, the springs holding them,
    ``q = q_r(0)``, ``q̇ = 0``, ``θ = q + K⁻¹ (G(q) − d_1)`` (eq. 1 at rest), and ``θ̇`` what keeps
    that balance as the true masses and stiffness start to change,
    ``θ̇ = K⁻¹ G(q; ṡ) − K̇ K⁻² (G(q) − d_1)`` (G is linear in the mass scales s; the
    disturbance's own rate is left out). This is the flatness map of the still trajectory
    (:func:`flexjoint.flatness.forward` with q̇ = q̈ = … = 0 and ḋ_1 = 0), evaluated through the
    link model's gravity (Pinocchio's ``computeGeneralizedGravity``, or the closed form): no
    compiled code, so a first run's start does not wait for the flatness map's compile.

    ``"reference"``: exactly on the reference, through the flatness map (eq. 4: the link jets to
    the 4th derivative).
    """
    if start not in ("rest", "reference"):
        raise InvalidArgument("start", f"must be 'rest' or 'reference', got {start!r}")
    s0 = scenario.sample(np.array([0.0]), robot)
    r = s0.reference_jets[:, 0]
    params = _flat.parameters_of(scenario.true_plant(robot), 0.0)
    d1 = s0.d1_jets[:, 0].copy()
    if start == "rest":
        return _rest_state(robot.links, r[0], d1[0], params)
    fw = _flat.forward(robot, r, d1, s0.d2[0], params=params)
    return np.concatenate([r[0], r[1], fw.theta, fw.dtheta])


def _gravity_of_scale(links, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``G(q; s)`` [N·m] for any per-body scales ``s`` (of either sign, or zero): G is linear in
    them, and the link model takes positive ones only, so ``c (G(q; 1 + s/c) − G(q; 1))`` with
    ``c = 2 max |s|`` (each factor in [0.5, 1.5])."""
    if np.all(s > 0.0):
        return links.gravity(q, s)
    c = 2.0 * float(np.abs(s).max())
    if c == 0.0:
        return np.zeros(links.n)
    return c * (links.gravity(q, 1.0 + s / c) - links.gravity(q, np.ones_like(s)))


def _rest_state(links, q: np.ndarray, d1: np.ndarray, params) -> np.ndarray:
    """:func:`initial_state` ``"rest"``: the same arithmetic as the flatness map's θ and θ̇ for a
    still trajectory (:func:`flexjoint.flatness._forward_one`)."""
    w0 = _gravity_of_scale(links, q, params.s[0]) - d1
    w1 = _gravity_of_scale(links, q, params.s[1])
    k0 = 1.0 / params.K[0]
    k1 = -params.K[1] * k0 * k0
    return np.concatenate([q, np.zeros(links.n), q + k0 * w0, k1 * w0 + k0 * w1])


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
        # at most TRACKING_SAMPLES periods: the bound is ten times the excursion, which the samples
        # miss by at most spacing² max|q̈_r| / 8 (the reference between two samples)
        idx = np.round(np.linspace(0, steps - 1, min(steps, TRACKING_SAMPLES))).astype(np.int64)
        idx = idx[np.r_[True, idx[1:] != idx[:-1]]]  # sorted: np.unique without its hash pass
        q_r = np.asarray(scenario.reference(idx * dt), float).reshape(idx.size, n)
        # max_k |q_r,k − q_r,0| as max(max q_r − q_r,0, q_r,0 − min q_r): the same bits (rounding
        # is monotone and a − b = −(b − a)), on a copy with the time axis last (a reduction over
        # the long axis of an (N, n) array took 4 ms for N = 10⁵; on the rows, 0.1 ms)
        rows = np.ascontiguousarray(q_r.T)
        excursion = np.maximum(rows.max(axis=1) - q_r[0], q_r[0] - rows.min(axis=1))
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



@dataclass
class _Run:
    """One closed loop's validated inputs and its loop structures (built by :func:`_prepare`);
    ``status`` and ``code`` say how it stopped (``"ok"``, ``ST_OK`` while it runs)."""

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
    ref_rows: list = field(default_factory=list)  # the logged periods' reference jets, chunk by
    # chunk (drivers._keep_logged_reference)


def _seconds(name: str, value) -> float:
    """``value`` as a float [s]; the checks of :func:`flexjoint.rules.periods` follow."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InvalidArgumentType(name, f"must be a number of seconds, got {value!r}") from None


def _observer(observer, controller, n: int, dt: float, arg: str):
    """The run's GPIO: the given one (checked against n and dt) or the controller's own."""
    obs = observer if observer is not None else controller.make_observer(n, dt)
    if not isinstance(obs, _obs.GPIO):
        raise InvalidArgumentType(arg + "observer", f"must be a flexjoint.observers.GPIO, got "
                                  f"{type(obs).__name__}")
    if obs.n != n or abs(obs.dt - dt) > 1e-15 * dt:
        raise InvalidArgument(arg + "observer", f"is for n = {obs.n}, dt = {obs.dt}; the run has "
                              f"n = {n}, control period dt = {dt}")
    return obs


def _initial_x(robot, scenario, x0, start, arg: str) -> np.ndarray:
    """The plant's state at t = 0 (4n,): ``x0`` checked, else :func:`initial_state` of
    ``start`` (default: the scenario's)."""
    n = robot.n
    if x0 is None:
        start = scenario.start if start is None else start
        if start not in ("rest", "reference"):
            raise InvalidArgument(arg + "start", f"must be 'rest' or 'reference', got {start!r}")
        if start == "reference":  # a first run: the helper compiling the flatness map is ahead
            _warmup.wait_for("flat-map")
        x0 = initial_state(robot, scenario, start)
    try:
        x = np.array(x0, dtype=float)
    except (TypeError, ValueError):
        raise InvalidArgument(arg + "x0", f"must be a finite array of shape ({4 * n},) (q, q̇, θ, θ̇), "
                              f"got {x0!r}") from None
    if x.shape != (4 * n,) or not np.all(np.isfinite(x)):
        raise InvalidArgument(arg + "x0", f"must be a finite array of shape ({4 * n},) (q, q̇, θ, θ̇), "
                              f"got shape {x.shape}")
    return x


def _prepare(robot, controller, scenario, observer, dt, duration, x0, start, seed, opts,
             arg="") -> _Run:
    """Validate one run's arguments and build its loop structures (no work before this passes).

    ``arg`` prefixes the argument names in messages (``"members[3]."`` in an ensemble).
    """
    n = robot.n
    _check_controller(controller, n, arg + "controller")
    _check_scenario(scenario, robot, arg + "scenario")
    dt = _seconds("dt", scenario.dt if dt is None else dt)
    duration = _seconds(arg + "duration", scenario.duration if duration is None else duration)
    steps = rules.periods(duration, dt, duration_arg=arg + "duration", dt_arg="dt")
    if not _is_int(seed):
        raise InvalidArgument(arg + "seed", f"must be an integer, got {seed!r}")
    obs = _observer(observer, controller, n, dt, arg)
    nz = obs.order
    rules.check_log_memory(n, nz, steps, opts.log_every, duration_arg=arg + "duration",
                           log_every_arg="log_every")
    x = _initial_x(robot, scenario, x0, start, arg)
    n_log = rules.log_rows(steps, opts.log_every)
    ctrl_state = np.array(controller.reset(n), dtype=float, ndmin=2)
    z0 = controller.initial_observer_state(obs, robot, x[:n])
    state = LoopState(x, np.ascontiguousarray(z0, dtype=float),
                      np.ascontiguousarray(ctrl_state), np.zeros(n), np.zeros(n),
                      np.zeros(4, np.int64), np.zeros(1))
    log = LoopLog(np.full(n_log, np.nan), np.full((n_log, 4 * n), np.nan),
                  np.full((n_log, n), np.nan), np.full((n_log, n), np.nan),
                  np.full((n_log, n, nz), np.nan), np.full((n_log, n), np.nan),
                  np.full((n_log, n), np.nan), np.full((n_log, n), np.nan))
    model = _loop_model(robot, controller, scenario, obs, dt, opts,
                        _tracking_bound(opts.tracking_bound, scenario, robot, x, steps, dt))
    return _Run(robot, controller, scenario, obs, model, state, log,
                workspace(n, robot.links.n_bodies, nz), steps, x.copy(),
                np.random.default_rng(int(seed)), int(seed), opts)


def uses_recursive_alpha0(n: int, law: int) -> bool:
    """Whether a run's control period takes its α_0 products by O(n) recursions: from
    :data:`flexjoint._kernels.RECURSIVE_ALPHA0_MIN` joints, for the compiled laws (a law written in
    Python is handed the α_0 matrix, which needs the factor of M_0(y) anyway)."""
    return n >= _k.RECURSIVE_ALPHA0_MIN and law != _ctl.LAW_PYTHON


def private_kernel_model(robot):
    """A copy of ``robot.kernel_model`` whose arrays are the run's own (writable, C-ordered: the
    one numba type every kernel model has). Ensemble members on different threads then never
    share an array, so the reference counts the compiled code updates on every kernel call do not
    bounce between cores."""
    return type(robot.kernel_model)(*(np.array(a) if isinstance(a, np.ndarray) else a
                                      for a in robot.kernel_model))


def _loop_model(robot, controller, scenario, obs, dt, opts, tracking_bound) -> LoopModel:
    """The run's :class:`LoopModel`: copies of everything the loop reads and never changes."""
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
    km = private_kernel_model(robot)
    return LoopModel(
        km, km, K0, J0, np.array(robot.B, dtype=float), np.array(obs.Ad, dtype=float),
        np.array(obs.Bd, dtype=float), int(controller.law_code),
        _ctl.params_at(controller.params, float(dt)), bool(compensate), flat_K, flat_J, flat_s,
        np.array(scenario.torque_limits, dtype=float), float(dt), int(opts.substeps),
        float(opts.state_bound), np.ascontiguousarray(tracking_bound, dtype=float),
        float(opts.quantization), int(opts.log_every),
        uses_recursive_alpha0(n, int(getattr(controller, "law_code", _ctl.LAW_PYTHON))))
