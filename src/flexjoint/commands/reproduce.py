"""``flexjoint reproduce``: the paper's Section 4 comparison next to its Table 2 and Figures 3–6."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from ._compile import kinds_of, say_if_compiling
from ._robot_args import positive_int
from .._io import OutputLock, check_output_dir
from ..errors import EXIT_OK, EXIT_RUN_FAILED

#: Processes the runs take without ``--jobs``/``--scheduler``/``--dask-local``: this one. The
#: paper's 14 runs take about 10 s once compiled; a spawned worker costs about 3.5 s to import
#: and load the compiled code (more on a first run, beside the compile), so on 2 cores two
#: workers lost time (2026-12-25, fresh copies back to back: 54.5 and 55.2 s against 47.7 and
#: 46.9 s in this process; compiled: 13.5-13.9 s against 12.9-15.8 s).
DEFAULT_JOBS = 1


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
            "investigation runs (about 4 minutes on 2 shared cores). Runs on a local process pool, or on "
            "Dask with --scheduler / --dask-local."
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
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--jobs", "--workers", dest="jobs", type=positive_int, default=None, metavar="N",
                    help=f"runs in a local pool of N processes (default {DEFAULT_JOBS}: in this process, "
                         "see the documentation); results do not depend on it")
    ex.add_argument("--scheduler", default=None, metavar="ADDR", help="run on a Dask cluster: tcp://HOST:PORT")
    ex.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                    help="run on a Dask LocalCluster of N worker processes on 127.0.0.1")
    p.add_argument("--quiet", action="store_true", help="no per-run lines and no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Plan, compute (the analysis, then every run), find, render, write; returns the exit code
    (0, or 3 if a main run stopped early or raised)."""
    plants = ("printed", "physical") if args.plant == "both" else (args.plant,)
    if args.scheduler is not None:
        from ..experiments.executors import check_address  # lazy: CLI start-up

        check_address(args.scheduler)
    check_output_dir(args.out, "--out", names=_in_the_way(args.out))  # before any run: a file in the way, no permission
    with OutputLock(args.out, "--out"):  # one writer per folder, from here to the end
        return _run(args, plants)


def _in_the_way(out: str) -> list[str]:
    """The fixed file names of a reproduce set, and every ``*.png`` that is a folder in ``out``
    (the figures' names depend on the plants; none of them may be a folder)."""
    fixed = ["report.md", "table2.csv", "table2.json", "runs.csv", "metadata.json", "investigation.json",
             "ablations.json", "ablations.csv"]
    where = Path(out)
    pngs = [p.name for p in where.glob("*.png") if p.is_dir()] if where.is_dir() else []
    return fixed + pngs


def _run(args: argparse.Namespace, plants: tuple[str, ...]) -> int:
    """Plan, compute, find, render, write, with the folder's lock held."""
    # lazy: the simulator, pandas and matplotlib load only when the command runs (CLI start-up)
    from .. import report  # lazy: CLI start-up
    from ..experiments import make_executor  # lazy: CLI start-up
    from ..experiments.findings import findings  # lazy: CLI start-up
    from ..experiments.reproduce import compute, reproduce_plan  # lazy: CLI start-up

    t0 = time.perf_counter()
    rp = reproduce_plan(plants, start=args.start, discretization=args.discretization, variation=args.variation,
                        ablations=args.ablations, investigate=args.investigate, duration=args.duration,
                        log_every=args.log_every)
    command = "flexjoint " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if sys.argv[1:2] == ["reproduce"] else ["reproduce"]))
    echo = None
    if not args.quiet:
        total, done = len(rp.plan()), [0]

        def echo(case, row):
            done[0] += 1
            iae = " ".join(
                "[" + ", ".join(f"{row.get(f'iae_{w[0]:g}_{w[1]:g}_q{j}', float('nan')):.4f}" for j in (1, 2)) + "]"
                for w in case.metric_windows)
            print(f"[{done[0]:2d}/{total}] {case.robot:14s} {case.scheme:5s} {case.case_id} {case.duration:4.0f} s "
                  f"in {row['wall_time_s']:5.1f} s  IAE/window {iae}"
                  + ("" if row["status"] == "ok" else f"  ({row['status']} {row.get('error', '')})"),
                  file=sys.stderr, flush=True)
    say_if_compiling(starts=[c.start for c in rp.plan()], kinds=kinds_of(rp.plan()))
    jobs = DEFAULT_JOBS if (args.jobs, args.scheduler, args.dask_local) == (None, None, None) else args.jobs
    with make_executor(jobs, args.scheduler, args.dask_local) as ex:
        rep = compute(rp, ex, progress=False, on_row=echo, command=command)
    found = findings(rep)
    files = report.render(found)
    report.write(files, args.out)
    if not args.quiet:
        print(f"wrote {len(files)} files to {args.out}/ in {time.perf_counter() - t0:.1f} s "
              f"(report: {args.out}/report.md)", file=sys.stderr)
    return EXIT_RUN_FAILED if any(not run.ok for run in found.main.values()) else EXIT_OK
