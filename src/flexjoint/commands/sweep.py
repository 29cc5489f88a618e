"""``flexjoint sweep``: run a spec's grid / random plan, persist every case as it finishes.

Writes to ``--out DIR``: ``results/`` (Parquet parts, one per batch; ``pandas.read_parquet(DIR /
"results")`` reads them as one table), ``summary.csv`` (one row per case of the spec),
``summary.md`` (the renderer's tables), ``spec.toml`` (a copy of the spec) and the figures
(``iae.png``, plus the study's); with ``--keep-results`` also ``cases/<case_id>/result.npz`` and
``metrics.json`` per case (the files ``flexjoint simulate`` writes for that case, each case's
pair written as one set as it finishes, before its row). Ctrl-C keeps every finished case;
``--resume`` then runs only the missing ones.

Before any work every input is checked (the spec, its size, every robot, --out and the files the
sweep writes there: no folder or dead symlink where a file goes, nothing foreign in
``results/``); then the folder's lock is taken (:class:`flexjoint._io.OutputLock`: a second
sweep, simulate or reproduce on the same folder is refused at once, exit 2), the folder's spec
and results are checked against this one, the executor is made (a scheduler that cannot be
reached is refused), and only then ``spec.toml`` is written. The summary files and figures are
written at the end as one set (:class:`flexjoint._io.ResultSet`). A case whose worker process
died is run again (:mod:`flexjoint.experiments.executors`), then stored as an error row "worker
lost: …", which ``--resume`` runs again.

Exit codes: 0 every case ran (a diverged run is a result, not a failure); 3 some case raised or
lost its worker (its row has status "error"; one line on stderr says so, also with --quiet);
1 bad input; 2 --out is busy (another run holds its lock); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ._compile import kinds_of, say_if_compiling
from ._robot_args import positive_int
from .._io import OutputLock, ResultSet, atomic_write, check_output_dir
from ..errors import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, InvalidArgument, OutputPathError, ResultFileError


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
    p.add_argument("--study", default=None, metavar="NAME",
                   help="a shipped study instead of SPEC: robustness, montecarlo, tuning")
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
    from ..experiments import plan_columns  # lazy: CLI start-up
    from ..experiments import spec as sp  # lazy: CLI start-up
    from ..experiments import studies  # lazy: CLI start-up

    if (args.spec is None) == (args.study is None):
        raise InvalidArgument("SPEC", "give a spec file or --study NAME (exactly one)")
    path = args.spec if args.spec is not None else studies.study_path(args.study)
    spec, text, plan = sp.load_plan(path)
    studies.check_study(spec)
    cols = plan_columns(plan)  # loads every robot once: an unloadable robot is reported before anything is written
    return spec, text, plan, cols


#: The files a sweep writes at the top of --out (besides results/ and cases/).
OUTPUTS = ("spec.toml", "summary.csv", "summary.md", "iae.png")


def _outputs(spec: dict) -> list[str]:
    """Every file name the sweep of ``spec`` writes in --out (the study's table and figure too)."""
    from ..experiments import studies  # lazy: CLI start-up

    name = spec.get("study", {}).get("name")
    extra = [] if name is None else [f"{name}.csv", *studies.FIGURES.get(name, ())]
    return [*OUTPUTS, *extra]


def _check_out(args, spec: dict) -> Path:
    """--out before any work: a folder that can be written, no folder or dead link where a file
    goes, ``results``/``cases`` folders if they exist."""
    out = check_output_dir(args.out, "--out", names=_outputs(spec))
    for sub in ("results", "cases"):
        p = out / sub
        if os.path.lexists(p) and not p.is_dir():
            raise OutputPathError(f"--out {args.out}: {sub} there is not a folder, but the sweep keeps its "
                                  f"{'results' if sub == 'results' else '--keep-results files'} in it; remove it "
                                  "or choose another folder")
    return Path(args.out)


def _check_resume(args, out: Path, text: str) -> None:
    """With --resume, the spec must be the one the folder's results came from."""
    old = out / "spec.toml"
    if not (args.resume and old.is_file()):
        return
    try:
        same = old.read_bytes() == text.encode("utf-8")
    except OSError as exc:
        raise ResultFileError(f"{old}: cannot read ({exc.strerror})") from None
    if not same:
        raise InvalidArgument("--resume", f"{old} differs from this spec: resume with the same spec, or use "
                                          "another --out")


def run(args: argparse.Namespace) -> int:
    """Validate, lock, run, render, write; returns the exit code."""
    t0 = time.perf_counter()
    if args.scheduler is not None:
        from ..experiments.executors import check_address  # lazy: CLI start-up

        check_address(args.scheduler)  # its form before anything else; reachable: after the lock
    spec, text, plan, cols = _spec(args)
    out = _check_out(args, spec)
    with OutputLock(out, "--out"):  # one writer per folder, from here to the end
        return _locked(args, spec, text, plan, cols, out, t0)


def _locked(args, spec, text, plan, cols, out: Path, t0: float) -> int:
    """The checks that need the lock (the folder's spec and results, the scheduler), then
    spec.toml, the run and the summary."""
    from ..experiments import collect, make_executor, open_store, read_results  # lazy: CLI start-up

    _check_resume(args, out, text)
    open_store(out / "results", cols, resume=args.resume)  # its columns, nothing foreign, empty unless --resume
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    # the warm-up run compiles the kernels the workers then load
    say_if_compiling(starts=[c.start for c in plan], kinds=kinds_of(plan))
    executor = make_executor(args.workers, args.scheduler, args.dask_local)
    try:
        say(f"flexjoint sweep: {len(plan)} cases on {executor.describe()} → {out}/results/")
        unset = sum(c.dt is None for c in plan)
        if unset:
            print(f"flexjoint sweep: note: {unset} of {len(plan)} cases leave dt to the design: each runs at its "
                  "design's own dt (1e-4 s where that carries the gains, else the smaller one the design proposes; "
                  "settings.dt of each case's metrics.json)", file=sys.stderr)
        old = out / "spec.toml"
        if not (old.is_file() and old.read_bytes() == text.encode("utf-8")):
            atomic_write(old, text)
        rs = collect(plan, executor, store=out / "results", resume=args.resume, progress=not args.quiet,
                     batch_rows=args.batch, results_dir=out / "cases" if args.keep_results else None)
    except KeyboardInterrupt:
        t = read_results(out / "results")
        print(f"flexjoint sweep: interrupted; {0 if t is None else len(t)} of {len(plan)} cases are stored in "
              f"{out}/results/; rerun with --resume to run the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        executor.close()
    return _summarise(args, spec, plan, rs, out, t0, say)


def _summarise(args, spec, plan, rs, out: Path, t0: float, say) -> int:
    """Render the table and write summary.csv, summary.md, the study's files and figures as one
    set; the exit code (3 when a case failed: said even with --quiet)."""
    from ..experiments import studies  # lazy: CLI start-up
    from ..experiments.store import is_lost  # lazy: CLI start-up

    table = rs.table
    md, figs, extra = studies.render(table, spec.get("study", {}))
    with ResultSet(out, argument="--out", kind="sweep") as result:
        result.write_text("summary.csv", table.to_csv(index=False))
        result.write_text("summary.md", f"# flexjoint sweep: {plan.name}\n\n{len(table)} cases on {rs.executor}.\n\n{md}")
        if extra is not None:
            result.write_text(f"{spec['study']['name']}.csv", extra.to_csv(index=False))
        for name, fig in figs.items():
            result.save_figure(name, fig, format="png", dpi=110)
    counts = table["status"].map(lambda s: s.split(" ")[0]).value_counts().to_dict()
    say(f"flexjoint sweep: {len(table)} cases ({', '.join(f'{v} {k}' for k, v in counts.items())}) in "
        f"{time.perf_counter() - t0:.1f} s; wrote {out}/summary.csv, summary.md, spec.toml, "
        + ", ".join(figs))
    failed = table[table["status"] == "error"]
    if failed.empty:
        return EXIT_OK
    lost = sum(is_lost(s, e) for s, e in zip(failed["status"], failed["error"]))
    print(f"flexjoint sweep: error: {len(failed)} of {len(table)} cases failed ({lost} of them because their "
          f"worker was lost: --resume runs those again); first: {failed['error'].iloc[0]}", file=sys.stderr)
    return EXIT_RUN_FAILED
