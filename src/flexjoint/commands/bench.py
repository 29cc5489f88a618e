"""``flexjoint bench [--quick] [--json FILE]``: the n-link scaling benchmark (issue #6).

Measures, on generated chains and example-robot-data arms, the numeric flatness map (single and
batched), the symbolic path (derivation time, operation count, lambdified evaluation, until a
per-n budget runs out) and the closed-loop step cost (GPIO + CSMC); fits growth exponents; prints
a Markdown table and the headline numbers; writes the JSON (atomically) and a log-log PNG beside
it. See :mod:`flexjoint.bench` for what exactly each number is.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path


def _ints(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(p) for p in text.replace(" ", ",").split(",") if p)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected integers ≥ 1, got {text!r}")
    return values


def _names(text: str) -> tuple[str, ...]:
    return tuple(p for p in text.replace(" ", ",").split(",") if p)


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
    p.add_argument("--budget", type=float, default=None, metavar="S",
                   help="per-n symbolic budget [s] (default 120; --quick 5)")
    p.add_argument("--ns", type=_ints, default=None, metavar="N,N,...",
                   help="generated chain sizes (default 2,3,4,6,8,16,32,64)")
    p.add_argument("--kinds", type=_names, default=None, metavar="KIND,...",
                   help="chain kinds: spatial and/or planar (default both; --quick spatial)")
    p.add_argument("--arms", type=_names, default=None, metavar="NAME,...",
                   help="example-robot-data arms (default ur5,ur10,panda,z1,xarm7,so100; 'none' for none)")
    p.add_argument("--no-symbolic-arms", action="store_true", help="do not derive the arms symbolically")
    p.add_argument("--repeats", type=int, default=None, metavar="R", help="timing repeats (default 7; --quick 5)")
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
    """Run the benchmark; returns the exit code."""
    from .. import bench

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
    if args.json is not None:
        path = bench.write_json(args.json, data)
        print(f"wrote {path}")
        if not args.no_plot:
            png = bench.plot_scaling(data, path.with_suffix(".png"))
            print(f"wrote {png}")
    print(bench.markdown_table(data))
    print()
    for line in bench.summary_lines(data):
        print(line)
    return 0
