"""The drivers: :func:`simulate` (one run) and :func:`simulate_many` (an ensemble), their one
chunk loop (signals sampled ahead on a helper thread, progress, stops), and the result of a run.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

import numpy as np

from .. import _kernels as _k
from .. import _warmup
from .. import controllers as _ctl
from .. import flatness as _flat
from ..errors import InvalidArgument, InvalidArgumentType
from .external import _check_plant, _reset_plant, _run_external
from .loop import _run_chunk, _run_chunk_python, _run_chunks_parallel
from .prepare import Member, _options, _prepare, _Run, _check_robot
from .result import SimulationResult
from .structures import (C_JOINT, C_PERIOD, C_ROW, ST_NOMINAL_MASS, ST_NONFINITE, ST_OK,
                         ST_TRACKING, SignalGrid)

__all__ = ["SimulationDiverged", "simulate", "simulate_many"]


class SimulationDiverged(RuntimeError):
    """Raised (only with ``on_divergence="raise"``) when a run stops early (diverged or tracking
    lost)."""


# ----------------------------------------------------------------------------------------------
# signals of a chunk, status, result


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
    th = (dt / (2 * sub)) * np.arange(2 * sub * k0, 2 * sub * (k0 + length) + 1)
    ref = _reference(run, length, k0)
    s = run.scenario.sample(th, run.robot, reference=False, plant=True, d1_order=0)
    c = np.ascontiguousarray
    return SignalGrid(ref, c(s.stiffness, dtype=float), c(s.motor_inertia, dtype=float),
                      c(s.mass_scale, dtype=float), c(s.d1_jets[0], dtype=float), c(s.d2, dtype=float),
                      _noise(run, length, n))


def _reference(run: _Run, length: int, k0: int, out: np.ndarray | None = None) -> np.ndarray:
    """The reference jets q_r … q_r⁗ (length, 5, n) of the ``length`` periods from period ``k0``
    (what the controller reads of a grid; :class:`flexjoint.control_loop.ControlLoop` samples
    only this and the noise), into ``out`` when given (one copy instead of two)."""
    tk = run.model.dt * np.arange(k0, k0 + length)  # exact multiples, independent of the chunk size
    ref = np.moveaxis(run.scenario.sample(tk, run.robot, reference=True, plant=False).reference_jets, 0, 1)
    if out is None:
        return np.ascontiguousarray(ref, dtype=float)
    np.copyto(out, ref)
    return out


def _noise(run: _Run, length: int, n: int) -> np.ndarray:
    """The measurement noise of the next ``length`` periods (the run's own seeded stream)."""
    if run.opts.noise_std > 0:
        return run.rng.normal(0.0, run.opts.noise_std, (length, n))
    return np.zeros((length, n))


def _empty_grid(run: _Run) -> SignalGrid:
    """A grid of no periods (a member with nothing to run in this chunk)."""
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
    # A run that filled its log hands the log's arrays over (nothing else holds them once the run
    # ends); one that stopped early copies its rows, so the result does not keep the unused
    # tail. The state's columns are copied either way (contiguous arrays: a column view would be
    # another type for compiled code that reads a result).
    full = rows == log.t.shape[0]

    def own(a: np.ndarray) -> np.ndarray:
        return a if full else a[sl].copy()

    t_log = own(log.t)
    X = log.x[sl]
    true_jets = np.full((rows, 5, n), np.nan)
    xi = np.full((rows, n), np.nan)
    if rows:
        kept = np.concatenate(run.ref_rows) if run.ref_rows else None
        if kept is not None and kept.shape[0] == rows:  # what the loop read, at the logged periods
            ref_log = kept
        else:
            smp = scenario.sample(t_log, robot, plant=False)
            ref_log = np.ascontiguousarray(np.moveaxis(smp.reference_jets, 0, 1))
        # rows with a non-finite state or torque (the last rows of a diverged run) keep NaN
        fin = (np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(log.tau[sl]), axis=1)
               if run.opts.compute_xi else None)
        if run.opts.compute_xi and fin.any():
            _warmup.wait_for("reverse")  # a first run: the helper compiling the reverse map is ahead
            smp = scenario.sample(t_log, robot, reference=False, plant=False)  # d1's jets, d2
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
        dtheta=X[:, 3 * n:].copy(), tau_cmd=own(log.tau_cmd), tau=own(log.tau),
        ref=ref_log, estimates=own(log.z), S=own(log.S), tau_v=own(log.tau_v),
        true_jets=true_jets, xi=xi, joint_names=tuple(robot.joint_names), status=run.status,
        meta=meta, torque_variation=own(log.variation),
        torque_variation_end=run.state.variation.copy(),
    )


def _progress_bar(progress, duration, total, label):
    """A tqdm bar of ``total`` periods, or None (default: runs over 5 s on a terminal)."""
    if progress is None:
        progress = duration > 5.0 and sys.stderr.isatty()
    if not progress:
        return None
    from tqdm import tqdm  # lazy: its import (start-up time) only when a bar is shown

    return tqdm(total=total, desc=label, unit="step", unit_scale=True, leave=False)


# ----------------------------------------------------------------------------------------------
# the chunk loop both drivers run


def _sample(runs: list[_Run], starts: dict[int, int], chunk: int) -> dict[int, SignalGrid]:
    """Each listed run's grid for the chunk from its period ``starts[b]`` (none past its end);
    runs of one scenario at the same periods share its signal arrays (a Monte-Carlo over seeds or
    controllers samples the scenario once per chunk)."""
    grids: dict[int, SignalGrid] = {}
    first: dict[tuple, SignalGrid] = {}
    for b, k in starts.items():
        r = runs[b]
        if k >= r.steps:
            continue
        length = min(chunk, r.steps - k)
        key = (id(r.scenario), k, length, r.model.dt, r.model.substeps)
        grids[b] = _grid(r, length, k, like=first.get(key))
        first.setdefault(key, grids[b])
    return grids


def _period(run: _Run) -> int:
    return int(run.state.counters[C_PERIOD])


def _keep_logged_reference(run: _Run, grid: SignalGrid, k0: int) -> None:
    """Keep the reference jets of the periods of the chunk from period ``k0`` that the loop
    logged (every ``log_every``-th, up to where it got): the result's ``ref`` without sampling
    the scenario again. The same bits as sampling it at the logged times (the same times
    ``k dt``; the built-in signals' values do not depend on the batch they are evaluated in), and
    for any signal what the controller was given."""
    every = run.model.log_every
    first = -(-k0 // every) * every
    run.ref_rows.append(grid.reference[np.arange(first, _period(run), every) - k0])


def _chunk_loop(runs: list[_Run], chunk: int,
                advance: Callable[[dict[int, SignalGrid]], dict[int, int]], prefetch: bool,
                bar) -> None:
    """Run ``runs`` chunk by chunk to their ends or until they stop.

    Each chunk: the grids of the runs still running (sampled in chunk order, so the noise is the
    same whatever the threading), ``advance(grids)`` → each run's status code, the progress bar.
    With ``prefetch`` the next chunk's grids are sampled on a helper thread while ``advance``
    runs with the GIL released (a run that stops leaves its grid unused). Closes ``bar``.
    """
    pool = ThreadPoolExecutor(1) if prefetch else None
    try:
        upcoming = None
        while True:
            starts = {b: _period(r) for b, r in enumerate(runs)
                      if r.code == ST_OK and _period(r) < r.steps}
            if not starts:
                break
            before = sum(_period(r) for r in runs)
            grids = _sample(runs, starts, chunk) if upcoming is None else upcoming.result()
            grids = {b: g for b, g in grids.items() if b in starts}
            after = {b: k + grids[b].reference.shape[0] for b, k in starts.items()}
            upcoming = (pool.submit(_sample, runs, after, chunk)
                        if pool is not None and any(k < runs[b].steps for b, k in after.items())
                        else None)
            for b, code in advance(grids).items():
                _keep_logged_reference(runs[b], grids[b], starts[b])
                if code != ST_OK:
                    runs[b].code, runs[b].status = code, _status_text(runs[b], code)
            if bar is not None:
                bar.update(sum(_period(r) for r in runs) - before)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()


def _advance_run(run: _Run, grid: SignalGrid) -> int:
    """Run the next chunk of one run (compiled or Python law) on its ``grid``; the status."""
    if run.model.law == _ctl.LAW_PYTHON:
        return _run_chunk_python(run.controller, run.model, run.state, run.log, grid, run.ws)
    return _run_chunk(run.model, run.state, run.log, grid, run.ws)


# ----------------------------------------------------------------------------------------------
# the drivers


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
    # helper thread meanwhile (a Python law or a plant outside the loop holds the GIL: nothing
    # to overlap)
    prefetch = run.model.law != _ctl.LAW_PYTHON and run.steps > opts.chunk and plant is None

    def advance(grids: dict[int, SignalGrid]) -> dict[int, int]:
        """The run's next chunk, against its own compiled plant or the plant given."""
        if plant is None:
            return {b: _advance_run(run, g) for b, g in grids.items()}
        return {b: _run_external(run, plant, g) for b, g in grids.items()}

    _chunk_loop([run], opts.chunk, advance, prefetch, bar)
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
    opts = _options(substeps, log_every, noise_std, quantization, state_bound, tracking_bound,
                    on_divergence, chunk, compute_xi, progress)
    runs = _member_runs(robot, members, opts)
    bar = _progress_bar(progress, max(r.steps * r.model.dt for r in runs), sum(r.steps for r in runs),
                        f"simulate_many {robot.name} ×{len(runs)}")
    models, states, logs, workspaces = (_k.typed_list([getattr(r, a) for r in runs])
                                        for a in ("model", "state", "log", "ws"))
    statuses = np.zeros(len(runs), np.int64)

    def advance(grids: dict[int, SignalGrid]) -> dict[int, int]:
        """One chunk of every member in one compiled call (members over the cores)."""
        chunk_grids = _k.typed_list([grids[b] if b in grids else _empty_grid(r)
                                  for b, r in enumerate(runs)])
        _k.interruptible(_run_chunks_parallel, models, states, logs, chunk_grids, workspaces,
                         statuses)
        return {b: int(statuses[b]) for b in grids}

    _chunk_loop(runs, opts.chunk, advance, True, bar)
    wall = time.perf_counter() - t_wall
    results = [_finish(r, wall) for r in runs]
    if opts.on_divergence == "raise" and any(not res.ok for res in results):
        bad = next(b for b, res in enumerate(results) if not res.ok)
        raise SimulationDiverged(f"members[{bad}]: {results[bad].status}")
    return results


def _member_runs(robot, members, opts) -> list[_Run]:
    """Validate an ensemble's members and prepare each one's run (argument names
    ``members[b].…``)."""
    if isinstance(members, Member) or not hasattr(members, "__iter__"):
        raise InvalidArgumentType("members", "must be a sequence of simulate.Member, got "
                                  f"{type(members).__name__}")
    members = list(members)
    if not members:
        raise InvalidArgument("members", "is empty; give at least one simulate.Member")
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
    return runs
