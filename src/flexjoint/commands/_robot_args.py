"""Arguments shared by the sub-commands: the robot (``ROBOT``/``--robot``, K, J, B, lock, the
inertia policy), number parsers that refuse nonsense at parse time, and the translation of the
loader's API-worded messages into the options a command-line user types. The loader's
:class:`~flexjoint.errors.ModelWarning` lines (joints it locked, link inertias it used as given or
repaired) are printed once each as ``flexjoint <command>: note: …`` on stderr."""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
import warnings
from collections.abc import Iterator

from ..errors import InvalidArgument, InvalidModel, ModelWarning
from ..inertias import INERTIA_MODES
from ..loading import MissingParameterError, load, load_links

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


def lock_item(text: str) -> tuple[str, float | None]:
    """``"JOINT"`` → ``("JOINT", None)`` (its neutral position); ``"JOINT=0.02"`` → ``("JOINT", 0.02)``
    [rad or m]."""
    name, sep, value = text.partition("=")
    if not name:
        raise argparse.ArgumentTypeError(f"expected JOINT or JOINT=POSITION, got {text!r}")
    return name, (_number(value, " (the position of the joint, rad or m)") if sep else None)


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
    g.add_argument("--lock", nargs="+", type=lock_item, default=(), metavar="JOINT[=POS]",
                   help="joints to lock (reduced model), at their neutral position or at POS [rad or m], "
                        "e.g. panda_finger_joint1=0.02 (mimic joints and the joints they mimic are "
                        "locked anyway)")
    g.add_argument("--gravity", type=finite_float, default=None, metavar="G",
                   help="gravity magnitude [m/s²] along −z")
    g.add_argument("--inertia", choices=INERTIA_MODES, default="warn",
                   help="a link inertia that breaks the triangle inequality I1 + I2 >= I3 (CAD "
                        "exports): warn = use it as given with a note (default), repair = use the "
                        "nearest physical inertia with a note, strict = refuse the robot")


#: The loader's keyword → the option a command-line user types.
OPTION_OF = {"stiffness": "--stiffness", "motor_inertia": "--motor-inertia",
             "motor_damping": "--motor-damping", "lock": "--lock", "gravity": "--gravity",
             "inertia": "--inertia", "source": "ROBOT"}


def cli_message(text: str) -> str:
    """Reword an API-worded message of the loader for the command line: ``lock=('a', 'b')`` →
    ``--lock a b``, ``stiffness (K)`` → ``--stiffness (K)``, ``flexjoint.load('ur5', …)`` →
    the options."""
    def lock(m: re.Match) -> str:
        names = re.findall(r"'([^']*)'", m.group(1))
        return "--lock " + " ".join(names)

    def positions(m: re.Match) -> str:
        items = re.findall(r"'([^']*)':\s*([^,}]+)", m.group(1))
        return "--lock " + " ".join(f"{name}={value.strip()}" for name, value in items)

    text = re.sub(r"lock=\(([^)]*)\)", lock, text)
    text = re.sub(r"lock=\{([^}]*)\}", positions, text)
    text = re.sub(r"inertia='(\w+)'", r"--inertia \1", text)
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


#: Notes already printed in this process (a command may load its robot more than once).
_PRINTED: set[str] = set()


def _print_notes(prog: str, caught) -> None:
    """The caught :class:`~flexjoint.errors.ModelWarning` lines as ``<prog>: note: …`` on stderr
    (once each per process, worded for the command line); other warnings shown as usual."""
    for w in caught:
        if not issubclass(w.category, ModelWarning):
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
            continue
        line = f"{prog}: note: {cli_message(str(w.message))}"
        if line not in _PRINTED:
            _PRINTED.add(line)
            print(line, file=sys.stderr)


def _worded(exc: BaseException) -> BaseException | None:
    """The loader's exception reworded for the command line (:func:`cli_message`), or ``None``
    when it words itself (the typed errors other than :class:`~flexjoint.errors.InvalidModel`)."""
    if isinstance(exc, InvalidModel):  # its fix may name lock= or inertia=
        return InvalidModel(cli_message(str(exc)))
    if type(exc) in (ValueError, FileNotFoundError):
        return type(exc)(cli_message(str(exc)))
    return None


@contextlib.contextmanager
def robot_errors(robot: str | None, *, keep_missing: bool = False, prog: str = "flexjoint") -> Iterator[None]:
    """Word the loader's errors and notes inside the block for the command line.

    A robot without spring–motor data raises :class:`~flexjoint.errors.InvalidArgument` naming
    ``--stiffness`` / ``--motor-inertia`` / ``--motor-damping`` (``keep_missing=True`` lets the
    loader's ``MissingParameterError`` through instead: ``info`` shows such a robot); the loader's
    ``lock=(…)`` / ``stiffness (K)`` / ``inertia='…'`` hints read ``--lock …`` /
    ``--stiffness (K)`` / ``--inertia …``; its notes (joints it locked, inertias it used as given
    or repaired) are printed as ``<prog>: note: …`` on stderr.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        try:
            yield
        except MissingParameterError as exc:
            if keep_missing:
                raise
            raise missing_parameters_error(robot or "two-link", exc.missing) from None
        except (ValueError, FileNotFoundError) as exc:
            worded = _worded(exc)
            if worded is None:
                raise
            raise worded from None
        finally:
            _print_notes(prog, caught)


def lock_arg(args: argparse.Namespace) -> tuple[str, ...] | dict[str, float | None]:
    """``--lock`` as the loader's ``lock=``: names, or ``{name: position or None}`` when a
    position was given."""
    items = [item if isinstance(item, tuple) else (item, None) for item in (args.lock or ())]
    if any(value is not None for _, value in items):
        return dict(items)
    return tuple(name for name, _ in items)


def _prog(args: argparse.Namespace) -> str:
    return f"flexjoint {getattr(args, 'command', None) or ''}".strip()


def links_from_args(args: argparse.Namespace):
    """``flexjoint.loading.load_links`` with the parsed robot arguments (its notes on stderr, its
    errors worded for the command line)."""
    with robot_errors(args.robot, prog=_prog(args)):
        return load_links(args.robot, lock=lock_arg(args), gravity=args.gravity,
                          inertia=getattr(args, "inertia", "warn"))


def robot_from_args(args: argparse.Namespace, *, keep_missing: bool = False):
    """``flexjoint.load`` with the parsed robot arguments, its errors and notes worded for the
    command line (:func:`robot_errors`)."""
    with robot_errors(args.robot, keep_missing=keep_missing, prog=_prog(args)):
        return load(args.robot, stiffness=args.stiffness, motor_inertia=args.motor_inertia,
                    motor_damping=args.motor_damping, lock=lock_arg(args), gravity=args.gravity,
                    inertia=getattr(args, "inertia", "warn"))
