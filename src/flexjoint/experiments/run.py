r"""One case, one way: :func:`build` turns a :class:`~flexjoint.experiments.case.Case` into
everything its run needs (a :class:`Setup`), and :func:`run_case` runs it — the case function of
``flexjoint simulate``, ``flexjoint sweep`` and ``flexjoint reproduce``.

``run_case`` returns one results row (and, on request, the full
:class:`~flexjoint.simulate.SimulationResult`, whose ``meta["settings"]`` is :attr:`Setup.settings`).
It is pure: the row depends only on the case (``wall_time_s`` aside), so every executor, in any
process, gives the same numbers. Robots are loaded once per process (a cache keyed by the case's
robot fields). A case that raises becomes a row with ``status = "error"`` and the message in
``error``; it never takes a sweep down. An interrupt is never a row: a SIGINT/SIGTERM received
while a case runs ends it with ``KeyboardInterrupt`` whatever exception it came out as
(:func:`flexjoint._io.interrupt_count`).

The row: ``case_id``, ``status``, ``error``, the metric columns of
:meth:`flexjoint.metrics.RunMetrics.row` (named by :mod:`flexjoint.columns`: ``iae_<w>_q<j>``,
``itae_…``, ``sat_…`` per window, ``max_abs_error_last_1s_q<j>``, ``max_abs_tau_cmd_q<j>``,
``chattering_q<j>``, ``t_end``) on the case's :attr:`~flexjoint.experiments.case.Case.metric_windows`,
and ``wall_time_s``.

How a case becomes a run (the drift fixes of the one builder are marked \*):

- the scenario: ``paper`` (:func:`flexjoint.scenarios.paper_scenario`, ``variation="auto"``
  decided by :func:`flexjoint.scenarios.paper_variation_problem`), ``nominal``, or ``arm``
  (:func:`flexjoint.scenarios.arm_scenario`, with the case's amplitude when given\*); the torque
  limit read by :func:`flexjoint.scenarios.torque_limit_of` (the arm scenario's default is the
  URDF's effort limits\*); constant parameter errors on top (true = nominal × scale);
- the gains: the case's (``gains="paper"``), or :func:`flexjoint.design.design` of the robot and
  the scenario with the case's given gains (``gains="design"``\*);
- the sampling period: the case's dt, or for an unset dt (design gains) the design's own
  (:func:`flexjoint.design.design_with_dt`: 0.1 ms when it carries the gains, else the design's
  ``dt_suggested``; :attr:`Setup.dt_from_design`);
- the law from :data:`flexjoint.paper.SCHEMES` with the case's compensation\*, its observer at the
  case's dt and discretization; the loop with the case's substeps, quantization\*, noise, seed and
  state bound.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .. import _io, paper, rules
from .. import scenarios as sc
from ..design import Design, design_with_dt
from ..errors import InvalidArgument, InvalidArgumentType
from ..loading import load
from ..metrics import RunMetrics, end_status
from ..signals import Constant, Scaled
from ..simulate import SimulationResult, simulate
from .case import Case, checked_dt, loader_lock

__all__ = ["Setup", "build", "run_case", "robot_for", "case_metrics", "result_json", "settings_of"]

_ROBOTS: dict[tuple, Any] = {}


def robot_for(case: Case):
    """The nominal robot of ``case`` (loaded once per process)."""
    key = case.robot_key()
    if key not in _ROBOTS:
        def one(v):  # one value broadcasts to every joint
            return v[0] if v is not None and len(v) == 1 else v

        source = None if case.robot == "two-link" else case.robot
        _ROBOTS[key] = load(source, stiffness=one(case.stiffness), motor_inertia=one(case.motor_inertia),
                            motor_damping=one(case.motor_damping), lock=loader_lock(case.lock),
                            gravity=case.gravity, inertia=case.inertia)
    return _ROBOTS[key]


@dataclass(frozen=True)
class Setup:
    """Everything a case's run needs, built by :func:`build`.

    Attributes
    ----------
    case : Case
    robot : FlexibleJointRobot
        The nominal robot.
    controller : flexjoint.controllers.Controller
    observer : flexjoint.observers.GPIO
    scenario : flexjoint.scenarios.Scenario
    design : flexjoint.design.Design or None
        With ``gains="design"``: the design whose gains the law uses (``design.dt_ok`` says
        whether dt can carry them).
    variation : str or None
        The paper scenario's variation as applied ("auto" resolved); None for none.
    variation_note : str or None
        Why "auto" chose "relative" (the paper's absolute variation would make a true K, J or
        mass non-positive).
    dt : float
        The sampling period [s] the run uses.
    dt_from_design : bool
        Whether ``dt`` is the design's (the case left it unset) rather than the case's.
    settings : dict
        The run's settings as ``metrics.json`` records them (JSON types).
    plant : flexjoint.plant.Plant or None
        The plant outside the loop (``plant="mujoco"``: a MuJoCoPlant of the scenario); None:
        flexjoint's own compiled plant.
    """

    case: Case
    robot: Any
    controller: Any
    observer: Any
    scenario: Any
    design: Design | None
    variation: str | None
    variation_note: str | None
    dt: float
    dt_from_design: bool
    settings: dict[str, Any]
    plant: Any = None


def _scaled(sig, nominal, scale: float):
    """A parameter signal times a constant error ``scale`` (nominal values when ``sig`` is None)."""
    if scale == 1.0:
        return sig
    return Constant(scale * np.asarray(nominal, float)) if sig is None else Scaled(sig, scale)


def _variation(case: Case, robot) -> tuple[str | None, str | None]:
    """The paper scenario's variation ("auto" decided on the robot) and, when "auto" had to fall
    back to "relative", why."""
    if case.variation != "auto":
        return case.variation, None
    problem = sc.paper_variation_problem(robot)
    return ("paper", None) if problem is None else ("relative", problem)


def _scenario(case: Case, robot):
    """(scenario, variation, variation_note, torque limit as applied)."""
    limit = sc.torque_limit_of(robot, case.torque_limit)
    common = dict(torque_limit=limit, duration=case.duration, dt=checked_dt(case.dt), start=case.start)
    variation = note = None
    if case.scenario == "paper":
        variation, note = _variation(case, robot)
        var = {"paper": "paper", "paper-no-dJ": "paper", "relative": "relative", "none": None}[variation]
        s = sc.paper_scenario(robot, amplitude=case.amplitude, disturbance_scale=case.disturbance_scale,
                              variation=var, **common)
        if variation == "paper-no-dJ":
            s = dataclasses.replace(s, motor_inertia=None)
        variation = None if variation == "none" else variation
    elif case.scenario == "nominal":
        s = sc.nominal_scenario(robot, amplitude=case.amplitude, **common)
    else:
        s = sc.arm_scenario(robot, amplitude=case.amplitude, **common)
        variation = f"relative {100 * sc.ARM_VARIATION:g} %"
    s = dataclasses.replace(
        s,
        stiffness=_scaled(s.stiffness, robot.K, case.stiffness_scale),
        motor_inertia=_scaled(s.motor_inertia, robot.J, case.motor_inertia_scale),
        mass_scale=_scaled(s.mass_scale, np.ones(int(robot.links.n_bodies)), case.mass_scale),
    )
    return s, variation, note, limit


def _gains(case: Case, robot, scenario) -> tuple[dict[str, float], Design | None]:
    """ω_o, ω_c, λ: the case's (paper), or the design's for this robot and scenario with the
    case's given gains evaluated instead of chosen, at the case's dt or (unset) the design's own
    (``Design.dt``)."""
    if case.gains == "paper":
        return {"omega_o": case.omega_o, "omega_c": case.omega_c, "lam": case.lam}, None
    d = design_with_dt(robot, scheme="adrc" if case.scheme == "adrc" else "csmc", order=case.order, dt=case.dt,
               scenario=scenario, discretization=case.discretization,
               compensation=None if case.compensation == "none" else case.compensation,
               omega_o=case.omega_o, omega_c=case.omega_c, lam=case.lam)
    lam = d.lam if d.lam is not None else (float(paper.GAINS["lam"]) if case.lam is None else case.lam)
    return {"omega_o": d.omega_o, "omega_c": d.omega_c, "lam": lam}, d


def _beyond_paper(design_: Design | None) -> dict[str, Any]:
    """The law's ξ̂ lead and GPIO start: the design's R6 and R7 with the design's gains, the
    paper's (no lead, zero start) with the paper's."""
    if design_ is None:
        return {"disturbance_lead": 0.0, "observer_start": "zero"}
    return {"disturbance_lead": design_.disturbance_lead, "observer_start": design_.observer_start}


def settings_of(case: Case, robot, scenario, gains: Mapping[str, float], design_: Design | None,
                variation: str | None, limit: Any, dt: float | None = None) -> dict[str, Any]:
    """The settings ``metrics.json`` records for a run (JSON types): what ran, resolved (``dt``:
    the period used, default the case's; ``dt_from``: "design" when the case left it to the
    design, else "case")."""
    dt_used = case.dt if dt is None else dt
    return _io.sanitize({
        "robot": robot.name, "source": case.robot, "lock": list(case.lock), "controller": case.scheme,
        "gains": case.gains, "observer_order": case.order,
        "discretization": case.discretization, "omega_c": gains["omega_c"], "omega_o": gains["omega_o"],
        "lam": gains["lam"], "anti_windup": case.anti_windup, "compensation": case.compensation,
        **_beyond_paper(design_),
        "eta": case.eta, "phi": case.phi, "torque_limit": limit, "scenario": case.scenario,
        "variation": variation, "amplitude": case.amplitude, "disturbance_scale": case.disturbance_scale,
        "duration": scenario.duration, "dt": dt_used,
        "dt_from": "design" if case.dt is None else "case", "start": case.start, "log_every": case.log_every,
        "substeps": case.substeps, "noise": case.noise_std, "quantization": case.quantization,
        "seed": case.seed, "state_bound": case.state_bound, "K": robot.K.tolist(), "J": robot.J.tolist(),
        "B": robot.B.tolist(), "design": None if design_ is None else design_.to_dict(),
        "plant": case.plant, "compute_xi": case.compute_xi, "case_id": case.case_id,
    })


def build(case: Case) -> Setup:
    """Everything the run of ``case`` needs: robot, controller, observer, scenario, design,
    settings. Validates first: the per-joint fields against the robot
    (:meth:`Case.check_robot`) and the log's size (:func:`flexjoint.rules.check_log_memory`).

    Raises
    ------
    InvalidArgumentType
        ``case`` is not a Case.
    InvalidArgument
        A per-joint field of the wrong length, a log that cannot fit in memory, a robot that
        cannot be loaded (the loader's errors), the paper's absolute variation on a robot it
        makes non-physical.
    """
    if not isinstance(case, Case):
        raise InvalidArgumentType("case", f"expected a flexjoint.experiments.Case, got {type(case).__name__}")
    robot = robot_for(case)
    case.check_robot(robot)
    rules.check_log_memory(robot.n, case.order + 4, case.steps, case.log_every)
    scenario, variation, note, limit = _scenario(case, robot)
    gains, d = _gains(case, robot, scenario)
    dt = case.dt if case.dt is not None else d.dt
    if case.dt is None:  # the design's period: the run's length and log counted at it
        scenario = dataclasses.replace(scenario, dt=dt)
        steps = rules.periods(case.duration, dt, dt_arg="dt (the design's)")
        rules.check_log_memory(robot.n, case.order + 4, steps, case.log_every)
    controller = paper.scheme(case.scheme).controller(
        robot.n, omega_o=gains["omega_o"], omega_c=gains["omega_c"], order=case.order, lam=gains["lam"],
        anti_windup=case.anti_windup, eta=case.eta, phi=case.phi,
        compensation=None if case.compensation == "none" else case.compensation, **_beyond_paper(d))
    observer = controller.make_observer(robot.n, dt, case.discretization)
    return Setup(case, robot, controller, observer, scenario, d, variation, note, dt, case.dt is None,
                 settings_of(case, robot, scenario, gains, d, variation, limit, dt),
                 _plant_of(case, robot, scenario, dt))


def _plant_of(case: Case, robot, scenario, dt: float):
    """The plant outside the loop of ``case`` (built here, so a robot MuJoCo cannot model is
    refused before any work), or None for flexjoint's own."""
    if case.plant == "flexjoint":
        return None
    from ..mujoco import MuJoCoPlant  # lazy: the optional mujoco extra, only for a case that runs it

    try:
        return MuJoCoPlant(robot, scenario, dt=dt, substeps=case.substeps)
    except InvalidArgument as exc:
        if exc.argument != "robot":
            raise
        raise InvalidArgument("plant", f"'mujoco' cannot model this robot: {str(exc).split(': ', 1)[1]}") from None


def case_metrics(case: Case, result: SimulationResult) -> RunMetrics:
    """The metrics of a case's run, on its :attr:`~Case.metric_windows`; ``metrics.json`` lists
    the case's windows when it names them, else Table 2's (those the run reaches) for the paper
    scenario, else the whole run — as ``flexjoint simulate`` always has."""
    listed = "all" if case.windows is not None else "reached" if case.scenario == "paper" else "run"
    return RunMetrics.compute(result, case.metric_windows, listed=listed)


def result_json(result: SimulationResult, metrics: RunMetrics, **extra: Any) -> dict[str, Any]:
    """The ``metrics.json`` of a case's run: the metrics (:meth:`RunMetrics.to_json`), then
    ``extra`` (``flexjoint simulate``: ``wall_time_total_s``, ``argv``), the settings
    (``result.meta["settings"]``), the versions and the files of the set."""
    return {**metrics.to_json(), **extra, "settings": _io.sanitize(result.meta.get("settings")),
            "versions": _io.versions(), "files": {"result": "result.npz"}}


def run_case(case: Case, keep: bool = False, *, progress: bool | None = False, setup: Setup | None = None,
             errors: str = "row") -> dict[str, Any] | tuple[dict[str, Any], Any]:
    """Simulate one case; returns its row (and the SimulationResult when ``keep``).

    Parameters
    ----------
    case : Case
    keep : bool
        Return ``(row, result)`` (the result None when the case raised).
    progress : bool, optional
        The simulator's progress bar (None: when stderr is a terminal).
    setup : Setup, optional
        ``build(case)`` when the caller already built it (``flexjoint simulate`` builds first, to
        check and to warn before the run).
    errors : {"row", "raise"}
        A case that raises becomes an error row ("row", for sweeps), or the exception goes to the
        caller ("raise", for ``flexjoint simulate``).

    Returns
    -------
    dict or (dict, SimulationResult or None)
        The row: ``case_id``, ``status`` (the simulator's "ok" / "diverged at …" /
        "tracking lost at …", "not tracking: …" for a finished run whose error over the last
        second exceeds a joint's motion (:func:`flexjoint.metrics.end_status`), or "error" when
        building or running the case raised), ``error`` (the exception, or ""),
        the metric columns and ``wall_time_s`` (build + simulation + metrics, in this process).
    """
    if errors not in ("row", "raise"):
        raise InvalidArgument("errors", f"must be 'row' or 'raise', got {errors!r}")
    if setup is not None and setup.case != case:
        raise InvalidArgument("setup", "was built for another case")
    t0 = time.perf_counter()
    row: dict[str, Any] = {"case_id": case.case_id if isinstance(case, Case) else ""}
    result = None
    interrupts = _io.interrupt_count()
    try:
        s = setup if setup is not None else build(case)
        result = simulate(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt, start=case.start,
                          substeps=case.substeps if s.plant is None else 1, plant=s.plant,
                          log_every=case.log_every, noise_std=case.noise_std,
                          quantization=case.quantization, seed=case.seed, state_bound=case.state_bound,
                          on_divergence="stop", progress=progress, compute_xi=case.compute_xi)
        result.meta["settings"] = s.settings
        result.status = end_status(result)  # "not tracking" is judged on the finished run
        row.update(status=result.status, error="")
        row.update(case_metrics(case, result).row())
    except Exception as exc:  # a failed case is a row, not a crashed sweep
        if errors == "raise":
            raise
        if _io.interrupt_count() != interrupts or _io.caused_by_interrupt(exc):
            # SIGINT/SIGTERM during the case, come out as another exception (a SystemError of a
            # compiled call, an error a library wrapped it in): an interrupt, never a row
            raise KeyboardInterrupt(f"interrupted during case {row['case_id']}") from exc
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
        row.update(status="error", error=f"{type(exc).__name__}: {exc}{where}")
        result = None
    row["wall_time_s"] = time.perf_counter() - t0
    return (row, result) if keep else row
