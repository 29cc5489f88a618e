"""``flexjoint simulate``: run one closed loop, write ``result.npz`` and ``metrics.json``.

The arguments are one :class:`~flexjoint.experiments.Case` (:func:`case_from_args`), run by the
case function every entry point runs (:func:`flexjoint.experiments.run_case`): what
``flexjoint simulate`` does, a sweep spec can do case by case. Defaults (resolved by the case
from the robot's name): the built-in physical two-link (``flexjoint.load()``), the paper's CSMC
(GPIO m = 5, ω_o = 40, ω_c = 9, λ = 2500), the paper scenario (Section 4), 50 s at dt = 0.1 ms, at
rest, ``log_every = 10``. Any robot other than the paper's arm (two-link, two-link-closed-form,
paper-printed) gets the gains of :func:`flexjoint.design.design` (``--gains auto``) and the arm
scenario (:func:`flexjoint.scenarios.arm_scenario`, 10 s, the URDF's effort limits) unless told
otherwise; ``--gains paper`` forces the paper's gains anywhere. Without ``--dt`` the design's gains run
at the design's own period (:func:`flexjoint.design.design_with_dt`: 1e-4 s when it carries
them, else the smaller one it proposes), said in one note on stderr; the warning that dt is
too coarse is for a ``--dt`` given. ``--scenario none`` is the
nominal scenario (a case calls it "nominal"; both words are accepted). Every option and the
output folder are checked before any work; the two files are written at the end as one set into
``--out`` (staged in a hidden folder, then moved into place; files of an earlier run there that
this one does not write are removed and reported):

``result.npz``
    :meth:`flexjoint.simulate.SimulationResult.to_npz` (load with ``SimulationResult.from_npz``).
``metrics.json``
    :meth:`flexjoint.metrics.RunMetrics.to_json` of the run (``iae``, ``itae`` per joint over the
    whole run, ``windows`` — the whole run and, for the paper scenario, Table 2's windows —,
    ``max_abs_error_last`` over the last second, ``chattering_index``, ``wall_time_s`` of the
    simulator, …) plus ``wall_time_total_s`` (the whole command), ``argv``, ``settings`` (with
    ``case_id``) and ``versions``.

Exit codes: 0 ok; 3 the run diverged or lost tracking (a message naming the time and the signal
goes to stderr; both files are still written with what was computed), or ran to the end without
tracking ("not tracking: joint …, |e| = … rad (motion … rad)": the error over the last second
exceeds the joint's motion, :func:`flexjoint.metrics.end_status`); 1 bad input (any option,
the robot, ``--out``, a log too large for memory), before anything is written; 2 another
flexjoint process is writing ``--out`` (its lock, :class:`flexjoint._io.OutputLock`, is held from
the end of the checks to the end of the command); 130 interrupted (SIGINT/SIGTERM; ``--out`` is
left as it was).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .. import _io, paper, rules
from ..errors import EXIT_OK, EXIT_RUN_FAILED, InvalidArgument
from ..gains import DISCRETIZATIONS
from ..metrics import NOT_TRACKING
from ..plant import PLANTS
from ..scenarios import SCENARIOS, STARTS
from ._compile import say_if_compiling
from ._robot_args import (add_robot_arguments, floats, nonnegative_float, nonnegative_int, positive_float,
                          positive_int, robot_errors)

#: Exit code of a run that diverged or lost tracking (:data:`flexjoint.errors.EXIT_RUN_FAILED`).
EXIT_DIVERGED = EXIT_RUN_FAILED
CONTROLLERS = tuple(paper.SCHEMES)


#: The files of a run's result set, in ``--out``.
OUTPUTS = ("result.npz", "metrics.json")
#: Each :class:`~flexjoint.experiments.Case` field → the option that sets it (for messages).
OPTIONS = {
    "robot": "--robot", "stiffness": "--stiffness", "motor_inertia": "--motor-inertia",
    "motor_damping": "--motor-damping", "lock": "--lock", "inertia": "--inertia",
    "gravity": "--gravity", "scheme": "--controller",
    "gains": "--gains", "order": "--order", "omega_o": "--omega-o", "omega_c": "--omega-c", "lam": "--lam",
    "anti_windup": "--anti-windup", "compensation": "--compensation", "eta": "--eta", "phi": "--phi",
    "discretization": "--discretization", "scenario": "--scenario", "variation": "--variation",
    "torque_limit": "--torque-limit", "amplitude": "--amplitude", "disturbance_scale": "--disturbance-scale",
    "start": "--start", "duration": "--duration", "dt": "--dt", "substeps": "--substeps", "plant": "--plant",
    "log_every": "--log-every", "quantization": "--quantization", "noise_std": "--noise", "seed": "--seed",
    "state_bound": "--state-bound", "compute_xi": "--no-xi", "windows": "--windows",
}
#: ``--gains`` and ``--scenario`` words → the Case's names ("auto" is the design; "none", the
#: older name of the scenario without disturbances, is "nominal").
GAINS_OF = {"auto": "design", "paper": "paper"}
SCENARIO_OF = {"none": "nominal"}


def _windows(text: str) -> list[tuple[float, float]]:
    """``"0:10,10:30"`` → [(0, 10), (10, 30)]: finite, 0 ≤ t0 < t1."""
    out = []
    for part in text.split(","):
        try:
            a, b = (float(v) for v in part.split(":"))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"windows are t0:t1 pairs [s] separated by commas (e.g. 0:10,10:30), got {text!r}") from None
        if not (np.isfinite(a) and np.isfinite(b) and 0 <= a < b):
            raise argparse.ArgumentTypeError(f"each window t0:t1 needs finite 0 ≤ t0 < t1 [s], got {part!r}")
        out.append((a, b))
    return out


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``simulate`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "simulate",
        help="run a closed loop, write result.npz and metrics.json",
        description=(
            "Simulate the sampled closed loop (plant RK4 + GPIO + control law, ZOH) and write "
            "DIR/result.npz (all logged signals) and DIR/metrics.json (IAE/ITAE per joint, max |e| "
            "over the last second, chattering index, wall time). A run that diverges exits with "
            f"code {EXIT_DIVERGED} after writing what was computed."
        ),
    )
    add_robot_arguments(p)
    p.add_argument("--controller", choices=CONTROLLERS, default="csmc",
                   help="csmc (paper, eqs. 12-13), adrc (eq. 22 on the ESO), smc, blsmc (default: csmc)")
    p.add_argument("--scenario", choices=(*SCENARIOS, *SCENARIO_OF), default=None,
                   help="paper: the paper's Section 4 test; arm: the same shapes sized to the arm (URDF limits, "
                        "efforts, gravity; flexjoint.scenarios.arm_scenario); nominal (or none): no disturbance, "
                        "nominal parameters (default: paper for the paper's two-link, arm for any other robot)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="T",
                   help="simulated time [s] (default 50; 10 for --scenario arm)")
    p.add_argument("--dt", type=positive_float, default=None,
                   help="sampling period [s] (default: 1e-4 with the paper's gains; with the design's gains, the "
                        "design's own: 1e-4 when it carries the gains, else the smaller period it proposes)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: ./simulate-<robot>-<controller>-<scenario>)")
    p.add_argument("--start", choices=STARTS, default="rest",
                   help="initial plant state: at rest at q_r(0), or on the reference (default: rest)")
    p.add_argument("--log-every", type=positive_int, default=10, metavar="K",
                   help="log every K-th control period (default 10)")
    p.add_argument("--discretization", choices=DISCRETIZATIONS, default="matched",
                   help="GPIO discretization (default: matched)")
    p.add_argument("--substeps", type=positive_int, default=1, help="RK4 steps per control period (default 1)")
    p.add_argument("--plant", choices=PLANTS, default="flexjoint",
                   help="the plant the controller drives: flexjoint's compiled RK4 of eq. (1) (default), or "
                        "MuJoCo's model of the same arm (rotor bodies, spring tendons; needs the mujoco "
                        "extra); --substeps then sets MuJoCo's steps per period")
    c = p.add_argument_group("controller and observer gains (default: the paper's on its two-link, the design elsewhere)")
    c.add_argument("--gains", choices=tuple(GAINS_OF), default=None,
                   help="auto: flexjoint.design.design from the robot's elastic modes; paper: ω_o = 40, ω_c = 9, "
                        "λ = 2500 (default: paper for two-link, two-link-closed-form, paper-printed; auto otherwise). "
                        "--omega-c/--omega-o/--lam override either")
    c.add_argument("--omega-c", type=positive_float, default=None, help="tracking bandwidth ω_c [rad/s], H from (s+ω_c)^4")
    c.add_argument("--omega-o", type=positive_float, default=None, help="observer bandwidth ω_o [rad/s]")
    c.add_argument("--order", type=positive_int, default=None, metavar="M",
                   help="GPIO order m (default 5; 1 (the ESO) for adrc)")
    c.add_argument("--lam", type=positive_float, default=None, help="CSMC gain λ [rad/s⁵]")
    c.add_argument("--anti-windup", choices=("none", "clamp"), default="none", help="CSMC anti-windup (default none)")
    c.add_argument("--compensation", choices=("none", "model"), default="none",
                   help="csmc/adrc beyond the paper: 'model' removes the nominal model's share −α0Γ̂ of ξ "
                        "(exact flatness map on the GPIO's estimates), so the GPIO estimates only the "
                        "mismatch and the disturbances (default none)")
    c.add_argument("--eta", type=positive_float, default=10.0, help="SMC/BLSMC switching gain η [rad/s⁴] (default 10)")
    c.add_argument("--phi", type=positive_float, default=0.5, help="BLSMC boundary layer φ [rad/s³] (default 0.5)")
    c.add_argument("--torque-limit", type=floats, default=None, metavar="TAU",
                   help="|τ| limit [N·m], scalar or per joint; 0 = unlimited (default: 100, or the URDF's effort "
                        "limits for --scenario arm)")
    s = p.add_argument_group("scenario and measurement")
    s.add_argument("--amplitude", type=floats, default=None,
                   help="reference amplitude [rad], scalar or per joint (default 1; the arm scenario: 10 %% of "
                        "each joint's range, at most 0.5 rad)")
    s.add_argument("--disturbance-scale", type=floats, default=1.0,
                   help="paper scenario: factor on d1, d2 (default 1; the other scenarios take only 1)")
    s.add_argument("--variation", choices=("auto", "paper", "relative", "none"), default="auto",
                   help="paper scenario's parameter variation; auto: 'paper' when it keeps K, J, masses "
                        "positive, else 'relative' (default auto; the other scenarios take only auto)")
    s.add_argument("--noise", type=nonnegative_float, default=0.0, metavar="STD", help="measurement noise std [rad] (default 0)")
    s.add_argument("--quantization", type=nonnegative_float, default=0.0, metavar="Q",
                   help="measurement quantization [rad] (default 0)")
    s.add_argument("--seed", type=nonnegative_int, default=0, help="noise seed (default 0)")
    s.add_argument("--state-bound", type=positive_float, default=1e6, help="stop when any |state| exceeds this (default 1e6)")
    s.add_argument("--windows", type=_windows, default=None, metavar="T0:T1,...",
                   help="IAE/ITAE windows [s] (default: the paper's 0:10,10:30,30:50 for --scenario paper)")
    s.add_argument("--no-xi", action="store_true", help="skip the post-run true ξ (reverse flatness map)")
    s.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None, help="progress bar on stderr")
    p.set_defaults(func=run)
    return p


def case_from_args(args: argparse.Namespace):
    """The :class:`~flexjoint.experiments.Case` the parsed arguments describe: every option of
    ``flexjoint simulate`` but ``--out`` and ``--progress`` is a case field. Defaults left open
    (``--scenario``, ``--gains``, ``--duration``, ``--torque-limit``, ``--amplitude``) are
    resolved by the case from the robot's name.

    Raises
    ------
    InvalidArgument, InvalidArgumentType
        Any value the case refuses, naming the option (:data:`OPTIONS`).
    """
    from ..experiments import Case  # lazy: the experiments package pulls in the simulator: not at start-up

    kw = dict(
        robot=args.robot or "two-link", stiffness=args.stiffness, motor_inertia=args.motor_inertia,
        motor_damping=args.motor_damping, lock=tuple(args.lock or ()), inertia=args.inertia,
        gravity=args.gravity,
        scheme=args.controller, gains=GAINS_OF.get(args.gains), order=args.order, omega_o=args.omega_o,
        omega_c=args.omega_c, lam=args.lam, anti_windup=args.anti_windup, compensation=args.compensation,
        eta=args.eta, phi=args.phi, discretization=args.discretization,
        scenario=SCENARIO_OF.get(args.scenario, args.scenario), variation=args.variation,
        torque_limit="auto" if args.torque_limit is None else args.torque_limit, amplitude=args.amplitude,
        disturbance_scale=args.disturbance_scale, start=args.start, duration=args.duration, dt=args.dt,
        substeps=args.substeps, plant=args.plant, log_every=args.log_every, quantization=args.quantization,
        noise_std=args.noise, seed=args.seed, state_bound=args.state_bound, compute_xi=not args.no_xi,
        windows=args.windows,
    )
    return Case.named(kw, OPTIONS)


def output_folder(args: argparse.Namespace, case, robot) -> Path:
    """--out, or the default name (the scenario as typed); checked before any work."""
    out = args.out or Path(f"simulate-{Path(str(robot.name)).name}-{case.scheme}-{args.scenario or case.scenario}")
    _io.check_output_dir(out, "--out", names=OUTPUTS)
    return Path(out)


def _fmt(values) -> str:
    if values is None:
        return "n/a"
    return "[" + ", ".join("null" if x is None else f"{x:.4g}" for x in values) + "]"


def _summary(case, robot, res, report: dict, written: list[Path]) -> None:
    span = ("" if report.get("t_start") is None
            else f"  over [{report['t_start']:g}, {report['t_end']:g}) s")
    print(f"{robot.name} / {case.scheme} / {case.scenario}: {res.t.size} samples, "
          f"simulator {report['wall_time_s']:.2f} s, total {report['wall_time_total_s']:.2f} s")
    print(f"  joints {', '.join(res.joint_names)}")
    print(f"  IAE  {_fmt(report.get('iae'))} rad·s   ITAE {_fmt(report.get('itae'))} rad·s²{span}")
    print(f"  max |e| last 1 s {_fmt(report.get('max_abs_error_last'))} rad   chattering "
          f"{_fmt(report.get('chattering_index'))} N·m/s")
    print(f"  wrote {', '.join(str(p) for p in written)}")


def _window_notes(args: argparse.Namespace, report: dict) -> list[str]:
    """Notes for the --windows the run does not reach (null metrics) or only partly covers."""
    if args.windows is None:
        return []
    wins = report.get("windows", [])
    outside = [f"{w['t0']:g}:{w['t1']:g}" for w in wins if not w.get("covered")]
    partly = [f"{w['t0']:g}:{w['t1']:g} ({w['covered']:g} of {w['t1'] - w['t0']:g} s)" for w in wins
              if w.get("covered") and w["covered"] < (w["t1"] - w["t0"]) * (1 - 1e-9)]
    span = f"[0, {report['t_end']:g}) s" if report.get("t_end") is not None else "(no samples)"
    notes = []
    if outside:
        notes.append(f"--windows {','.join(outside)} lie outside the run {span}: their IAE/ITAE "
                     "are null")
    if partly:
        notes.append(f"--windows {', '.join(partly)} reach past the run {span}: their IAE/ITAE "
                     "cover only the part the run reached ('covered' in metrics.json)")
    return notes


def _notes(setup) -> None:
    """The notes and warnings of a built run, worded for the command line: the design's dt when
    it chose one; the too-coarse warning only for a --dt the user gave."""
    if setup.variation_note is not None:
        why = setup.variation_note.replace("variation='paper'", "--variation paper")
        print(f"flexjoint simulate: note: {why}; using --variation relative", file=sys.stderr)
    d = setup.design
    if setup.dt_from_design:
        print(f"flexjoint simulate: note: dt = {setup.dt:g} s, the design's for ω_o = {d.omega_o:.4g} rad/s "
              f"(ω_o·dt = {d.omega_o_dt:.3g}; --dt sets another)", file=sys.stderr)
    elif d is not None and not d.dt_ok:
        print(f"flexjoint simulate: warning: --dt {setup.case.dt:g} s is too coarse for the design's ω_o = "
              f"{d.omega_o:.4g} rad/s (ω_o·dt = {d.omega_o_dt:.3g}); the design proposes --dt {d.dt_suggested:g}",
              file=sys.stderr)


def prepare(args: argparse.Namespace):
    """Every check before any work, in order: the options (as a case), the robot, the per-joint
    options, ``--out``, the log's memory; then the build. Returns ``(case, setup, out)``."""
    from ..experiments import build, robot_for  # lazy: the simulator's modules: not at start-up

    case = case_from_args(args)
    with robot_errors(case.robot, prog="flexjoint simulate"):
        robot = robot_for(case)
    case.check_robot(robot, OPTIONS)
    out = output_folder(args, case, robot)
    rules.check_log_memory(robot.n, case.order + 4, case.steps, case.log_every, duration_arg="--duration",
                           log_every_arg="--log-every")
    # checks done: the build and the run may compile the kernels
    say_if_compiling(starts=(case.start,), kinds=(robot.kernel_model.kind,))
    try:
        setup = build(case)
    except InvalidArgument as exc:  # a field the builder refuses: named as the option
        if exc.argument not in OPTIONS:
            raise
        raise InvalidArgument(OPTIONS[exc.argument], str(exc).split(": ", 1)[1]) from None
    _notes(setup)
    return case, setup, out


def run(args: argparse.Namespace) -> int:
    """Validate every option and the output folder, run the case
    (:func:`flexjoint.experiments.run_case`), compute its metrics, then write ``result.npz`` and
    ``metrics.json`` as one set; returns the exit code (0, or 3 when the run diverged or lost
    tracking; the set is still written)."""
    from ..experiments import case_metrics, result_json, run_case  # lazy: CLI start-up

    t_start = time.perf_counter()
    case, setup, out = prepare(args)
    with _io.OutputLock(out, "--out"):  # one writer per folder, from here to the end
        _, res = run_case(case, keep=True, progress=args.progress, setup=setup, errors="raise")
        report = result_json(res, case_metrics(case, res), wall_time_total_s=time.perf_counter() - t_start,
                             argv=list(sys.argv))  # the process's command line (the console script's, if run from it)
        with _io.ResultSet(out, argument="--out", kind="simulate") as rs:
            res.to_npz(rs.path("result.npz"))
            rs.write_json("metrics.json", report)
    for stale in rs.removed:
        print(f"flexjoint simulate: removed {stale} (a file of an earlier run in --out that this "
              "run does not write)", file=sys.stderr)
    for changed in rs.kept:
        print(f"flexjoint simulate: note: kept {changed}: an earlier run in --out wrote it, this "
              "run does not, and it was changed since", file=sys.stderr)
    for note in _window_notes(args, report):
        print(f"flexjoint simulate: note: {note}", file=sys.stderr)
    if not res.ok:
        whole = res.status.startswith(NOT_TRACKING)  # ran to the end, but does not track
        print(f"flexjoint simulate: {res.status}", file=sys.stderr)
        print(f"flexjoint simulate: wrote {', '.join(str(p) for p in rs.written)}"
              f"{'' if whole else ' (partial run)'}", file=sys.stderr)
        return EXIT_DIVERGED
    _summary(case, setup.robot, res, report, rs.written)
    return EXIT_OK
