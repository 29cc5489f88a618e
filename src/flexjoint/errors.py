"""The error types of flexjoint: one per kind of input problem, each a standard exception too.

Every message names the argument (or the file, link, joint), what was wrong and what would be
valid. The command line turns each of them into one line on stderr and an exit code
(:data:`EXIT_BAD_INPUT` for the input errors below, :data:`EXIT_BUSY` for an output folder that
another run holds, :data:`EXIT_RUN_FAILED` for a run that
diverged or lost tracking, :data:`EXIT_INTERRUPTED` for Ctrl-C / SIGTERM, and
:data:`EXIT_INTERNAL_ERROR` for an unexpected exception, i.e. a bug).

=============================  ======================  =============================================
type                           also a                  raised for
=============================  ======================  =============================================
:class:`InvalidArgument`       ``ValueError``          a bad value of a named argument or option
:class:`InvalidArgumentType`   ``TypeError``           an argument of the wrong kind (a string
                                                       where a robot is needed, ``None`` …)
:class:`InvalidModel`          ``ValueError``          a URDF or model that is not a physical
                                                       arm (negative mass, inertia not positive
                                                       definite, zero axis, kinematic loop …)
:class:`OutputPathError`       ``OSError``             an output path that cannot be written
                                                       (a file where a folder is needed, no
                                                       permission, two outputs on one path)
:class:`OutputBusy`            ``OSError``             an output folder another flexjoint
                                                       process is writing (its lock is held)
:class:`ResultFileError`       ``ValueError``          a result file that is truncated, empty,
                                                       foreign or inconsistent
=============================  ======================  =============================================

:class:`ModelWarning` (a ``UserWarning``) is not an error: it says what flexjoint changed in, or
accepted from, a robot description as it loaded it (joints it locked, a link inertia it used as
given or repaired), one line each; the command line prints each as a ``note:`` line on stderr.
"""

from __future__ import annotations

__all__ = [
    "FlexjointError",
    "InvalidArgument",
    "InvalidArgumentType",
    "InvalidModel",
    "OutputPathError",
    "ResultFileError",
    "OutputBusy",
    "ModelWarning",
    "EXIT_OK",
    "EXIT_BAD_INPUT",
    "EXIT_BUSY",
    "EXIT_RUN_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_INTERNAL_ERROR",
]

#: Exit codes of the ``flexjoint`` command line.
EXIT_OK = 0
EXIT_BAD_INPUT = 1
#: Another flexjoint process is writing the same output folder (:class:`OutputBusy`).
EXIT_BUSY = 2
EXIT_RUN_FAILED = 3
EXIT_INTERRUPTED = 130
#: An unexpected exception: a bug in flexjoint, not a problem of the input (sysexits' EX_SOFTWARE).
EXIT_INTERNAL_ERROR = 70


class FlexjointError(Exception):
    """Base of the errors flexjoint raises on purpose (input problems, not bugs)."""


class InvalidArgument(FlexjointError, ValueError):
    """A named argument has a value that is not valid.

    Parameters
    ----------
    argument : str
        The argument's name as the caller wrote it (``"noise_std"``, ``"--noise"``).
    message : str
        What was wrong and what would be valid.
    """

    def __init__(self, argument: str, message: str) -> None:
        self.argument = argument
        super().__init__(f"{argument}: {message}")


class InvalidArgumentType(FlexjointError, TypeError):
    """A named argument is of the wrong kind."""

    def __init__(self, argument: str, message: str) -> None:
        self.argument = argument
        super().__init__(f"{argument}: {message}")


class InvalidModel(FlexjointError, ValueError):
    """A robot description that is not a physical arm; the message names the file and the link or
    joint, and the fix."""


class OutputPathError(FlexjointError, OSError):
    """An output path that cannot be written; the message names the path and why."""


class OutputBusy(OutputPathError):
    """An output folder that another flexjoint process is writing: its lock
    (:class:`flexjoint._io.OutputLock`) is held; the message names the folder and the holder's
    process id.

    Attributes
    ----------
    folder : str
    pid : int or None
        The holder's process id (None when it could not be read).
    """

    def __init__(self, message: str, folder: str = "", pid: int | None = None) -> None:
        self.folder = folder
        self.pid = pid
        super().__init__(message)


class ResultFileError(FlexjointError, ValueError):
    """A result file that cannot be read back; the message names the file and what is wrong."""


class ModelWarning(UserWarning):
    """What flexjoint changed in, or accepted from, a robot description while loading it: mimic
    joints it locked, a link inertia that breaks the triangle inequality used as given or
    repaired. One line naming the robot, the joint or link, and how to choose otherwise; the same
    facts are on the loaded robot (``robot.links.locked``, ``.inertia_notes``)."""
