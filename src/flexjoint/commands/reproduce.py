"""``flexjoint reproduce``: the paper's Section 4 comparison next to its Table 2 and Figures 3–6."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

from ._robot_args import positive_int


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from exc
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's Section 4 comparison; write Table 2, Figures 3-6 and report.md",
        description=(
            "Run the paper's Section 4 scenario for the proposed scheme (GPIO m=5 + CSMC) and ADRC on "
            "the plant as printed in the paper and on the physical two-link arm, and write table2.csv, "
            "table2.json, figures (PNG, Figs. 3-6 per plant), metadata.json and report.md to --out. "
            "Default: start at rest, 'matched' GPIO, the paper's parameter variation, plus the 10-30 s "
            "investigation runs (about 2 minutes on 2 cores)."
        ),
    )
    p.add_argument("--out", default="flexjoint-out", metavar="DIR", help="output directory (default: flexjoint-out/)")
    p.add_argument("--plant", choices=("printed", "physical", "both"), default="both",
                   help="printed: the paper's M, C, G as printed; physical: the Table 1 two-link on Pinocchio (default both)")
    p.add_argument("--start", choices=("rest", "reference"), default="rest",
                   help="initial state: at rest at q = q_r(0) (default) or exactly on the reference (flatness map)")
    p.add_argument("--discretization", choices=("matched", "zoh", "euler"), default="matched",
                   help="GPIO discretization (default matched)")
    p.add_argument("--variation", choices=("paper", "paper-no-dJ", "none"), default="paper",
                   help="parameter variation: the paper's (default, faithful), the same without ΔJ "
                        "(explains the 10-30 s gap, see report.md), or none")
    p.add_argument("--ablations", action="store_true",
                   help="add GPIO order m=1..5 under CSMC and ADRC, CSMC with/without anti-windup, SMC/BLSMC "
                        "with chattering index (about 3 more minutes for both plants)")
    p.add_argument("--no-investigation", dest="investigate", action="store_false",
                   help="skip the 10-30 s investigation runs and the frozen-loop analysis")
    p.add_argument("--duration", type=_positive, default=None, metavar="S",
                   help="simulated time [s] instead of the paper's 50 (for quick checks and tests)")
    p.add_argument("--log-every", type=positive_int, default=10, metavar="K",
                   help="log every K-th control period (default 10: 1 ms samples)")
    p.add_argument("--jobs", type=positive_int, default=min(2, os.cpu_count() or 1), metavar="N",
                   help="runs in N parallel processes (default min(2, CPUs)); results do not depend on it")
    p.add_argument("--quiet", action="store_true", help="no per-run lines and no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the comparison; returns the exit code (0, or 1 if a main run stopped early)."""
    from ..report import reproduce

    plants = ("printed", "physical") if args.plant == "both" else (args.plant,)
    echo = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    command = "flexjoint " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if sys.argv[1:2] == ["reproduce"] else ["reproduce"]))
    summary = reproduce(
        args.out, plants=plants, start=args.start, discretization=args.discretization,
        variation=args.variation, ablations=args.ablations, investigate=args.investigate,
        duration=args.duration, log_every=args.log_every, progress=False if args.quiet else None,
        jobs=args.jobs,
        echo=echo, command=command,
    )
    wall = time.perf_counter() - t0
    if not args.quiet:
        print(f"wrote {len(summary['files'])} files to {summary['out']}/ in {wall:.1f} s "
              f"(report: {summary['out']}/report.md)", file=sys.stderr)
    bad = [k for k, r in summary["runs"].items() if "/" in k and k.split("/")[0] in plants
           and k.split("/")[1] in ("proposed", "ADRC") and r["status"] != "ok"]
    return 1 if bad else 0
