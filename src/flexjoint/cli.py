"""The ``flexjoint`` console script.

Each sub-command lives in its own module under :mod:`flexjoint.commands` and exposes
``add_parser(subparsers)`` (which registers the sub-command and sets ``func``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Sub-command modules, in the order ``flexjoint --help`` lists them.
COMMANDS = ("reproduce", "simulate", "sweep", "flatness_check", "bench", "info")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flexjoint",
        description="Flexible-joint robot arms: flatness map, GPIO + CSMC control, simulation, benchmarks.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"flexjoint.commands.{name}")
        except ModuleNotFoundError as exc:  # a command not built yet
            if exc.name != f"flexjoint.commands.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"flexjoint {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
