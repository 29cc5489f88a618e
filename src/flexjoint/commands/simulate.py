"""``flexjoint simulate``: run one closed loop, write ``result.npz`` and ``metrics.json``.

Defaults: the built-in physical two-link (``flexjoint.load()``), the paper's CSMC (GPIO m = 5,
ω_o = 40, ω_c = 9, λ = 2500), the paper scenario (Section 4), 50 s at dt = 0.1 ms, at rest,
``log_every = 10``. Any robot other than the paper's arm (two-link, two-link-closed-form,
paper-printed) gets the gains of :func:`flexjoint.design.design` (``--gains auto``) and the arm
scenario (:func:`flexjoint.scenarios.arm_scenario`, 10 s) unless told otherwise; ``--gains paper``
forces the paper's gains anywhere. Every option and the output folder are checked before any work; the two files are written
at the end as one set into ``--out`` (staged in a hidden folder, then moved into place; files
of an earlier run there that this one does not write are removed and reported):

``result.npz``
    :meth:`flexjoint.simulate.SimulationResult.to_npz` (load with ``SimulationResult.from_npz``).
``metrics.json``
    :func:`flexjoint.metrics.metrics` of the run (``iae``, ``itae`` per joint over the whole
    run, ``windows`` — the whole run and, for the paper scenario, Table 2's windows —,
    ``max_abs_error_last`` over the last second, ``chattering_index``, ``wall_time_s`` of the
    simulator, …) plus ``wall_time_total_s`` (the whole command), ``argv``, ``settings`` and
    ``versions``.

Exit codes: 0 ok; 3 the run diverged or lost tracking (a message naming the time and the signal
goes to stderr; both files are still written with what was computed); 1 bad input (any option,
the robot, ``--out``, a log too large for memory), before anything is written; 130 interrupted
(SIGINT/SIGTERM; ``--out`` is left as it was).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .. import _io, paper
from ..errors import EXIT_OK, EXIT_RUN_FAILED, InvalidArgument
from ._robot_args import (add_robot_arguments, floats, nonnegative_float, nonnegative_int,
                          per_joint, positive_float, positive_int, robot_from_args)

#: Exit code of a run that diverged or lost tracking (:data:`flexjoint.errors.EXIT_RUN_FAILED`).
EXIT_DIVERGED = EXIT_RUN_FAILED
CONTROLLERS = tuple(paper.SCHEMES)
SCENARIOS = ("paper", "arm", "none")
#: The paper's Section 4 arm under its built-in names: these keep the paper's gains and scenario.
PAPER_ARMS = ("two-link", "two-link-closed-form", "paper-printed")
#: The paper's gains (Section 4).
PAPER_GAINS = {k: paper.GAINS[k] for k in ("omega_o", "omega_c", "lam")}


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
    p.add_argument("--scenario", choices=SCENARIOS, default=None,
                   help="paper: the paper's Section 4 test; arm: the same shapes sized to the arm (URDF limits, "
                        "efforts, gravity; flexjoint.scenarios.arm_scenario); none: nominal, no disturbance "
                        "(default: paper for the paper's two-link, arm for any other robot)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="T", help="simulated time [s] (default 50; 10 for --scenario arm)")
    p.add_argument("--dt", type=positive_float, default=1e-4, help="sampling period [s] (default 1e-4)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: ./simulate-<robot>-<controller>-<scenario>)")
    p.add_argument("--start", choices=("rest", "reference"), default="rest",
                   help="initial plant state: at rest at q_r(0), or on the reference (default: rest)")
    p.add_argument("--log-every", type=positive_int, default=10, metavar="K",
                   help="log every K-th control period (default 10)")
    p.add_argument("--discretization", choices=("matched", "zoh", "euler"), default="matched",
                   help="GPIO discretization (default: matched)")
    p.add_argument("--substeps", type=positive_int, default=1, help="RK4 steps per control period (default 1)")
    c = p.add_argument_group("controller and observer gains (default: the paper's on its two-link, the design elsewhere)")
    c.add_argument("--gains", choices=("auto", "paper"), default=None,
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
    s.add_argument("--amplitude", type=floats, default=1.0, help="reference amplitude [rad], scalar or per joint (default 1)")
    s.add_argument("--disturbance-scale", type=floats, default=1.0, help="paper scenario: factor on d1, d2 (default 1)")
    s.add_argument("--variation", choices=("auto", "paper", "relative", "none"), default="auto",
                   help="paper scenario's parameter variation; auto: 'paper' when it keeps K, J, masses "
                        "positive, else 'relative' (default auto)")
    s.add_argument("--noise", type=nonnegative_float, default=0.0, metavar="STD", help="measurement noise std [rad] (default 0)")
    s.add_argument("--quantization", type=nonnegative_float, default=0.0, metavar="Q", help="measurement quantization [rad] (default 0)")
    s.add_argument("--seed", type=nonnegative_int, default=0, help="noise seed (default 0)")
    s.add_argument("--state-bound", type=positive_float, default=1e6, help="stop when any |state| exceeds this (default 1e6)")
    s.add_argument("--windows", type=_windows, default=None, metavar="T0:T1,...",
                   help="IAE/ITAE windows [s] (default: the paper's 0:10,10:30,30:50 for --scenario paper)")
    s.add_argument("--no-xi", action="store_true", help="skip the post-run true ξ (reverse flatness map)")
    s.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None, help="progress bar on stderr")
    p.set_defaults(func=run)
    return p


def build(args: argparse.Namespace, robot=None):
    """Robot, controller, observer, scenario and settings from the parsed arguments (``robot``:
    the one :func:`run` already loaded from them, else it is loaded here).

    Resolves the robot-dependent defaults in ``args`` (``args.scenario``, ``args.gains``): the
    paper's arm (:data:`PAPER_ARMS`) gets the paper scenario and gains, any other robot the arm
    scenario and the design of :func:`flexjoint.design.design`.
    """
    if robot is None:
        robot = robot_from_args(args)  # a robot without spring data: InvalidArgument naming --stiffness …
    resolve_defaults(args, robot)
    law = args.controller
    m = args.order if args.order is not None else (1 if law == "adrc" else 5)
    scenario, variation, lim = _scenario(args, robot)
    gains, design_dict = _gains(args, robot, scenario, law, m)
    controller = _controller(law, robot.n, m, gains, args)
    observer = controller.make_observer(robot.n, args.dt, args.discretization)
    settings = {
        "robot": robot.name, "controller": law, "gains": args.gains, "observer_order": m,
        "discretization": args.discretization, "omega_c": gains["omega_c"], "omega_o": gains["omega_o"],
        "lam": gains["lam"], "anti_windup": args.anti_windup, "compensation": args.compensation, "eta": args.eta, "phi": args.phi,
        "torque_limit": lim, "scenario": args.scenario, "variation": variation, "amplitude": args.amplitude,
        "disturbance_scale": args.disturbance_scale, "duration": scenario.duration, "dt": args.dt,
        "start": args.start, "log_every": args.log_every, "substeps": args.substeps, "noise": args.noise,
        "quantization": args.quantization, "seed": args.seed, "state_bound": args.state_bound,
        "K": robot.K.tolist(), "J": robot.J.tolist(), "B": robot.B.tolist(), "design": design_dict,
    }
    return robot, controller, observer, scenario, settings


#: The files of a run's result set, in ``--out``.
OUTPUTS = ("result.npz", "metrics.json")
#: Memory a run may plan to use, as a share of the memory available when it starts.
MEMORY_SHARE = 0.5


def log_bytes(n: int, observer_order: int, steps: int, log_every: int) -> int:
    """Bytes of the run's log and of its post-run arrays, as :func:`flexjoint.simulate.simulate`
    allocates them (float64): per logged row t, x (4n), τ_cmd, τ, S, τ_v (n each), the observer
    state (n·(m + 4)), and after the run the reference and true jets (5n each) and ξ (n); twice
    that for the copies made when the result is sliced and written."""
    rows = -(-int(steps) // int(log_every))
    per_row = 1 + 4 * n + 4 * n + n * (observer_order + 4) + 11 * n
    return 2 * 8 * rows * per_row


def resolve_defaults(args: argparse.Namespace, robot) -> None:
    """The robot-dependent defaults, before any check that depends on them: the paper's arm
    (:data:`PAPER_ARMS`) gets the paper scenario and gains, any other robot the arm scenario and
    the design; ``--duration`` defaults to 50 s (paper, none) or 10 s (arm)."""
    paper_arm = robot.name in PAPER_ARMS
    args.scenario = args.scenario or ("paper" if paper_arm else "arm")
    args.gains = args.gains or ("paper" if paper_arm else "auto")
    if args.duration is None:
        args.duration = 10.0 if args.scenario == "arm" else 50.0


def check_run_size(args: argparse.Namespace) -> int:
    """Validate --duration, --dt and --log-every together before anything is built; returns the
    number of control periods.

    Raises
    ------
    InvalidArgument
        --duration not a whole number of --dt periods, or --log-every leaving fewer than two
        logged samples (the metrics need two).
    """
    duration = 50.0 if args.duration is None else args.duration
    ratio = duration / args.dt
    steps = round(ratio) if np.isfinite(ratio) else 0
    if steps < 1 or abs(steps * args.dt - duration) > 1e-9 * duration:
        raise InvalidArgument("--duration", f"{duration:g} s is not a whole number of --dt "
                                            f"{args.dt:g} s periods; give a multiple of --dt")
    rows = -(-steps // args.log_every)
    if rows < 2:
        most = steps - 1
        raise InvalidArgument("--log-every", (
            f"{args.log_every} logs {rows} sample of a run of {steps} control periods "
            f"(--duration {duration:g} s, --dt {args.dt:g} s); the metrics need at least 2: "
            + (f"use --log-every ≤ {most}" if most >= 1 else "use a longer --duration")))
    return steps


def check_memory(args: argparse.Namespace, n: int, observer_order: int, steps: int) -> None:
    """Refuse a run whose log cannot fit in memory, naming the size and the options to change.

    Raises
    ------
    InvalidArgument
        When :func:`log_bytes` exceeds :data:`MEMORY_SHARE` of the available memory.
    """
    need = log_bytes(n, observer_order, steps, args.log_every)
    avail = _io.available_memory()
    limit = MEMORY_SHARE * avail if avail else 2**47
    if need > limit:
        raise InvalidArgument("--duration", (
            f"{steps:.4g} control periods logged every {args.log_every} need about "
            f"{need / 1e9:.3g} GB for the log; {limit / 1e9:.3g} GB can be used here: shorten "
            "--duration or raise --log-every"))


def check_robot_options(args: argparse.Namespace, robot) -> None:
    """Per-joint options against the robot's joint count and their ranges."""
    n, name = robot.n, robot.name
    per_joint("--amplitude", args.amplitude, n, name)
    per_joint("--disturbance-scale", args.disturbance_scale, n, name)
    if args.torque_limit is not None:  # None: the scenario's default (100, or the URDF's efforts)
        per_joint("--torque-limit", args.torque_limit, n, name, minimum=0.0)


def unlimited_as_inf(limit):
    """--torque-limit with 0 entries (= unlimited, per joint) as inf; all zero stays 0."""
    if limit is None:
        return None
    values = np.atleast_1d(np.asarray(limit, float))
    if np.all(values == 0):
        return limit
    values = np.where(values == 0, np.inf, values)
    return float(values[0]) if np.ndim(limit) == 0 else values.tolist()


def resolve_variation(args: argparse.Namespace, robot) -> None:
    """``--variation auto``: 'paper' when the paper's absolute variation keeps K, J and the masses
    positive on this robot, else 'relative' (with a note). Decided by building the paper
    scenario with its defaults, so no other option's problem is mistaken for this one."""
    if args.scenario != "paper" or args.variation != "auto":
        return
    from .. import scenarios

    try:
        scenarios.paper_scenario(robot, variation="paper", duration=args.dt, dt=args.dt)
        args.variation = "paper"
    except ValueError as exc:
        args.variation = "relative"
        why = str(exc).split(": use variation=")[0].replace("variation='paper'", "--variation paper")
        print(f"flexjoint simulate: note: {why}; using --variation relative", file=sys.stderr)


def output_folder(args: argparse.Namespace, robot) -> Path:
    """--out, or the default name; checked before any work."""
    out = args.out or Path(f"simulate-{Path(str(robot.name)).name}-{args.controller}-{args.scenario}")
    _io.check_output_dir(out, "--out", names=OUTPUTS)
    return Path(out)


def _fmt(values) -> str:
    if values is None:
        return "n/a"
    return "[" + ", ".join("null" if x is None else f"{x:.4g}" for x in values) + "]"


def _summary(args: argparse.Namespace, robot, res, report: dict, written: list[Path]) -> None:
    span = ("" if report.get("t_start") is None
            else f"  over [{report['t_start']:g}, {report['t_end']:g}) s")
    print(f"{robot.name} / {args.controller} / {args.scenario}: {res.t.size} samples, "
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


def _scenario(args: argparse.Namespace, robot):
    """The scenario of ``args.scenario`` (resolved), its variation name and the torque limit."""
    from .. import scenarios

    lim = args.torque_limit
    if lim is not None and np.all(np.asarray(lim, float) == 0):
        lim = "none"
    if args.scenario == "arm":
        duration = 10.0 if args.duration is None else args.duration
        tl = "urdf" if lim is None else (None if lim == "none" else lim)
        sc = scenarios.arm_scenario(robot, torque_limit=tl, duration=duration, dt=args.dt, start=args.start)
        return sc, "relative 10 %", None if sc.torque_limit is None else np.asarray(sc.torque_limit).tolist()
    lim = 100.0 if lim is None else (None if lim == "none" else lim)
    duration = 50.0 if args.duration is None else args.duration
    if args.scenario == "none":
        return scenarios.nominal_scenario(robot, amplitude=args.amplitude, torque_limit=lim, duration=duration,
                                          dt=args.dt, start=args.start), None, lim
    common = dict(amplitude=args.amplitude, disturbance_scale=args.disturbance_scale, torque_limit=lim,
                  duration=duration, dt=args.dt, start=args.start)
    resolve_variation(args, robot)
    variation = None if args.variation == "none" else args.variation
    return scenarios.paper_scenario(robot, variation=variation, **common), variation, lim


def _gains(args: argparse.Namespace, robot, scenario, law: str, m: int):
    """ω_o, ω_c, λ: the paper's, or the design's (explicit options override either)."""
    given = {"omega_o": args.omega_o, "omega_c": args.omega_c, "lam": args.lam}
    if args.gains == "paper":
        return {k: (PAPER_GAINS[k] if v is None else float(v)) for k, v in given.items()}, None
    from ..design import design

    d = design(robot, scheme="adrc" if law == "adrc" else "csmc", order=m, dt=args.dt, scenario=scenario,
               discretization=args.discretization,
               compensation=None if args.compensation == "none" else args.compensation, **given)
    if not d.dt_ok:
        print(f"flexjoint simulate: warning: --dt {args.dt:g} s is too coarse for the design's ω_o = "
              f"{d.omega_o:.4g} rad/s (ω_o·dt = {d.omega_o_dt:.3g}); the design proposes --dt {d.dt_suggested:g}",
              file=sys.stderr)
    lam = d.lam if d.lam is not None else (PAPER_GAINS["lam"] if args.lam is None else float(args.lam))
    return {"omega_o": d.omega_o, "omega_c": d.omega_c, "lam": lam}, d.to_dict()


def _controller(law: str, n: int, m: int, gains: dict, args: argparse.Namespace):
    """The law from :data:`flexjoint.paper.SCHEMES` with the resolved gains."""
    compensation = None if args.compensation == "none" else args.compensation
    if compensation is not None and law not in ("csmc", "adrc"):
        raise InvalidArgument("--compensation", f"'model' is built for csmc and adrc, not {law}")
    return paper.scheme(law).controller(
        n, omega_o=gains["omega_o"], omega_c=gains["omega_c"], order=m, lam=gains["lam"],
        anti_windup=args.anti_windup, eta=args.eta, phi=args.phi, compensation=compensation)


def run(args: argparse.Namespace) -> int:
    """Validate every option and the output folder, run the simulation, compute the metrics,
    then write ``result.npz`` and ``metrics.json`` as one set; returns the exit code (0, or 3 when
    the run diverged or lost tracking; the set is still written)."""
    from .. import metrics as mt
    from ..simulate import simulate

    t_start = time.perf_counter()
    robot = robot_from_args(args)
    resolve_defaults(args, robot)
    steps = check_run_size(args)
    check_robot_options(args, robot)
    out = output_folder(args, robot)
    args.torque_limit = unlimited_as_inf(args.torque_limit)
    resolve_variation(args, robot)
    robot, controller, observer, scenario, settings = build(args, robot)
    check_memory(args, robot.n, observer.m, steps)

    res = simulate(
        robot, controller, scenario, observer=observer, dt=args.dt, start=args.start,
        substeps=args.substeps, log_every=args.log_every, noise_std=args.noise,
        quantization=args.quantization, seed=args.seed, state_bound=args.state_bound,
        on_divergence="stop", progress=args.progress, compute_xi=not args.no_xi,
    )
    res.meta["settings"] = settings
    windows = args.windows if args.windows is not None else ("paper" if args.scenario == "paper" else None)
    report = mt.metrics(res, windows=windows)
    report["wall_time_total_s"] = time.perf_counter() - t_start
    report["argv"] = list(sys.argv)  # the process's command line (the console script's, if run from it)
    report["settings"] = _io.sanitize(settings)
    report["versions"] = _io.versions()
    report["files"] = {"result": "result.npz"}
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
        print(f"flexjoint simulate: {res.status}", file=sys.stderr)
        print(f"flexjoint simulate: wrote {', '.join(str(p) for p in rs.written)} (partial run)",
              file=sys.stderr)
        return EXIT_DIVERGED
    _summary(args, robot, res, report, rs.written)
    return EXIT_OK
