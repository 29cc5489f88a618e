"""``flexjoint simulate``: run one closed loop, write ``result.npz`` and ``metrics.json``.

Defaults: the built-in physical two-link (``flexjoint.load()``), the paper's CSMC (GPIO m = 5,
ω_o = 40, ω_c = 9, λ = 2500), the paper scenario (Section 4), 50 s at dt = 0.1 ms, at rest,
``log_every = 10``. Any robot other than the paper's arm (two-link, two-link-closed-form,
paper-printed) gets the gains of :func:`flexjoint.design.design` (``--gains auto``) and the arm
scenario (:func:`flexjoint.scenarios.arm_scenario`, 10 s) unless told otherwise; ``--gains paper``
forces the paper's gains anywhere. Files in ``--out`` (both written atomically: temp file + ``os.replace``):

``result.npz``
    :meth:`flexjoint.simulate.SimulationResult.to_npz` (load with ``SimulationResult.from_npz``).
``metrics.json``
    :func:`flexjoint.metrics.metrics` of the run (``iae``, ``itae`` per joint over the whole
    run, ``windows`` — the whole run and, for the paper scenario, Table 2's windows —,
    ``max_abs_error_last`` over the last second, ``chattering_index``, ``wall_time_s`` of the
    simulator, …) plus ``wall_time_total_s`` (the whole command), ``argv``, ``settings`` and
    ``versions``.

Exit codes: 0 ok; 3 the run diverged (a message naming the time and the signal goes to stderr;
both files are still written with what was computed); 1 bad arguments (from the dispatcher).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from .._io import versions, write_json
from ._robot_args import add_robot_arguments, floats, positive_int, robot_from_args

#: Exit code of a run that stopped on divergence.
EXIT_DIVERGED = 3
CONTROLLERS = ("csmc", "adrc", "smc", "blsmc")
SCENARIOS = ("paper", "arm", "none")
#: The paper's Section 4 arm under its built-in names: these keep the paper's gains and scenario.
PAPER_ARMS = ("two-link", "two-link-closed-form", "paper-printed")
#: The paper's gains (Section 4).
PAPER_GAINS = {"omega_o": 40.0, "omega_c": 9.0, "lam": 2500.0}


def _windows(text: str) -> list[tuple[float, float]]:
    """``"0:10,10:30"`` → [(0, 10), (10, 30)]."""
    out = []
    for part in text.split(","):
        try:
            a, b = part.split(":")
            out.append((float(a), float(b)))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"windows are t0:t1 pairs separated by commas, got {text!r}") from exc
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
    p.add_argument("--duration", type=float, default=None, metavar="T", help="simulated time [s] (default 50)")
    p.add_argument("--dt", type=float, default=1e-4, help="sampling period [s] (default 1e-4)")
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
    c.add_argument("--omega-c", type=float, default=None, help="tracking bandwidth ω_c [rad/s], H from (s+ω_c)^4")
    c.add_argument("--omega-o", type=float, default=None, help="observer bandwidth ω_o [rad/s]")
    c.add_argument("--order", type=positive_int, default=None, metavar="M",
                   help="GPIO order m (default 5; 1 (the ESO) for adrc)")
    c.add_argument("--lam", type=float, default=None, help="CSMC gain λ [rad/s⁵]")
    c.add_argument("--anti-windup", choices=("none", "clamp"), default="none", help="CSMC anti-windup (default none)")
    c.add_argument("--eta", type=float, default=10.0, help="SMC/BLSMC switching gain η [rad/s⁴] (default 10)")
    c.add_argument("--phi", type=float, default=0.5, help="BLSMC boundary layer φ [rad/s³] (default 0.5)")
    c.add_argument("--torque-limit", type=floats, default=None, metavar="TAU",
                   help="|τ| limit [N·m], scalar or per joint; 0 = unlimited (default: 100, or the URDF's effort "
                        "limits for --scenario arm)")
    s = p.add_argument_group("scenario and measurement")
    s.add_argument("--amplitude", type=floats, default=1.0, help="reference amplitude [rad], scalar or per joint (default 1)")
    s.add_argument("--disturbance-scale", type=floats, default=1.0, help="paper scenario: factor on d1, d2 (default 1)")
    s.add_argument("--variation", choices=("auto", "paper", "relative", "none"), default="auto",
                   help="paper scenario's parameter variation; auto: 'paper' when it keeps K, J, masses "
                        "positive, else 'relative' (default auto)")
    s.add_argument("--noise", type=float, default=0.0, metavar="STD", help="measurement noise std [rad] (default 0)")
    s.add_argument("--quantization", type=float, default=0.0, metavar="Q", help="measurement quantization [rad] (default 0)")
    s.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    s.add_argument("--state-bound", type=float, default=1e6, help="stop when any |state| exceeds this (default 1e6)")
    s.add_argument("--windows", type=_windows, default=None, metavar="T0:T1,...",
                   help="IAE/ITAE windows [s] (default: the paper's 0:10,10:30,30:50 for --scenario paper)")
    s.add_argument("--no-xi", action="store_true", help="skip the post-run true ξ (reverse flatness map)")
    s.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None, help="progress bar on stderr")
    p.set_defaults(func=run)
    return p


def build(args: argparse.Namespace):
    """Robot, controller, observer, scenario and settings from the parsed arguments.

    Resolves the robot-dependent defaults in ``args`` (``args.scenario``, ``args.gains``): the
    paper's arm (:data:`PAPER_ARMS`) gets the paper scenario and gains, any other robot the arm
    scenario and the design of :func:`flexjoint.design.design`.
    """
    from ..robot import MissingParameterError

    try:
        robot = robot_from_args(args)
    except MissingParameterError as exc:
        flags = ", ".join("--" + key.replace("_", "-") for key in exc.missing)
        raise ValueError(f"robot '{args.robot}' carries no spring-motor data: pass {flags} "
                         "(a scalar, or one value per joint separated by commas)") from None
    paper_arm = robot.name in PAPER_ARMS
    args.scenario = args.scenario or ("paper" if paper_arm else "arm")
    args.gains = args.gains or ("paper" if paper_arm else "auto")
    law = args.controller
    m = args.order if args.order is not None else (1 if law == "adrc" else 5)
    scenario, variation, lim = _scenario(args, robot)
    gains, design_dict = _gains(args, robot, scenario, law, m)
    controller = _controller(law, robot.n, m, gains, args)
    observer = controller.make_observer(robot.n, args.dt, args.discretization)
    settings = {
        "robot": robot.name, "controller": law, "gains": args.gains, "observer_order": m,
        "discretization": args.discretization, "omega_c": gains["omega_c"], "omega_o": gains["omega_o"],
        "lam": gains["lam"], "anti_windup": args.anti_windup, "eta": args.eta, "phi": args.phi,
        "torque_limit": lim, "scenario": args.scenario, "variation": variation, "amplitude": args.amplitude,
        "disturbance_scale": args.disturbance_scale, "duration": scenario.duration, "dt": args.dt,
        "start": args.start, "log_every": args.log_every, "substeps": args.substeps, "noise": args.noise,
        "quantization": args.quantization, "seed": args.seed, "state_bound": args.state_bound,
        "K": robot.K.tolist(), "J": robot.J.tolist(), "B": robot.B.tolist(), "design": design_dict,
    }
    return robot, controller, observer, scenario, settings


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
    variation = None if args.variation == "none" else args.variation
    if variation == "auto":
        try:
            return scenarios.paper_scenario(robot, variation="paper", **common), "paper", lim
        except ValueError:
            print(f"flexjoint simulate: note: the paper's absolute parameter variation would make a "
                  f"parameter of '{robot.name}' non-positive; using variation='relative'", file=sys.stderr)
            return scenarios.paper_scenario(robot, variation="relative", **common), "relative", lim
    return scenarios.paper_scenario(robot, variation=variation, **common), variation, lim


def _gains(args: argparse.Namespace, robot, scenario, law: str, m: int):
    """ω_o, ω_c, λ: the paper's, or the design's (explicit options override either)."""
    given = {"omega_o": args.omega_o, "omega_c": args.omega_c, "lam": args.lam}
    if args.gains == "paper":
        return {k: (PAPER_GAINS[k] if v is None else float(v)) for k, v in given.items()}, None
    from ..design import design

    d = design(robot, scheme="adrc" if law == "adrc" else "csmc", order=m, dt=args.dt, scenario=scenario,
               discretization=args.discretization, **given)
    if not d.dt_ok:
        print(f"flexjoint simulate: warning: --dt {args.dt:g} s is too coarse for the design's ω_o = "
              f"{d.omega_o:.4g} rad/s (ω_o·dt = {d.omega_o_dt:.3g}); the design proposes --dt {d.dt_suggested:g}",
              file=sys.stderr)
    lam = d.lam if d.lam is not None else (PAPER_GAINS["lam"] if args.lam is None else float(args.lam))
    return {"omega_o": d.omega_o, "omega_c": d.omega_c, "lam": lam}, d.to_dict()


def _controller(law: str, n: int, m: int, gains: dict, args: argparse.Namespace):
    from .. import controllers as ctl

    kw = {"omega_c": gains["omega_c"], "omega_o": gains["omega_o"], "m": m}
    if law == "csmc":
        return ctl.CSMC.from_bandwidth(n, **kw, lam=gains["lam"],
                                       anti_windup=None if args.anti_windup == "none" else args.anti_windup)
    if law == "adrc":
        return ctl.ADRC.from_bandwidth(n, **kw)
    if law == "smc":
        return ctl.SMC.from_bandwidth(n, **kw, eta=args.eta)
    return ctl.BLSMC.from_bandwidth(n, **kw, eta=args.eta, phi=args.phi)


def run(args: argparse.Namespace) -> int:
    """Run the simulation and write the two files; returns the exit code."""
    from .. import metrics as mt
    from ..simulate import simulate

    t_start = time.perf_counter()
    robot, controller, observer, scenario, settings = build(args)
    out = args.out or Path(f"simulate-{Path(str(robot.name)).name}-{args.controller}-{args.scenario}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = simulate(
        robot, controller, scenario, observer=observer, dt=args.dt, start=args.start,
        substeps=args.substeps, log_every=args.log_every, noise_std=args.noise,
        quantization=args.quantization, seed=args.seed, state_bound=args.state_bound,
        on_divergence="stop", progress=args.progress, compute_xi=not args.no_xi,
    )
    res.meta["settings"] = settings
    npz = res.to_npz(out / "result.npz")
    windows = args.windows if args.windows is not None else ("paper" if args.scenario == "paper" else None)
    report = mt.metrics(res, windows=windows)
    report["wall_time_total_s"] = time.perf_counter() - t_start
    report["argv"] = list(sys.argv)  # the process's command line (the console script's, if run from it)
    report["settings"] = mt._json(settings)
    report["versions"] = versions()
    report["files"] = {"result": npz.name}
    write_json(out / "metrics.json", report)
    names = ", ".join(res.joint_names)
    if not res.ok:
        print(f"flexjoint simulate: {res.status}", file=sys.stderr)
        print(f"flexjoint simulate: wrote {out / 'result.npz'} and {out / 'metrics.json'} "
              f"(partial run)", file=sys.stderr)
        return EXIT_DIVERGED
    fmt = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
    print(f"{robot.name} / {args.controller} / {args.scenario}: {res.t.size} samples, "
          f"simulator {report['wall_time_s']:.2f} s, total {report['wall_time_total_s']:.2f} s")
    print(f"  joints {names}")
    print(f"  IAE  {fmt(report['iae'])} rad·s   ITAE {fmt(report['itae'])} rad·s²  over [{report['t_start']:g}, {report['t_end']:g}) s")
    print(f"  max |e| last 1 s {fmt(report['max_abs_error_last'])} rad   chattering {fmt(report['chattering_index'])} N·m/s")
    print(f"  wrote {out / 'result.npz'}, {out / 'metrics.json'}")
    return 0
