"""The ``flexjoint`` console script.

Each sub-command lives in its own module under :mod:`flexjoint.commands` and exposes
``add_parser(subparsers)`` (which registers the sub-command and sets ``func``; ``func(args)``
returns the exit code).

Exit codes (:mod:`flexjoint.errors`)
    ``0`` success (also ``--help``); ``1`` bad input: a bad option value or usage (argparse's
    own errors included), a robot or file that cannot be used, an output path that cannot be
    written, a size that does not fit in memory, a symbolic budget that is too small, and
    ``flexjoint`` without a command; ``3`` the result failed: a run that diverged or lost
    tracking, or ``flatness-check`` finding the two maps disagreeing (the command returns it);
    ``2`` the output folder is busy: another flexjoint process holds its lock
    (:class:`flexjoint._io.OutputLock`; argparse's own code 2 is not used, its errors are 1);
    ``130`` interrupted by SIGINT (Ctrl-C) or SIGTERM; ``70`` an internal error (a bug in
    flexjoint, not in the input). A reader that closes stdout early
    (``| head``) ends the command quietly with 0.

Every error is one line on stderr, ``flexjoint <command>: error: <message>`` (``internal
error`` for a bug), with no traceback; ``--debug`` (before or after the command name) lets the
exception and its traceback through instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from . import _io
from .errors import (EXIT_BAD_INPUT, EXIT_BUSY, EXIT_INTERNAL_ERROR, EXIT_INTERRUPTED, EXIT_OK,
                     FlexjointError, OutputBusy)

#: Sub-command modules, in the order ``flexjoint --help`` lists them. Every public module of
#: :mod:`flexjoint.commands` must be listed (a test checks it) and every listed one must import.
COMMANDS = ("reproduce", "simulate", "sweep", "design", "flatness_check", "bench", "info", "export",
            "animate")


class UsageError(FlexjointError, ValueError):
    """A command line that argparse refuses (unknown option, bad value, missing argument).

    Attributes
    ----------
    prog : str
        The (sub-)parser's program name, ``"flexjoint simulate"``.
    """

    def __init__(self, prog: str, message: str) -> None:
        self.prog = prog
        super().__init__(message)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`UsageError` instead of exiting with 2."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(self.prog, f"{message} (see '{self.prog} --help')")


def _debug_option(p: argparse.ArgumentParser, default) -> None:
    p.add_argument("--debug", action="store_true", default=default,
                   help="show the Python traceback of an error instead of one line")


def build_parser(commands: Sequence[str] = COMMANDS) -> argparse.ArgumentParser:
    """The ``flexjoint`` parser with the sub-commands of ``commands`` (module names).

    Raises
    ------
    ImportError
        A listed command module is missing (a broken installation), naming it.
    """
    parser = _Parser(
        prog="flexjoint",
        description="Flexible-joint robot arms: flatness map, GPIO + CSMC control, simulation, "
                    "benchmarks.",
        epilog="exit codes: 0 ok, 1 bad input (options, robot, files, output paths, memory), "
               "2 the output folder is busy (another flexjoint run writes it), "
               "3 the result failed (a run diverged or lost tracking, flatness-check found the "
               "maps disagreeing), 130 interrupted (SIGINT/SIGTERM), 70 internal error (a bug); "
               "--debug shows tracebacks",
    )
    _debug_option(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in commands:
        try:
            module = importlib.import_module(f"flexjoint.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"flexjoint.commands.{name}":
                raise
            raise ImportError(f"the command module flexjoint.commands.{name} is missing: the "
                              "installation is incomplete (reinstall flexjoint)",
                              name=exc.name) from None
        module.add_parser(sub)
    for p in sub.choices.values():  # --debug after the command name, too
        _debug_option(p, argparse.SUPPRESS)
    return parser


def _hint(exc: BaseException) -> str:
    """Extra advice for the errors whose own message does not say what to change."""
    if isinstance(exc, MemoryError):
        return ("out of memory; shrink the size (--duration, or a larger --log-every, "
                "fewer --samples)")
    return ""


def _message(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and not isinstance(exc, FlexjointError) and exc.filename:
        text = f"{exc.filename}: {exc.strerror or text}"
    if isinstance(exc, _derivation_timeout()):
        text = text.replace("raise budget_s", "raise --budget")
        if "--budget" not in text:
            text += " (raise --budget)"
    hint = _hint(exc)
    return f"{hint} ({text})" if hint and text != type(exc).__name__ else (hint or text)


def _derivation_timeout() -> tuple[type[BaseException], ...]:
    """``(DerivationTimeout,)`` if the symbolic layer is loaded, else ``()``: an error cannot be one
    unless the layer that raises it was imported, and importing SymPy (≈0.4 s) while an error is
    classified would leave a window in which a Ctrl-C escapes as a traceback."""
    symbolic = sys.modules.get(f"{__package__}.symbolic")
    timeout = getattr(symbolic, "DerivationTimeout", None)
    return (timeout,) if timeout is not None else ()


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # pragma: no cover - stdout without a file descriptor
        pass


def _command_prog(argv: Sequence[str]) -> str:
    """``flexjoint <command>`` for the first word of ``argv`` that names a command."""
    names = {name.replace("_", "-") for name in COMMANDS}
    word = next((a for a in argv if not a.startswith("-")), None)
    return f"flexjoint {word}" if word in names else "flexjoint"


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Expected errors (module docstring) become one line on stderr and exit code 1; SIGINT and
    SIGTERM exit 130 after the commands' ``finally`` blocks removed their temporary files.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    # Arrow's bundled mimalloc (pyarrow's default pool) has open crash reports with allocations
    # on short-lived threads (apache/arrow#50908); the commands write Parquet beside such threads
    # (the chunk loop's sampling thread, Dask's event loop). The C allocator instead, for this
    # process and the workers it starts (they inherit the environment), unless the user chose.
    os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
    prog = "flexjoint"
    debug = "--debug" in argv
    interrupts = _io.interrupt_count()
    with _io.signals_as_exceptions(force=True):
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            debug = bool(getattr(args, "debug", False))
            if not getattr(args, "func", None):
                parser.print_help(sys.stderr)
                print("flexjoint: error: no command given (choose one of the commands above)",
                      file=sys.stderr)
                return EXIT_BAD_INPUT
            prog = f"flexjoint {args.command}"
            return int(args.func(args) or EXIT_OK)
        except BrokenPipeError:  # the reader closed stdout early (`| head`): nothing to report
            _silence_stdout()
            return EXIT_OK
        except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM through _io.Terminated
            if debug:
                raise
            return _report_interrupt(prog, exc)
        except OutputBusy as exc:
            if debug:
                raise
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return EXIT_BUSY
        except UsageError as exc:
            if debug:
                raise
            where = exc.prog if exc.prog != "flexjoint" else _command_prog(argv)
            text = str(exc).replace(f"'{exc.prog} --help'", f"'{where} --help'")
            print(f"{where}: error: {text}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except (FlexjointError, ValueError, TypeError, OSError, MemoryError, ImportError,
                *_derivation_timeout()) as exc:
            if debug:
                raise
            if _io.interrupt_count() != interrupts and _io.caused_by_interrupt(exc):
                return _report_interrupt(prog, exc)
            print(f"{prog}: error: {_message(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except SystemExit as exc:  # --help and argparse's own exits
            return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        except Exception as exc:  # a bug: still one line, the traceback on request
            if debug:
                raise
            if _io.interrupt_count() != interrupts and _io.caused_by_interrupt(exc):
                # Ctrl-C that landed where Python re-raises it as another error (a class body
                # being built while a module imports: "RuntimeError: Error calling __set_name__")
                return _report_interrupt(prog, exc)
            print(f"{prog}: internal error: {type(exc).__name__}: {_message(exc)} (a bug in "
                  "flexjoint; rerun with --debug for the traceback and report it)", file=sys.stderr)
            return EXIT_INTERNAL_ERROR


def _report_interrupt(prog: str, exc: BaseException) -> int:
    """The one line of an interrupted command; :data:`EXIT_INTERRUPTED`."""
    while not isinstance(exc, KeyboardInterrupt):  # a wrapped one (caused_by_interrupt)
        exc = exc.__cause__ or exc.__context__
    what = exc.args[0] if isinstance(exc, _io.Terminated) else "interrupted (SIGINT)"
    print(f"{prog}: {what}; partial outputs were removed", file=sys.stderr)
    return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
