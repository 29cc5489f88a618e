"""Arguments shared by the sub-commands: the robot (``ROBOT``/``--robot``, K, J, B, lock), number
parsers that refuse nonsense at parse time, and the translation of the loader's API-worded
messages into the options a command-line user types."""

from __future__ import annotations

import argparse
import contextlib
import math
import re
from typing import Iterator

from ..errors import InvalidArgument

_NUMBERS = "a number or comma-separated numbers"


def _number(text: str, what: str = "") -> float:
    """A finite float; ``what`` qualifies the message (``" ≥ 0"``)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number{what}, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number{what}, got {text!r}")
    return v


def floats(text: str) -> float | list[float]:
    """``"100"`` → 100.0; ``"100,50,20"`` → [100.0, 50.0, 20.0] (for per-joint parameters).
    NaN and ±inf are refused."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected {_NUMBERS}, got {text!r}")
    values = [_number(p, " (or comma-separated numbers)") for p in parts]
    return values[0] if len(values) == 1 else values


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text)


def positive_float(text: str) -> float:
    """A finite number > 0 (durations, periods, bandwidths, budgets)."""
    v = _number(text, " > 0")
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """A finite number ≥ 0 (noise std, quantization step)."""
    v = _number(text, " ≥ 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number ≥ 0, got {text!r}")
    return v


def _integer(text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ {lo}, got {text!r}") from None
    if v < lo:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ {lo}, got {v}")
    return v


def positive_int(text: str) -> int:
    """An integer ≥ 1 (counts: --log-every, --substeps, --jobs, --samples, …)."""
    return _integer(text, 1)


def nonnegative_int(text: str) -> int:
    """An integer ≥ 0 (random seeds: NumPy's generators take no negative seed)."""
    return _integer(text, 0)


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
    g.add_argument("--gravity", type=finite_float, default=None, metavar="G",
                   help="gravity magnitude [m/s²] along −z")


#: The loader's keyword → the option a command-line user types.
OPTION_OF = {"stiffness": "--stiffness", "motor_inertia": "--motor-inertia",
             "motor_damping": "--motor-damping", "lock": "--lock", "gravity": "--gravity",
             "source": "ROBOT"}


def cli_message(text: str) -> str:
    """Reword an API-worded message of the loader for the command line: ``lock=('a', 'b')`` →
    ``--lock a b``, ``stiffness (K)`` → ``--stiffness (K)``, ``flexjoint.load('ur5', …)`` →
    the options."""
    def lock(m: re.Match) -> str:
        names = re.findall(r"'([^']*)'", m.group(1))
        return "--lock " + " ".join(names)

    text = re.sub(r"lock=\(([^)]*)\)", lock, text)
    text = text.replace("flexjoint.loading.available_robots()", "'flexjoint info --list'")
    text = re.sub(r"\b(stiffness|motor_inertia|motor_damping)\b(?= \()",
                  lambda m: OPTION_OF[m.group(1)], text)
    return text


def missing_parameters_error(robot: str | None, missing) -> InvalidArgument:
    """The command-line error for a robot without spring–motor data: names the options."""
    flags = [OPTION_OF[key] for key in missing]
    joints = next(iter(missing.values()), ())
    return InvalidArgument(flags[0], (
        f"robot '{robot}' carries no spring-motor data for {', '.join(flags)}: pass "
        + " ".join(f"{f} VALUE" for f in flags)
        + f" (a scalar, or one value per joint separated by commas, joints {', '.join(joints)})"))


@contextlib.contextmanager
def robot_errors(robot: str | None, *, keep_missing: bool = False) -> Iterator[None]:
    """Word the loader's errors inside the block for the command line: a robot without
    spring–motor data raises :class:`~flexjoint.errors.InvalidArgument` naming ``--stiffness`` /
    ``--motor-inertia`` / ``--motor-damping`` (``keep_missing=True`` lets the loader's
    ``MissingParameterError`` through instead: ``info`` shows such a robot), and the loader's
    ``lock=(…)`` / ``stiffness (K)`` hints read ``--lock …`` / ``--stiffness (K)``."""
    from ..loading import MissingParameterError

    try:
        yield
    except MissingParameterError as exc:
        if keep_missing:
            raise
        raise missing_parameters_error(robot or "two-link", exc.missing) from None
    except (ValueError, FileNotFoundError) as exc:
        if type(exc) not in (ValueError, FileNotFoundError):  # typed errors word themselves
            raise
        raise type(exc)(cli_message(str(exc))) from None


def robot_from_args(args: argparse.Namespace, *, keep_missing: bool = False):
    """``flexjoint.load`` with the parsed robot arguments, its errors worded for the command line
    (:func:`robot_errors`)."""
    from ..loading import load

    with robot_errors(args.robot, keep_missing=keep_missing):
        return load(args.robot, stiffness=args.stiffness, motor_inertia=args.motor_inertia,
                    motor_damping=args.motor_damping, lock=tuple(args.lock or ()),
                    gravity=args.gravity)
