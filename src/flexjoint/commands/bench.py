"""``flexjoint bench [--quick] [--json FILE]``: the n-link scaling benchmark.

Measures, on generated chains and example-robot-data arms, the numeric flatness map (single and
batched), the symbolic path (derivation time, operation count, lambdified evaluation, until a
per-n budget runs out) and the closed-loop step cost (GPIO + CSMC); fits growth exponents; prints
a Markdown table and the headline numbers; writes the JSON and a log-log PNG beside it, as one
set at the end. Every option and both output paths are checked before the run starts (exit 1,
one line naming the option). See :mod:`flexjoint.bench` for what exactly each number is.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from .. import _io
from ..errors import EXIT_OK, InvalidArgument
from ._robot_args import positive_float, positive_int
from ..chains import KINDS


def _ints(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(p) for p in text.replace(" ", ",").split(",") if p)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected integers ≥ 1, got {text!r}")
    return values


def _names(text: str) -> tuple[str, ...]:
    values = tuple(p for p in text.replace(" ", ",").split(",") if p)
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return values


def _repeats(text: str) -> int:
    v = positive_int(text)
    if v < 3:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 3 (a median and a spread), got {v}")
    return v


def check_names(args: argparse.Namespace) -> None:
    """--arms and --kinds against what the benchmark knows.

    Raises
    ------
    InvalidArgument
        Naming the option, the unknown names and the valid ones.
    """
    from .. import bench  # lazy: CLI start-up

    if args.arms is not None and args.arms != ("none",):
        bad = [a for a in args.arms if a not in bench.DEFAULT_ARMS]
        if bad or "none" in args.arms:
            raise InvalidArgument("--arms", f"unknown arm {', '.join(map(repr, bad or ['none']))}; "
                                            f"valid: {', '.join(bench.DEFAULT_ARMS)} (comma-separated), "
                                            "or 'none' alone")
    if args.kinds is not None:
        bad = [k for k in args.kinds if k not in KINDS]
        if bad:
            raise InvalidArgument("--kinds", f"unknown chain kind {', '.join(map(repr, bad))}; "
                                             f"valid: {', '.join(KINDS)}")


def output_paths(args: argparse.Namespace) -> tuple[Path | None, Path | None]:
    """--json and the plot beside it (FILE with .png), checked before the run.

    Raises
    ------
    OutputPathError
        --json not ending in .json, a folder, an unwritable place.
    """
    if args.json is None:
        return None, None
    json_path = _io.check_output_file(args.json, "--json", suffixes=(".json",))
    if args.no_plot:
        return json_path, None
    png = _io.check_output_file(json_path.with_suffix(".png"), "--json (its plot, FILE with .png)")
    _io.check_distinct({"--json": json_path, "the plot": png})
    return json_path, png


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``bench`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "bench",
        help="n-link scaling benchmark: numeric vs symbolic flatness map, closed-loop step cost",
        description=(
            "Time the numeric flatness map (single and batched), the symbolic path (derive, "
            "operation count, lambdified evaluation; per-n budget) and the closed-loop step "
            "(GPIO + CSMC, dt = 1e-4 s, RK4) on generated chains (n = 2…64) and example-robot-data "
            "arms (ur5, ur10, panda with fingers locked, z1, xarm7, so100). Prints a Markdown table "
            "and the fitted growth exponents; --json writes the results and a log-log PNG beside them."
        ),
    )
    p.add_argument("--quick", action="store_true",
                   help="a reduced, still honest run in under a minute (spatial chains, panda, 5 s symbolic budget)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="write the results here (atomically) and the plot as FILE with .png (default: print only)")
    p.add_argument("--budget", type=positive_float, default=None, metavar="S",
                   help="per-n symbolic budget [s] (default 120; --quick 5)")
    p.add_argument("--ns", type=_ints, default=None, metavar="N,N,...",
                   help="generated chain sizes (default 2,3,4,6,8,16,32,64)")
    p.add_argument("--kinds", type=_names, default=None, metavar="KIND,...",
                   help="chain kinds: spatial and/or planar (default both; --quick spatial)")
    p.add_argument("--arms", type=_names, default=None, metavar="NAME,...",
                   help="example-robot-data arms (default ur5,ur10,panda,z1,xarm7,so100; 'none' for none)")
    p.add_argument("--no-symbolic-arms", action="store_true", help="do not derive the arms symbolically")
    p.add_argument("--repeats", type=_repeats, default=None, metavar="R",
                   help="timing repeats, ≥ 3 (default 7; --quick 5)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG")
    p.add_argument("--quiet", action="store_true", help="no per-robot progress lines on stderr")
    p.set_defaults(func=run)
    return p


def command_line(args: argparse.Namespace, prog: str = "flexjoint bench") -> str:
    """The command that reproduces ``args`` (options in canonical form), for the JSON."""
    parts = [prog]
    if args.quick:
        parts.append("--quick")
    for flag, value in (("--ns", args.ns), ("--kinds", args.kinds), ("--arms", args.arms)):
        if value is not None:
            parts += [flag, ",".join(map(str, value))]
    for flag, value in (("--budget", args.budget), ("--repeats", args.repeats), ("--json", args.json)):
        if value is not None:
            parts += [flag, str(value)]
    for flag, on in (("--no-symbolic-arms", args.no_symbolic_arms), ("--no-plot", args.no_plot),
                     ("--quiet", args.quiet)):
        if on:
            parts.append(flag)
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    """Check the options and the output paths, run the benchmark, then write the JSON and the
    plot together; returns the exit code."""
    from .. import bench  # lazy: CLI start-up

    check_names(args)
    json_path, png = output_paths(args)
    arms = None
    if args.arms is not None:
        if args.arms in (("none",), ()):
            arms = {}
        else:
            arms = {name: bench.DEFAULT_ARMS.get(name, ()) for name in args.arms}
    cfg = bench.BenchConfig.preset(
        args.quick, chain_ns=args.ns, chain_kinds=args.kinds, arms=arms,
        symbolic_budget_s=args.budget, repeats=args.repeats,
        symbolic_arms=False if args.no_symbolic_arms else None,
    )
    command = getattr(args, "command_line", None) or command_line(args)
    data = bench.run_benchmark(cfg, command=command, verbose=not args.quiet)
    if json_path is not None:
        with _io.ResultSet(json_path.parent, argument="--json", manifest=False) as rs:
            rs.write_json(json_path.name, data, indent=1)
            if png is not None:
                bench.plot_scaling(data, rs.path(png.name))
        for path in rs.written:
            print(f"wrote {path}")
    print(bench.markdown_table(data))
    print()
    for line in bench.summary_lines(data):
        print(line)
    return EXIT_OK
