"""The case function: :func:`run_case` turns a :class:`~flexjoint.experiments.case.Case` into one
results row (and, on request, the full :class:`~flexjoint.simulate.SimulationResult`).

It is pure: the row depends only on the case (``wall_time_s`` aside), so every executor, in any
process, gives the same numbers. Robots are loaded once per process (a cache keyed by the
case's robot fields). A case that raises becomes a row with ``status = "error"`` and the message
in ``error``; it never takes the sweep down.

Metric columns (joints named q1…qn, windows ``[t0, t1)`` written ``{t0:g}_{t1:g}``):

``iae_<w>_q<j>``, ``itae_<w>_q<j>``
    ∫|e| dt [rad·s] and ∫(t − t0)|e| dt [rad·s²], rectangle rule on the logged samples
    (:func:`flexjoint.metrics.integrate_abs_error`); NaN for a window the run does not reach.
``sat_<w>_q<j>``
    Share of the window's samples where the torque saturated (τ_cmd ≠ τ).
``max_abs_error_last_1s_q<j>``
    max |e| [rad] over the last second of the run.
``max_abs_tau_cmd_q<j>``, ``chattering_q<j>``
    max |τ_cmd| [N·m]; total variation of the applied torque per second [N·m/s] on the logged
    samples (:func:`flexjoint.metrics.chattering`).
``t_end``
    Simulated time reached [s] (less than ``duration`` when the run stopped early).
"""

from __future__ import annotations

import dataclasses
import inspect
import time
import traceback
from typing import Any

import numpy as np

from .. import paper
from ..errors import InvalidArgument
from .case import Case

__all__ = ["run_case", "robot_for", "build", "metric_columns", "window_label", "column"]

_ROBOTS: dict[tuple, Any] = {}


def robot_for(case: Case):
    """The nominal robot of ``case`` (loaded once per process)."""
    key = case.robot_key()
    if key not in _ROBOTS:
        from ..loading import load

        def one(v):  # one value broadcasts to every joint
            return v[0] if v is not None and len(v) == 1 else v

        source = None if case.robot == "two-link" else case.robot
        _ROBOTS[key] = load(source, stiffness=one(case.stiffness), motor_inertia=one(case.motor_inertia),
                            motor_damping=one(case.motor_damping), lock=case.lock, gravity=case.gravity)
    return _ROBOTS[key]


def window_label(w: tuple[float, float]) -> str:
    """``(0.0, 10.0)`` → ``"0_10"``."""
    return f"{w[0]:g}_{w[1]:g}"


def column(metric: str, j: int, window: tuple[float, float] | None = None) -> str:
    """Column name of ``metric`` for joint index ``j`` (0-based), e.g. ``iae_0_10_q1``."""
    return f"{metric}_{window_label(window)}_q{j + 1}" if window is not None else f"{metric}_q{j + 1}"


def metric_columns(case: Case, n: int) -> list[str]:
    """The metric columns of a case on an ``n``-joint robot, in table order."""
    cols = []
    for w in case.metric_windows:
        for metric in ("iae", "itae", "sat"):
            cols += [column(metric, j, w) for j in range(n)]
    for metric in ("max_abs_error_last_1s", "max_abs_tau_cmd", "chattering"):
        cols += [column(metric, j) for j in range(n)]
    return cols + ["t_end"]


def _scale(sig, nominal, scale: float, Constant, Scaled):
    if scale == 1.0:
        return sig
    return Constant(scale * np.asarray(nominal, float)) if sig is None else Scaled(sig, scale)


def _scenario(case: Case, robot):
    from .. import scenarios as sc
    from ..signals import Constant, Scaled

    common = dict(torque_limit=case.torque_limit, duration=case.duration, dt=case.dt, start=case.start)
    if case.scenario == "paper":
        var = {"paper": "paper", "paper-no-dJ": "paper", "relative": "relative", "none": None}[case.variation]
        s = sc.paper_scenario(robot, amplitude=case.amplitude, disturbance_scale=case.disturbance_scale,
                              variation=var, **common)
        if case.variation == "paper-no-dJ":
            s = dataclasses.replace(s, motor_inertia=None)
    elif case.scenario == "nominal":
        s = sc.nominal_scenario(robot, amplitude=case.amplitude, **common)
    else:
        arm = getattr(sc, "arm_scenario", None)
        if arm is None:
            raise InvalidArgument("scenario", "'arm' needs flexjoint.scenarios.arm_scenario, which this "
                                              "installation does not have yet; use 'paper' or 'nominal'")
        accepted = inspect.signature(arm).parameters
        s = arm(robot, **{k: v for k, v in {**common, "amplitude": case.amplitude}.items() if k in accepted})
    nb = int(robot.links.n_bodies)
    return dataclasses.replace(
        s,
        stiffness=_scale(s.stiffness, robot.K, case.stiffness_scale, Constant, Scaled),
        motor_inertia=_scale(s.motor_inertia, robot.J, case.motor_inertia_scale, Constant, Scaled),
        mass_scale=_scale(s.mass_scale, np.ones(nb), case.mass_scale, Constant, Scaled),
    )


def build(case: Case):
    """(robot, controller, observer, scenario) of a case."""
    robot = robot_for(case)
    ctl = paper.scheme(case.scheme).controller(
        robot.n, omega_o=case.omega_o, omega_c=case.omega_c, order=case.order, lam=case.lam,
        anti_windup=case.anti_windup, eta=case.eta, phi=case.phi)
    obs = ctl.make_observer(robot.n, case.dt, case.discretization)
    return robot, ctl, obs, _scenario(case, robot)


def _metrics(case: Case, res) -> dict[str, float]:
    from .. import metrics as mt

    n = res.n
    row: dict[str, float] = {}
    t = np.asarray(res.t, float)
    period = mt.sample_period(res) if t.size else case.dt * case.log_every
    for w in case.metric_windows:
        t0, t1 = w
        if t.size:
            i, it, cov = mt.integrate_abs_error(t, res.error, t0, t1, period=period)
        ok = t.size > 0 and cov > 1e-9 * (t1 - t0)  # a window past the run's end is covered only to rounding
        m = (t >= t0) & (t < t1)
        sat = np.mean(res.tau_cmd[m] != res.tau[m], axis=0) if np.any(m) else np.full(n, np.nan)
        for j in range(n):
            row[column("iae", j, w)] = float(i[j]) if ok else np.nan
            row[column("itae", j, w)] = float(it[j]) if ok else np.nan
            row[column("sat", j, w)] = float(sat[j])
    empty = np.full(n, np.nan)
    last = mt.max_abs_error(res, 1.0) if t.size else empty
    taumax = np.max(np.abs(res.tau_cmd), axis=0) if t.size else empty
    chat = mt.chattering(res) if t.size else empty
    for j in range(n):
        row[column("max_abs_error_last_1s", j)] = float(last[j])
        row[column("max_abs_tau_cmd", j)] = float(taumax[j])
        row[column("chattering", j)] = float(chat[j])
    row["t_end"] = float(t[-1] + period) if t.size else 0.0
    return row


def run_case(case: Case, keep: bool = False) -> dict[str, Any] | tuple[dict[str, Any], Any]:
    """Simulate one case; returns its row (and the SimulationResult when ``keep``).

    The row holds ``case_id``, ``status`` (the simulator's "ok" / "diverged at …" / …, or "error"
    when building or running the case raised), ``error`` (the exception, or ""), the metric
    columns of the module docstring and ``wall_time_s`` (build + simulation + metrics, in this
    process). Never raises for a bad case.
    """
    from ..simulate import simulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"case_id": case.case_id}
    result = None
    try:
        robot, ctl, obs, sc = build(case)
        result = simulate(robot, ctl, sc, observer=obs, log_every=case.log_every, noise_std=case.noise_std,
                          seed=case.seed, progress=False)
        row.update(status=result.status, error="")
        row.update(_metrics(case, result))
    except Exception as exc:  # a failed case is a row, not a crashed sweep
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
        row.update(status="error", error=f"{type(exc).__name__}: {exc}{where}")
        result = None
    row["wall_time_s"] = time.perf_counter() - t0
    return (row, result) if keep else row
