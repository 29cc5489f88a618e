"""``flexjoint sweep``: run a spec's grid / random plan, persist every case as it finishes.

Writes to ``--out DIR``: ``results/`` (Parquet parts, one per batch; ``pandas.read_parquet(DIR /
"results")`` reads them as one table), ``summary.csv`` (one row per case of the spec),
``summary.md`` (the renderer's tables), ``spec.toml`` (a copy of the spec) and the figures
(``iae.png``, plus the study's); with ``--keep-results`` also ``cases/<case_id>/result.npz`` and
``metrics.json`` per case (the files ``flexjoint simulate`` writes for that case, each case's
pair written as one set as it finishes, before its row). Ctrl-C keeps every finished case;
``--resume`` then runs only the missing ones.

Exit codes: 0 every case ran (a diverged run is a result, not a failure); 3 some case raised
(its row has status "error"); 1 bad input; 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ._compile import say_if_compiling
from ._robot_args import positive_int


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``sweep`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep or Monte-Carlo study from a TOML spec (resumable)",
        description=(
            "Run every case of SPEC.toml (schemes × [grid] × [random] draws) or of a shipped study "
            "(--study robustness|montecarlo|tuning) locally or on Dask, appending results to "
            "DIR/results/ as cases finish; then write DIR/summary.csv, summary.md, spec.toml and figures."
        ),
    )
    p.add_argument("spec", nargs="?", default=None, metavar="SPEC.toml", help="the sweep spec (TOML)")
    p.add_argument("--study", default=None, metavar="NAME", help="a shipped study instead of SPEC: robustness, montecarlo, tuning")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument("--workers", type=positive_int, default=None, metavar="N",
                    help="local process pool of N workers (default min(2, CPUs))")
    ex.add_argument("--scheduler", default=None, metavar="ADDR", help="join a running Dask scheduler, tcp://HOST:PORT")
    ex.add_argument("--dask-local", type=positive_int, default=None, metavar="N",
                    help="start a Dask LocalCluster of N worker processes on 127.0.0.1")
    p.add_argument("--batch", type=positive_int, default=16, metavar="N",
                   help="cases per Parquet part (a part is also written every 5 s and on Ctrl-C; default 16)")
    p.add_argument("--resume", action="store_true", help="run only the cases missing from DIR/results/")
    p.add_argument("--keep-results", action="store_true",
                   help="also write each case's result.npz and metrics.json to DIR/cases/<case_id>/ (as "
                        "flexjoint simulate writes them)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary lines")
    p.set_defaults(func=run)
    return p


def _spec(args):
    from ..errors import InvalidArgument
    from ..experiments import plan_columns
    from ..experiments import spec as sp
    from ..experiments import studies

    if (args.spec is None) == (args.study is None):
        raise InvalidArgument("SPEC", "give a spec file or --study NAME (exactly one)")
    path = args.spec if args.spec is not None else studies.study_path(args.study)
    spec, text = sp.load_spec(path)
    studies.check_study(spec)
    plan = sp.plan_from_spec(spec)
    plan_columns(plan)  # loads every robot once: an unloadable robot is reported before anything is written
    return spec, text, plan


def run(args: argparse.Namespace) -> int:
    """Validate, run, render, write; returns the exit code."""
    from .._io import atomic_write
    from ..errors import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, InvalidArgument, OutputPathError
    from ..experiments import collect, make_executor
    from ..experiments import studies
    from ..plots import save_figure

    t0 = time.perf_counter()
    spec, text, plan = _spec(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"--out {out}: exists and is not a folder")
    old = out / "spec.toml"
    if args.resume and old.exists() and old.read_text(encoding="utf-8") != text:
        raise InvalidArgument("--resume", f"{old} differs from this spec: resume with the same spec, or use another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"--out {out}: cannot create ({exc.strerror})") from None
    atomic_write(old, text)
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    say_if_compiling()  # the warm-up run compiles the kernels the workers then load
    executor = make_executor(args.workers, args.scheduler, args.dask_local)
    say(f"flexjoint sweep: {len(plan)} cases on {executor.describe()} → {out}/results/")
    unset = sum(c.dt is None for c in plan)
    if unset:
        print(f"flexjoint sweep: note: {unset} of {len(plan)} cases leave dt to the design: each runs at its "
              "design's own dt (1e-4 s where that carries the gains, else the smaller one the design proposes; "
              "settings.dt of each case's metrics.json)", file=sys.stderr)
    try:
        rs = collect(plan, executor, store=out / "results", resume=args.resume, progress=not args.quiet,
                     batch_rows=args.batch, results_dir=out / "cases" if args.keep_results else None)
    except KeyboardInterrupt:
        from ..experiments import read_results

        t = read_results(out / "results")
        print(f"flexjoint sweep: interrupted; {0 if t is None else len(t)} of {len(plan)} cases are stored in "
              f"{out}/results/; rerun with --resume to run the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        executor.close()
    table = rs.table
    md, figs, extra = studies.render(table, spec.get("study", {}))
    atomic_write(out / "summary.csv", table.to_csv(index=False))
    atomic_write(out / "summary.md", f"# flexjoint sweep: {plan.name}\n\n{len(table)} cases on {rs.executor}.\n\n{md}")
    if extra is not None:
        atomic_write(out / f"{spec['study']['name']}.csv", extra.to_csv(index=False))
    for name, fig in figs.items():
        save_figure(fig, out / name)
    counts = table["status"].map(lambda s: s.split(" ")[0]).value_counts().to_dict()
    say(f"flexjoint sweep: {len(table)} cases ({', '.join(f'{v} {k}' for k, v in counts.items())}) in "
        f"{time.perf_counter() - t0:.1f} s; wrote {out}/summary.csv, summary.md, spec.toml, "
        + ", ".join(figs))
    return EXIT_RUN_FAILED if (table["status"] == "error").any() else EXIT_OK
