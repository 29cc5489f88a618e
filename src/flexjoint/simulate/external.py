"""A plant outside the compiled loop: ``simulate(plant=…)`` and :mod:`flexjoint.control_loop`.

The loop's structures go behind a one-element typed list (a "handle"), so that one period costs
one dispatch from Python (unboxing the structures themselves, about a hundred arrays, costs tens
of µs a call; :class:`flexjoint.control_loop.ControlLoop` goes further, with the structures in
two flat buffers: :mod:`flexjoint.simulate.flat`). The controller's steps of a period are the
loop's own phases (``PH_CONTROL`` of
:func:`flexjoint.simulate.loop._run_periods`), then the plant outside steps under the applied
torque and the loop checks the state it reports; flexjoint's own plant alone is the loop's
``PH_PLANT | PH_END`` on structures whose controller fields are zeros (:func:`_plant_run`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.typed import List as _TypedList

from .. import _kernels as _k
from .. import controllers as _ctl
from ..errors import InvalidArgument, InvalidArgumentType
from ..plant import Plant
from .loop import PH_CONTROL, PH_END, PH_PLANT, _run_periods, _state_status
from .prepare import _Options, _Run, private_kernel_model
from .structures import (C_PERIOD, C_ROW, ST_OK, LoopLog, LoopModel, LoopState,
                         SignalGrid, workspace)

__all__ = ["ring_log"]


def _handle(run: _Run, grid: SignalGrid) -> _TypedList:
    """The structures of ``run`` with the chunk's ``grid`` as one compiled-side object (built by
    cached compiled code: :func:`flexjoint._kernels.typed_list`)."""
    return _k.typed_list([(run.model, run.state, run.log, grid, run.ws)])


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
def _plant_period(handle, i):
    """The plant's RK4 period ``i`` of the chunk under the held ``ws.tau`` (``PH_PLANT`` and
    ``PH_END``: the period count and the state check); the status."""
    model, state, log, grid, ws = handle[0]
    return _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_PLANT | PH_END))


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
    opts = _Options(int(substeps), 1, 0.0, 0.0, float(state_bound), None, "stop", 5000, False)
    km = private_kernel_model(robot)
    z3 = np.zeros((3, n))
    model = LoopModel(km, km, np.array(robot.K, dtype=float), np.array(robot.J, dtype=float),
                      np.array(robot.B, dtype=float), np.zeros((n, 4, 4)), np.zeros((n, 4, 2)), 0,
                      np.zeros((_ctl.N_PARAMS, n)), False, z3, z3.copy(), np.zeros((3, nb)),
                      np.full(n, np.inf), float(dt), int(substeps), float(state_bound),
                      np.full(n, np.inf), 0.0, 1, False)
    state = LoopState(np.zeros(4 * n), np.zeros((n, 4)), np.zeros((1, n)), np.zeros(n),
                      np.zeros(n), np.zeros(4, np.int64), np.zeros(1))
    return _Run(robot, None, scenario, None, model, state, ring_log(n, 4), workspace(n, nb, 4), 0,
                np.zeros(4 * n), np.random.default_rng(0), 0, opts)


def ring_log(n: int, nz: int) -> LoopLog:
    """A one-row log (a loop that keeps only its latest period)."""
    return LoopLog(np.zeros(1), np.zeros((1, 4 * n)), np.zeros((1, n)), np.zeros((1, n)),
                   np.zeros((1, n, nz)), np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n)))
