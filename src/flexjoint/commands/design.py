"""``flexjoint design ROBOT``: observer and tracking gains from the robot's elastic modes, the
sampling check and the input-gain margin (:func:`flexjoint.design.design`)."""

from __future__ import annotations

import argparse
import sys

from .. import _io
from ._compile import say_if_compiling
from ._robot_args import add_robot_arguments, positive_float, positive_int, robot_from_args


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``design`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "design",
        help="gains from the robot's elastic modes, dt check, input-gain margin",
        description=(
            "Compute the arm's elastic modes (min/max over configurations sampled within the joint "
            "limits), derive the GPIO/law gains from them by the rules of flexjoint.design.design, check "
            "the sampling period and report the interval of input-gain ratios r = alpha/alpha0 the "
            "sampled loop tolerates against the arm scenario's range of r. Gains given on the command "
            "line are evaluated instead of derived."
        ),
    )
    add_robot_arguments(p, positional=True)
    p.add_argument("--scheme", choices=("csmc", "adrc"), default="csmc",
                   help="csmc (GPIO + CSMC, eqs. 12-13) or adrc (ESO + eq. 22) (default: csmc)")
    p.add_argument("--order", type=positive_int, default=None, metavar="M",
                   help="GPIO order m in 1…8 (default 5 for csmc, 1 for adrc)")
    p.add_argument("--omega-o", type=positive_float, default=None, metavar="W", help="observer bandwidth [rad/s] to evaluate")
    p.add_argument("--omega-c", type=positive_float, default=None, metavar="W", help="tracking bandwidth [rad/s] to evaluate")
    p.add_argument("--lam", type=positive_float, default=None, metavar="L", help="CSMC gain λ [rad/s⁵] to evaluate")
    p.add_argument("--dt", type=positive_float, default=1e-4, metavar="DT", help="sampling period [s] (default 1e-4)")
    p.add_argument("--compensation", choices=("none", "model"), default="none",
                   help="design for model compensation (R1m instead of R1; default none)")
    p.add_argument("--samples", type=positive_int, default=64, metavar="N",
                   help="configurations sampled for the mode range, 1…100000 (default 64)")
    p.add_argument("--json", action="store_true", help="print the design as JSON")
    p.set_defaults(func=run)
    return p


def _interval(v) -> str:
    return "(" + ", ".join("nan" if x is None else f"{x:.4g}" for x in v) + ")"


def render(d: dict) -> str:
    """The text report of a design dict (:meth:`flexjoint.design.Design.to_dict`)."""
    lam = "" if d["lam"] is None else f", λ = {d['lam']:.4g} rad/s⁵"
    lines = [
        f"{d['robot']} (n = {d['n']}): {d['scheme']}, GPIO order m = {d['order']}, dt = {d['dt']:g} s",
        f"  elastic modes: {d['elastic_modes_rad_s'][0]:.4g} … {d['elastic_modes_rad_s'][1]:.4g} rad/s over "
        f"{d['modes']['samples']} sampled configurations (+ the middle of the joint ranges)",
        f"  gains: ω_o = {d['omega_o']:.4g} rad/s, ω_c = {d['omega_c']:.4g} rad/s{lam}",
    ]
    lines += [f"    {k}: {v}" for k, v in d["rules"].items()]
    dt_line = "ok" if d["dt_ok"] else f"TOO LARGE, use dt ≤ {d['dt_suggested']:g} s"
    lines.append(f"  sampling: ω_o·dt = {d['omega_o_dt']:.3g}, ω_e,max·dt = {d['mode_dt']:.3g}, "
                 f"pole spread {d['pole_spread']:.2g} → {dt_line}")
    ok = "inside" if d["margin_ok"] else "OUTSIDE"
    lines.append(f"  margin r = α/α0: sampled {_interval(d['margin'])}, continuous {_interval(d['margin_continuous'])}; "
                 f"{d['scenario']} scenario r ∈ [{d['r_range'][0]:.4g}, {d['r_range'][1]:.4g}] ({ok})")
    if d.get("torque_ratio") is not None:
        start = d.get("start_torque_ratio")
        start = "" if start is None else f", the start from rest at ω_c {start:.3g}×"
        lines.append(f"  torque: the reference needs {d['torque_ratio']:.3g}× the scenario's torque limit at most{start}")
    lines += [f"  note: {n}" for n in d["notes"]]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Print the design; returns the exit code (0; 1 for bad input through the dispatcher)."""
    from ..design import design  # lazy: CLI start-up

    robot = robot_from_args(args)
    say_if_compiling("flatness map", kinds=(robot.kernel_model.kind,))  # the reference torque: the compiled flatness map
    d = design(robot, scheme=args.scheme, order=args.order, dt=args.dt, omega_o=args.omega_o,
               omega_c=args.omega_c, lam=args.lam, samples=args.samples,
               compensation=None if args.compensation == "none" else args.compensation).to_dict()
    if args.json:
        sys.stdout.write(_io.to_json(d))  # strict JSON: NaN/inf as null
    else:
        print(render(d))
    return 0
