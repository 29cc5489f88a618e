"""The controller outside the simulator: one control period at a time, against any plant.

:class:`ControlLoop` is the GPIO-based law of :func:`flexjoint.simulate` as a object a user's
loop calls once per control period: the measured link positions in, the applied motor torque
out. It runs the simulator's own compiled controller steps (``measured_period`` of
:mod:`flexjoint.simulate._flat_period`: measurement, M_0(y) and its Cholesky factor, model
compensation Γ̂ where the law has it, the law's virtual input and torque command, saturation,
the observer input u = α_0(τ − Γ̂), the law's state update, the GPIO sample), so a
:class:`ControlLoop` stepped against :class:`FlexjointPlant` (the simulator's own compiled RK4
plant period, as an object) reproduces :func:`~flexjoint.simulate.simulate` bit for bit.

A period from Python costs one compiled call with two arrays: the loop's structures live in two
flat buffers (:mod:`flexjoint.simulate.flat`), which the compiled side reads as views without
reference counts, so the call's own cost is a small part of the period. The step allocates
nothing; the torque it returns is a read-only view that the next step overwrites (copy it to keep
it).

Example
-------
>>> loop = ControlLoop(robot, design.controller(), scenario)       # doctest: +SKIP
>>> y = plant.reset(x0); loop.reset(y)                              # doctest: +SKIP
>>> for _ in range(steps):                                          # doctest: +SKIP
...     y = plant.step(loop.step(y))
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import controllers as _ctl
from .simulate import drivers as _drivers
from .simulate import external as _external
from .simulate import _flat_period
from .simulate import flat as _flat
from .simulate import prepare as _prepare_mod
from .simulate.structures import C_PERIOD, C_STATUS, ST_NONFINITE, ST_OK
from .design import Design
from .errors import InvalidArgument, InvalidArgumentType
from .scenarios import Scenario
from .signals import Signal

__all__ = ["ControlLoop", "ControlLoopStopped", "FlexjointPlant"]

FloatArray = NDArray[np.float64]


class ControlLoopStopped(RuntimeError):
    """The controller cannot compute a torque for the measured state (``status`` says why:
    the nominal M_0(y) not positive definite, a tracking bound exceeded)."""


def _scenario_of(scenario: Any, robot, dt: float | None, torque_limit: Any) -> Scenario:
    """A :class:`Scenario`, or one built around a bare reference signal."""
    if isinstance(scenario, Scenario):
        if torque_limit is not None:
            raise InvalidArgument("torque_limit", "is the scenario's; give it only with a bare reference")
        return scenario
    if isinstance(scenario, Signal) or callable(getattr(scenario, "jets", None)):
        if dt is None:
            raise InvalidArgument("dt", "is needed with a bare reference signal (the control period [s])")
        return Scenario(reference=scenario, torque_limit=torque_limit,
                        dt=float(dt), duration=float(dt), name="reference")
    raise InvalidArgumentType("scenario", f"must be a flexjoint.scenarios.Scenario or a reference "
                              f"signal (flexjoint.signals), got {type(scenario).__name__}")


def _compiled_period(fbuf: np.ndarray, ibuf: np.ndarray):
    """The compiled ``measured_period`` for these buffers' types, called without the dispatcher's
    type resolution (``Dispatcher.get_overload``: ≈ 0.2 µs a call less). Safe because the step
    only ever passes these two buffers and a Python int; compiled (or loaded from numba's cache)
    here when this process has not yet."""
    mp = _flat_period.measured_period
    sig = (numba.typeof(fbuf), numba.typeof(ibuf), numba.types.int64)
    if tuple(sig) not in mp.overloads:
        mp.compile(sig)
    return mp.get_overload(sig)


class ControlLoop:
    """A GPIO-based law stepped one control period at a time (output feedback: q in, τ out).

    Parameters
    ----------
    robot : FlexibleJointRobot
        The nominal model: the controller's M_0, α_0, K_0, J_0 (and Γ̂ with model compensation).
    controller : Controller or Design
        A built-in law (CSMC, ADRC, SMC, BLSMC; with ``compensation="model"`` where it has it), or a
        :class:`~flexjoint.design.Design` (its :meth:`~flexjoint.design.Design.controller`).
    scenario : Scenario or Signal
        The reference (its jets q_r … q_r⁗ on the control grid), the control period and the
        torque limit; or a bare reference signal with ``dt`` and ``torque_limit``.
    dt : float, optional
        Control period [s]; default the scenario's.
    torque_limit : float or (n,), optional
        |τ_j| ≤ limit [N·m], with a bare reference only (default: none).
    observer : GPIO, optional
        Default: the controller's own.
    tracking_bound : float or (n,), optional
        Stop when |q_r,j − y_j| exceeds it [rad]; default: never.
    chunk : int
        Control periods whose reference is sampled at once.

    Attributes
    ----------
    n, dt : int, float
    status : str
        ``"ok"``, or why the loop stopped (then :meth:`step` raises :class:`ControlLoopStopped`
        until :meth:`reset` or :meth:`restore`).
    """

    def __init__(self, robot, controller, scenario, *, dt: float | None = None,
                 torque_limit: Any = None, observer=None, tracking_bound: Any = None,
                 chunk: int = 1000) -> None:
        _prepare_mod._check_robot(robot)
        if isinstance(controller, Design):
            controller = controller.controller()
        scenario = _scenario_of(scenario, robot, dt, torque_limit)
        opts = _prepare_mod._options(1, 1, 0.0, 0.0, math.inf, tracking_bound, "stop", chunk, False, False)
        dt_run = float(scenario.dt if dt is None else dt)
        run = _prepare_mod._prepare(robot, controller, scenario, observer, dt_run, dt_run,
                            np.zeros(4 * robot.n), None, 0, opts)
        if run.model.law == _ctl.LAW_PYTHON:
            raise InvalidArgument("controller", "a law written in Python has no compiled step; "
                                  "ControlLoop runs the built-in laws (CSMC, ADRC, SMC, BLSMC)")
        if tracking_bound is None:
            run.model = run.model._replace(tracking_bound=np.full(robot.n, np.inf))
        run.log = _external.ring_log(robot.n, run.observer.order)
        self._run = run
        self.n, self.dt = robot.n, run.model.dt
        self._chunk = int(chunk)
        # every structure into two buffers; from here on the run's structures are views of them
        flat = _flat.flatten((run.model, run.state, run.log, _drivers._grid(run, self._chunk, 0), run.ws))
        self._fbuf, self._ibuf = flat.fbuf, flat.ibuf
        self._period = _compiled_period(self._fbuf, self._ibuf)
        run.model, run.state, run.log, self._grid, run.ws = flat.structures
        self._q = run.state.x[:robot.n]
        self._shape = (robot.n,)
        self._tau = run.ws.tau.view()
        self._tau.flags.writeable = False
        self.reset(np.zeros(robot.n))

    # -- state ---------------------------------------------------------------------------------

    def reset(self, y0: ArrayLike, t0: float = 0.0) -> None:
        """Start at time ``t0`` [s] (a multiple of dt) from the measured link positions ``y0``
        [rad]: the GPIO at rest at ``y0`` (:meth:`~flexjoint.controllers.Controller.initial_observer_state`),
        the law's state reset, no torque history."""
        run, n = self._run, self.n
        y0 = self._vector(y0, "y0")
        k0 = round(float(t0) / self.dt)
        if not (math.isfinite(float(t0)) and k0 >= 0 and abs(k0 * self.dt - float(t0)) <= 1e-9 * max(self.dt, abs(t0))):
            raise InvalidArgument("t0", f"must be a multiple ≥ 0 of dt = {self.dt} s, got {t0!r}")
        st = run.state
        st.x[:] = 0.0
        st.x[:n] = y0
        st.z[...] = run.controller.initial_observer_state(run.observer, run.robot, y0)
        st.ctrl[...] = np.array(run.controller.reset(n), dtype=float, ndmin=2)
        st.tau_prev[:] = 0.0
        st.variation[:] = 0.0
        st.counters[:] = 0
        st.counters[C_PERIOD] = k0
        st.error_at_stop[:] = 0.0
        run.ws.tau[:] = 0.0
        self.status, self._stopped = "ok", False
        self._sample(k0)

    def _sample(self, k0: int) -> None:
        """The reference and the noise of the ``chunk`` periods from period ``k0``, into the grid's
        views (the plant's signals of the grid are not the controller's: not sampled)."""
        _drivers._reference(self._run, self._chunk, k0, out=self._grid.reference)
        self._grid.noise[...] = _drivers._noise(self._run, self._chunk, self.n)
        self._k0, self._i = k0, 0

    def _vector(self, y: ArrayLike, name: str) -> FloatArray:
        try:
            a = np.asarray(y, dtype=float)
        except (TypeError, ValueError):
            a = np.full(0, np.nan)
        if a.shape != (self.n,) or not np.all(np.isfinite(a)):
            raise InvalidArgument(name, f"must be {self.n} finite link positions [rad], got {y!r}")
        return a

    # -- one period ----------------------------------------------------------------------------

    def step(self, y: ArrayLike) -> FloatArray:
        """One control period: the measured link positions ``y`` (n,) [rad] at ``t`` in, the
        applied (saturated) torque (n,) [N·m] to hold over ``[t, t + dt)`` out.

        The returned array is a read-only view the next step overwrites.

        Raises
        ------
        InvalidArgument
            ``y`` not ``n`` finite numbers.
        ControlLoopStopped
            The controller cannot compute a torque (:attr:`status`).
        """
        i = self._i
        if type(y) is not np.ndarray or y.shape != self._shape or i == self._chunk or self._stopped:
            y = self._before_step(y)
            i = self._i
        self._q[...] = y
        code = self._period(self._fbuf, self._ibuf, i)  # checks that y is finite
        self._i = i + 1
        if code:
            self._stop(code, y)
        return self._tau

    def _before_step(self, y: ArrayLike) -> FloatArray:
        """What :meth:`step` does off its fast path: refuse once stopped, convert and check
        ``y``, sample the next chunk of the reference when it is due."""
        if self._stopped:
            raise ControlLoopStopped(self.status)
        if type(y) is not np.ndarray or y.shape != self._shape:
            y = self._vector(y, "y")
        if self._i == self._chunk:
            self._sample(self._k0 + self._chunk)
        return y

    def _stop(self, code: int, y) -> None:
        """A step that did not compute a torque: a non-finite y is the caller's, the rest a stop."""
        if code == ST_NONFINITE:
            self._i -= 1  # nothing was done
            self._vector(y, "y")  # raises, naming y
        self.status = _drivers._status_text(self._run, code)
        self._stopped = True
        raise ControlLoopStopped(self.status)

    # -- what the controller knows ---------------------------------------------------------------

    @property
    def k(self) -> int:
        """Index of the next control period (t = k·dt)."""
        return int(self._run.state.counters[C_PERIOD])

    @property
    def t(self) -> float:
        """Time of the next control period [s]."""
        return self.k * self.dt

    @property
    def estimates(self) -> FloatArray:
        """GPIO state (n, m + 4): Λ̂_0…Λ̂_3, ξ̂_0… per joint (a copy)."""
        return self._run.state.z.copy()

    @property
    def S(self) -> FloatArray:
        """The last period's sliding variable (n,) (CSMC's S, SMC/BLSMC's σ; 0 for ADRC)."""
        return self._run.log.S[0].copy()

    @property
    def tau_v(self) -> FloatArray:
        """The last period's τ_v (n,) before its update (as the simulator logs it)."""
        return self._run.log.tau_v[0].copy()

    @property
    def tau_cmd(self) -> FloatArray:
        """The last period's torque command before saturation (n,) [N·m]."""
        return self._run.ws.tau_cmd.copy()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def snapshot(self) -> dict[str, Any]:
        """Everything the next step depends on (copies): restore with :meth:`restore`."""
        st = self._run.state
        return {"arrays": [a.copy() for a in st], "status": self.status}

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Return to a :meth:`snapshot` (of this loop)."""
        arrays = snapshot["arrays"]
        for dst, src in zip(self._run.state, arrays, strict=True):
            dst[...] = src
        self.status = snapshot["status"]
        self._stopped = self.status != "ok"
        self._sample(int(self._run.state.counters[C_PERIOD]))

    def __repr__(self) -> str:
        r = self._run
        return (f"ControlLoop({r.robot.name!r}, {getattr(r.controller, 'name', type(r.controller).__name__)}, "
                f"n={self.n}, dt={self.dt:g}, t={self.t:g}, status={self.status!r})")


class FlexjointPlant:
    """flexjoint's own plant as a :class:`~flexjoint.plant.Plant`: eq. (1) with the scenario's
    true K(t), J(t), mass scales and disturbances d1, d2, advanced by the simulator's compiled RK4
    period (``substeps`` steps per control period) under the held torque.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The nominal robot (its link geometry and B; the true parameters come from ``scenario``).
    scenario : Scenario
        Parameter variation and disturbances (its reference is not used).
    dt : float, optional
        Control period [s]; default the scenario's.
    substeps : int
        RK4 steps per period.
    state_bound : float
        :attr:`status` says "diverged" once any |x_c| exceeds it (the plant still steps).
    """

    def __init__(self, robot, scenario: Scenario, *, dt: float | None = None, substeps: int = 1,
                 state_bound: float = 1e6, chunk: int = 5000) -> None:
        _prepare_mod._check_robot(robot)
        _prepare_mod._check_scenario(scenario, robot)
        opts = _prepare_mod._options(substeps, 1, 0.0, 0.0, state_bound, None, "stop", chunk, False, False)
        self.dt = float(scenario.dt if dt is None else dt)
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise InvalidArgument("dt", f"must be a positive number of seconds, got {dt!r}")
        self.n = robot.n
        self._run = _external._plant_run(robot, scenario, self.dt, opts.substeps, opts.state_bound)
        self._chunk = opts.chunk
        self._x = self._run.state.x
        self._tau = self._run.ws.tau
        self.status = "ok"
        self.reset(np.zeros(4 * robot.n))

    @property
    def t(self) -> float:
        return int(self._run.state.counters[C_PERIOD]) * self.dt

    @property
    def state(self) -> FloatArray:
        """``x = (q, q̇, θ, θ̇)`` (4n,), a copy."""
        return self._x.copy()

    def reset(self, x0: ArrayLike, t0: float = 0.0) -> FloatArray:
        x = np.asarray(x0, dtype=float)
        if x.shape != (4 * self.n,) or not np.all(np.isfinite(x)):
            raise InvalidArgument("x0", f"must be a finite array of shape ({4 * self.n},) (q, q̇, θ, θ̇)")
        k0 = round(float(t0) / self.dt)
        if not (k0 >= 0 and abs(k0 * self.dt - float(t0)) <= 1e-9 * max(self.dt, abs(t0))):
            raise InvalidArgument("t0", f"must be a multiple ≥ 0 of dt = {self.dt} s, got {t0!r}")
        self._x[:] = x
        self._run.state.counters[:] = 0
        self._run.state.counters[C_PERIOD] = k0
        self.status = "ok"
        self._sample(k0)
        return self._x[:self.n].copy()

    def _sample(self, k0: int) -> None:
        self._grid = _drivers._grid(self._run, self._chunk, k0)
        self._handle = _external._handle(self._run, self._grid)
        self._k0, self._i = k0, 0

    def step(self, tau: ArrayLike) -> FloatArray:
        """Hold ``tau`` (n,) [N·m] over one period; the link positions (n,) [rad] after it."""
        self._tau[:] = tau
        if self._i == self._chunk:
            self._sample(self._k0 + self._chunk)
        code = _external._plant_period(self._handle, self._i)
        self._i += 1
        if code != ST_OK and self.status == "ok":
            self.status = _drivers._status_text(self._run, code)
            self._run.state.counters[C_STATUS] = ST_OK  # keep stepping: the loop decides
        return self._x[:self.n].copy()

    def __repr__(self) -> str:
        return f"FlexjointPlant({self._run.robot.name!r}, n={self.n}, dt={self.dt:g}, t={self.t:g})"
