"""Run a :class:`~flexjoint.experiments.case.Plan`: :func:`execute` → a pandas DataFrame, one
row per case; :func:`collect` → a :class:`RunSet` (the table plus, on request, the full
simulation results, for renderers that draw time series).

Columns: ``case_id``, the case's fields (:func:`~flexjoint.experiments.store.case_columns`),
``status``, ``error``, the metric columns (:mod:`flexjoint.columns`), ``wall_time_s``; rows in
plan order. With ``results_dir`` each case's full result is also written as it finishes, as
``<results_dir>/<case_id>/result.npz`` and ``metrics.json`` — the files ``flexjoint simulate``
writes for the same case.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from tqdm.auto import tqdm

from .. import _io
from ..columns import metric_columns
from ..errors import InvalidArgument, InvalidArgumentType
from .case import Case, Plan
from .executors import Executor, LocalExecutor
from .run import case_metrics, result_json, robot_for
from .store import ResultStore, table_columns, table_row

__all__ = ["RunSet", "execute", "collect", "plan_columns", "write_case_result", "open_store"]


@dataclass(frozen=True)
class RunSet:
    """What a plan produced.

    Attributes
    ----------
    plan : Plan
    table : pandas.DataFrame
        One row per case of the plan, in plan order.
    results : mapping case_id → SimulationResult
        Full results of the cases run in this call with ``keep`` (empty otherwise).
    executor : str
        Description of where the cases ran.
    """

    plan: Plan
    table: Any
    results: Mapping[str, Any] = field(default_factory=dict)
    executor: str = ""

    def row(self, case: Case):
        """The table row (a pandas Series) of ``case``."""
        hit = self.table[self.table["case_id"] == case.case_id]
        if hit.empty:
            raise KeyError(f"case {case.case_id} is not in this run set")
        return hit.iloc[0]

    def result(self, case: Case):
        """The kept SimulationResult of ``case`` (KeyError if it was not kept)."""
        return self.results[case.case_id]


def plan_columns(plan: Plan) -> list[str]:
    """Metric columns of a plan (union over its cases, in first-seen order); loads each distinct
    robot once here, so a robot that cannot be loaded is reported before any run."""
    cols: dict[str, None] = {}
    for c in plan:
        try:
            n = robot_for(c).n
        except Exception as exc:
            raise InvalidArgument("robot", f"cannot load robot {c.robot!r}: {exc}") from exc
        cols.update(dict.fromkeys(metric_columns(c.metric_windows, n)))
    return list(cols)


def write_case_result(folder: str | os.PathLike, case: Case, result) -> Path:
    """``<folder>/<case_id>/result.npz`` and ``metrics.json`` of a finished case, written as one
    set (:class:`flexjoint._io.ResultSet`: staged, then moved into place); returns the case's
    folder."""
    where = Path(folder) / case.case_id
    with _io.ResultSet(where, argument="--keep-results", kind="case") as rs:
        result.to_npz(rs.path("result.npz"))
        rs.write_json("metrics.json", result_json(result, case_metrics(case, result)))
    return where


def open_store(store: str | os.PathLike, cols: list[str], *, resume: bool = False,
               batch_rows: int = 16) -> ResultStore:
    """The :class:`ResultStore` of a ``results/`` folder, checked before any work (creates
    nothing): its parts have these columns, nothing foreign is in it, and it is empty unless
    ``resume``.

    Raises
    ------
    InvalidArgument
        Results there and no ``resume`` (naming ``--out``).
    ResultFileError, OutputPathError
        Parts of another spec, a foreign file, a file where the folder goes.
    """
    st = ResultStore(store, cols, batch_rows=batch_rows)
    done = st.case_ids()
    if done and not resume:
        raise InvalidArgument("--out", f"{store} already holds {len(done)} results; pass --resume to "
                                       "run only the missing cases, or choose another folder")
    return st


def _check_call(plan: Any, executor: Any) -> None:
    """The documented argument types of :func:`collect` / :func:`execute`."""
    if not isinstance(plan, Plan):
        hint = " (wrap cases in Plan.of([...]))" if isinstance(plan, (list, tuple, Case)) else ""
        raise InvalidArgumentType("plan", f"expected a flexjoint.experiments.Plan, got {type(plan).__name__}{hint}")
    if executor is not None and not isinstance(executor, Executor):
        raise InvalidArgumentType("executor", f"expected an Executor (LocalExecutor(n), DaskExecutor(...)) or "
                                              f"None, got {executor!r}")


def collect(plan: Plan, executor: Executor | None = None, *, store: str | None = None, resume: bool = False,
            keep: bool = False, progress: bool | None = None,
            on_row: Callable[[Case, dict], None] | None = None, batch_rows: int = 16,
            results_dir: str | os.PathLike | None = None) -> RunSet:
    """Run every case of ``plan`` (only the missing ones with ``resume``) and return a RunSet.

    Parameters
    ----------
    executor : Executor, optional
        Default :class:`LocalExecutor` (min(2, CPUs) processes); it is not closed here.
    store : path, optional
        A ``results/`` folder: rows are appended there as Parquet parts as cases finish, and the
        returned table is read back from it (so it includes earlier runs with ``resume``).
    resume : bool
        Skip the cases whose ``case_id`` is already in ``store`` (the error rows of cases whose
        worker was lost are dropped first and those cases run again); without it a non-empty
        store is an error (nothing is overwritten).
    keep : bool
        Keep the full SimulationResult of every case run here (memory: ~25 MB per 50 s run of the
        two-link at 1 ms logging).
    progress : bool, optional
        A tqdm bar on stderr (default: when stderr is a terminal).
    on_row : callable, optional
        Called with ``(case, row)`` as each case finishes (in this process).
    batch_rows : int
        Rows per Parquet part in ``store`` (a part is also written every 5 s and at the end).
    results_dir : path, optional
        Write each case's ``result.npz`` and ``metrics.json`` to ``<results_dir>/<case_id>/`` as
        it finishes (:func:`write_case_result`), before its row is stored; the results are not
        held in memory unless ``keep``.

    Raises
    ------
    InvalidArgumentType
        ``plan`` is not a :class:`Plan`, or ``executor`` not an :class:`Executor` (or None).
    """
    import pandas as pd  # optional heavy dependency of the tables, loaded when a plan runs

    _check_call(plan, executor)
    cols = plan_columns(plan)
    st = open_store(store, cols, resume=resume, batch_rows=batch_rows) if store is not None else None
    todo = plan
    if st is not None:
        if resume:
            st.drop_lost()  # cases whose worker was lost have no result: they run again
        todo = plan.without(st.case_ids())
    ex = executor if executor is not None else LocalExecutor()
    rows: dict[str, dict] = {}
    results: dict[str, Any] = {}
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=len(todo), desc=plan.name, unit="case", disable=not show, file=sys.stderr)
    try:
        for case, row, res in ex.run(todo.cases, keep=keep or results_dir is not None):
            if case.case_id in rows:  # a result delivered twice counts once
                continue
            rows[case.case_id] = row
            if res is not None and results_dir is not None:
                write_case_result(results_dir, case, res)
            if res is not None and keep:
                results[case.case_id] = res
            if st is not None:
                st.add(case, row)
            if on_row is not None:
                on_row(case, row)
            bar.update(1)
    finally:
        bar.close()
        if st is not None:
            st.flush()
    if st is not None:
        table = st.read()
        if table is None:
            table = pd.DataFrame(columns=table_columns(cols))
    else:
        by_id = {c.case_id: c for c in todo}
        table = pd.DataFrame([table_row(by_id[i], r, cols) for i, r in rows.items()],
                             columns=table_columns(cols))
    order = {cid: k for k, cid in enumerate(plan.case_ids)}
    table = table[table["case_id"].isin(order)].copy()
    table["_order"] = table["case_id"].map(order)
    table = table.sort_values("_order").drop(columns="_order").reset_index(drop=True)
    return RunSet(plan, table, results, ex.describe())


def execute(plan: Plan, executor: Executor | None = None, **kwargs) -> Any:
    """Run ``plan`` and return its results table (a pandas DataFrame, one row per case); keyword
    arguments and errors as :func:`collect`."""
    return collect(plan, executor, **kwargs).table
