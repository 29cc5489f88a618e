"""``flexjoint info [ROBOT]``: print a robot's joints, spring–motor parameters and masses."""

from __future__ import annotations

import argparse

import numpy as np

from ._robot_args import add_robot_arguments, robot_from_args
from ..links import ClosedFormLinks, PinocchioLinks
from ..loading import MissingParameterError, available_robots, load_links


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``info`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "info",
        help="show a robot: joints, K/J/B, masses",
        description=(
            "Print a robot's name, number of joints, joint names, spring-motor parameters "
            "(K [N·m/rad], J [kg·m²], B [N·m·s/rad]) and body masses [kg]. ROBOT is a built-in name "
            "(two-link, paper-printed, two-link-closed-form), an example-robot-data name or a URDF path."
        ),
    )
    add_robot_arguments(p, positional=True)
    p.add_argument("--list", action="store_true", help="list the robot names flexjoint.load accepts and exit")
    p.set_defaults(func=run)
    return p


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.asarray(values).ravel()) + "]"


def run(args: argparse.Namespace) -> int:
    """Print the robot description; returns the exit code."""
    if args.list:
        print("\n".join(available_robots()))
        return 0
    lock = tuple(args.lock or ())
    try:
        robot = robot_from_args(args, keep_missing=True)
        links = robot.links
        name = robot.name
        spring: str | None = None
    except MissingParameterError as exc:
        links = load_links(args.robot, lock=lock, gravity=args.gravity)
        robot = None
        name = args.robot
        spring = (
            "not in the source: " + ", ".join(exc.missing)
            + " (pass --stiffness/--motor-inertia/--motor-damping)"
        )
    print(f"name:          {name}")
    print(f"link backend:  {links.kind}")
    if isinstance(links, PinocchioLinks):
        print(f"URDF:          {links.urdf_path}")
        print(f"gravity:       {_fmt(links.model.gravity.linear)} m/s²")
    elif isinstance(links, ClosedFormLinks):
        print("params:        " + ", ".join(f"{k} = {v:g}" for k, v in links.params.items()))
    print(f"n:             {links.n}")
    print(f"joint names:   {', '.join(links.joint_names)}")
    if robot is not None:
        print(f"K [N·m/rad]:   {_fmt(robot.K)}")
        print(f"J [kg·m²]:     {_fmt(robot.J)}")
        print(f"B [N·m·s/rad]: {_fmt(robot.B)}")
    else:
        print(f"K, J, B:       {spring}")
    print(f"body masses:   {_fmt(links.body_masses)} kg (total {float(np.sum(links.body_masses)):g} kg)")
    return 0
