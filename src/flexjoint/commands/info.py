"""``flexjoint info [ROBOT]``: print a robot's joints (names and kinds), what the loader locked or
warned about, its spring–motor parameters and masses."""

from __future__ import annotations

import argparse

import numpy as np

from ._robot_args import add_robot_arguments, links_from_args, robot_from_args
from ..links import ClosedFormLinks, LinkModel, PinocchioLinks
from ..loading import MissingParameterError, available_robots


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``info`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "info",
        help="show a robot: joints, K/J/B, masses",
        description=(
            "Print a robot's name, number of joints, joint names and kinds (revolute, continuous = "
            "revolute without limits, prismatic), the joints locked (by --lock or by the loader: "
            "mimic joints, joints that move no mass), the link inertias that break the triangle "
            "inequality, spring-motor parameters (K [N·m/rad], J [kg·m²], B [N·m·s/rad]) and body "
            "masses [kg]. ROBOT is a built-in name (two-link, paper-printed, two-link-closed-form), "
            "an example-robot-data name or a URDF path."
        ),
    )
    add_robot_arguments(p, positional=True)
    p.add_argument("--list", action="store_true", help="list the robot names flexjoint.load accepts (besides the chain "
                   "family planar-chain-N, spatial-chain-N) and exit")
    p.set_defaults(func=run)
    return p


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.asarray(values).ravel()) + "]"


def _locked(links: PinocchioLinks) -> str:
    """``name = position`` per locked joint, with why the loader locked it."""
    parts = []
    for name, q in links.locked.items():
        why = links.auto_locked.get(name)
        parts.append(f"{name} = {q:g}" + (f" ({why})" if why else " (--lock)"))
    return ", ".join(parts) + " [rad or m]"


def _pinocchio_lines(links: PinocchioLinks) -> list[str]:
    lines = [f"URDF:          {links.urdf_path}",
             f"gravity:       {_fmt(links.model.gravity.linear)} m/s²"]
    if links.locked:
        lines.append(f"locked:        {_locked(links)}")
    for k, note in enumerate(links.inertia_notes):
        lines.append(("inertias:      " if k == 0 else " " * 15) + note.describe())
    return lines


def _joint_lines(links: LinkModel) -> list[str]:
    return [f"n:             {links.n}", f"joint names:   {', '.join(links.joint_names)}",
            f"joint kinds:   {', '.join(links.joint_kinds)}"]


def run(args: argparse.Namespace) -> int:
    """Print the robot description; returns the exit code."""
    if args.list:
        print("\n".join(available_robots()))
        return 0
    try:
        robot = robot_from_args(args, keep_missing=True)
        links = robot.links
        name = robot.name
        spring: str | None = None
    except MissingParameterError as exc:
        links = links_from_args(args)
        robot = None
        name = args.robot
        spring = (
            "not in the source: " + ", ".join(exc.missing)
            + " (pass --stiffness/--motor-inertia/--motor-damping)"
        )
    print(f"name:          {name}")
    print(f"link backend:  {links.kind}")
    if isinstance(links, PinocchioLinks):
        print("\n".join(_pinocchio_lines(links)))
    elif isinstance(links, ClosedFormLinks):
        print("params:        " + ", ".join(f"{k} = {v:g}" for k, v in links.params.items()))
    print("\n".join(_joint_lines(links)))
    if robot is not None:
        print(f"K [N·m/rad]:   {_fmt(robot.K)}")
        print(f"J [kg·m²]:     {_fmt(robot.J)}")
        print(f"B [N·m·s/rad]: {_fmt(robot.B)}")
    else:
        print(f"K, J, B:       {spring}")
    print(f"body masses:   {_fmt(links.body_masses)} kg (total {float(np.sum(links.body_masses)):g} kg)")
    return 0
