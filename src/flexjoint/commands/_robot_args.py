"""Arguments shared by the sub-commands: the robot (``ROBOT``/``--robot``, K, J, B, lock) and
number parsers."""

from __future__ import annotations

import argparse


def floats(text: str) -> float | list[float]:
    """``"100"`` → 100.0; ``"100,50,20"`` → [100.0, 50.0, 20.0] (for per-joint parameters)."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected a number or comma-separated numbers, got {text!r}") from exc
    if not values:
        raise argparse.ArgumentTypeError("expected a number or comma-separated numbers")
    return values[0] if len(values) == 1 else values


def positive_int(text: str) -> int:
    """An integer ≥ 1 (counts: --log-every, --substeps, --jobs, …)."""
    try:
        v = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {text!r}") from exc
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {v}")
    return v


def add_robot_arguments(p: argparse.ArgumentParser, positional: bool = False) -> None:
    """Add the robot (positional ``ROBOT`` or ``--robot R``) and its spring–motor options."""
    helptext = ("built-in name (two-link, paper-printed, two-link-closed-form), an "
                "example-robot-data name (ur5, panda, …) or a URDF path (default: two-link)")
    if positional:
        p.add_argument("robot", nargs="?", default=None, metavar="ROBOT", help=helptext)
    else:
        p.add_argument("--robot", default=None, metavar="R", help=helptext)
    g = p.add_argument_group("robot parameters (required for example-robot-data arms)")
    g.add_argument("--stiffness", type=floats, default=None, metavar="K",
                   help="joint stiffness [N·m/rad]: scalar or comma list")
    g.add_argument("--motor-inertia", type=floats, default=None, metavar="J",
                   help="motor inertia [kg·m²]: scalar or comma list")
    g.add_argument("--motor-damping", type=floats, default=None, metavar="B",
                   help="motor damping [N·m·s/rad]: scalar or comma list")
    g.add_argument("--lock", nargs="+", default=(), metavar="JOINT",
                   help="joints to lock (reduced model), e.g. panda_finger_joint1 panda_finger_joint2")
    g.add_argument("--gravity", type=float, default=None, metavar="G",
                   help="gravity magnitude [m/s²] along −z")


def robot_from_args(args: argparse.Namespace):
    """``flexjoint.load`` with the parsed robot arguments."""
    from ..loading import load

    return load(args.robot, stiffness=args.stiffness, motor_inertia=args.motor_inertia,
                motor_damping=args.motor_damping, lock=tuple(args.lock or ()),
                gravity=args.gravity)
