"""``flexjoint export ROBOT --mjcf FILE``: write the flexible-joint arm as a MuJoCo model
(:func:`flexjoint.mujoco.to_mjcf`)."""

from __future__ import annotations

import argparse
import sys

from .. import _io
from ..errors import InvalidArgument
from ..mujoco import mjcf
from ._robot_args import add_robot_arguments, positive_float, positive_int, robot_from_args


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``export`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "export",
        help="write the flexible-joint arm as a MuJoCo model (MJCF)",
        description=(
            "Write ROBOT as an MJCF file: the arm's bodies and joints with the link inertias, one "
            "rotor body per joint (inertia J, damping B), a spring tendon L = theta - q (stiffness "
            "K) and a motor on each rotor (ctrl = tau), the robot's gravity, RK4 with timestep "
            "DT/SUBSTEPS, contacts off. The closed-form 'paper-printed' has no bodies and is "
            "refused. When the mujoco package is installed the model is compiled before it is "
            "written."
        ),
    )
    add_robot_arguments(p, positional=True)
    p.add_argument("--mjcf", required=True, metavar="FILE", help="output file (.xml or .mjcf)")
    p.add_argument("--dt", type=positive_float, default=1e-4, metavar="DT",
                   help="control period [s] (default 1e-4)")
    p.add_argument("--substeps", type=positive_int, default=1, metavar="N",
                   help="MuJoCo steps per control period (default 1)")
    p.add_argument("--no-visual", action="store_true",
                   help="leave out the (massless, collision-free) visual geoms")
    p.set_defaults(func=run)
    return p


def _mjcf_text(robot, args: argparse.Namespace) -> str:
    """The MJCF of ``robot``, with the library's ``robot`` argument worded as ``ROBOT``."""
    try:
        return mjcf.to_mjcf(robot, dt=args.dt, substeps=args.substeps, visual=not args.no_visual)
    except InvalidArgument as exc:
        if exc.argument != "robot":
            raise
        raise InvalidArgument("ROBOT", str(exc).split(": ", 1)[1]) from None


def run(args: argparse.Namespace) -> int:
    """Validate the robot and the path, build and check the model, then write it; exit code."""
    robot = robot_from_args(args)
    path = _io.check_output_file(args.mjcf, "--mjcf", suffixes=(".xml", ".mjcf"))
    text = _mjcf_text(robot, args)
    try:
        from ..mujoco.plant import compile_model  # lazy: mujoco is an optional extra
        model = compile_model(text, robot.name)
    except ImportError:
        model = None
        print("flexjoint export: note: the mujoco package is not installed, so the model was not "
              "compiled (pip install 'flexjoint[mujoco]')", file=sys.stderr)
    _io.atomic_write(path, text)
    checked = "" if model is None else f", compiled by MuJoCo: nq = {model.nq}, nu = {model.nu}"
    print(f"{args.mjcf}: MJCF of '{robot.name}' (n = {robot.n} joints + {robot.n} rotors{checked})")
    return 0
