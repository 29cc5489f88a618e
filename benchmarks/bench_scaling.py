#!/usr/bin/env python
"""n-link scaling benchmark: the script form of ``flexjoint bench``.

    python benchmarks/bench_scaling.py            # full run → benchmarks/results/bench.json + .png
    python benchmarks/bench_scaling.py --quick    # < 1 min
    python benchmarks/bench_scaling.py --json out.json --budget 60 --ns 2,4,8,16

Every option of ``flexjoint bench --help`` works here; the only difference is the default
``--json`` (benchmarks/results/bench.json next to this script).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexjoint.commands import bench as command

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "bench.json"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_scaling.py")
    sub = parser.add_subparsers(dest="command")
    command.add_parser(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(["bench", *argv])
    if args.json is None:
        args.json = DEFAULT_JSON
    args.command_line = command.command_line(args, prog="python benchmarks/bench_scaling.py")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
