"""Experiments as plans on one engine: compute → a result object → render → write.

- :class:`Case` — one closed-loop run as plain data, with a stable :attr:`Case.case_id`;
  :class:`Plan` — a list of distinct cases; :func:`build` (→ a :class:`Setup`) and
  :func:`run_case` — the one builder and the one case function (``flexjoint simulate``,
  ``sweep`` and ``reproduce`` all run cases through them).
- :func:`execute` (→ a pandas DataFrame, one row per case) and :func:`collect` (→ a
  :class:`RunSet`: the table plus the full simulation results on request), on an executor:
  :class:`LocalExecutor` (process pool, the default) or :class:`DaskExecutor` (``distributed``).
- :class:`ResultStore` — Parquet parts under ``DIR/results/``, appended as cases finish, for
  sweeps that can be interrupted and resumed.
- :mod:`.spec` — ``flexjoint sweep`` spec files (TOML) → a plan; :mod:`.studies` — the studies
  shipped with the package; :mod:`.reproduce` — the paper's comparison as a plan.
"""

from ..columns import column
from .case import CASE_FIELDS, Case, Plan
from .engine import RunSet, collect, execute, open_store, plan_columns, write_case_result
from .executors import DaskExecutor, Executor, LocalExecutor, make_executor
from .run import Setup, build, case_metrics, result_json, robot_for, run_case
from .store import ResultStore, read_results

__all__ = [
    "Case", "Plan", "CASE_FIELDS", "RunSet", "collect", "execute", "open_store", "plan_columns", "Executor",
    "LocalExecutor", "DaskExecutor", "make_executor", "run_case", "build", "Setup", "case_metrics",
    "result_json", "robot_for", "write_case_result", "column", "ResultStore", "read_results",
]
