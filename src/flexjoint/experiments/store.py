"""Results that survive interruption: Parquet parts under ``DIR/results/``.

Rows are appended in batches as cases finish; each batch is one Parquet file (pyarrow), written
to a hidden temporary name in the same folder and moved into place with :func:`os.replace`, so a
reader sees whole parts only. ``pandas.read_parquet(DIR / "results")`` reads all parts as one
table (pyarrow ignores names starting with "." or "_", so a temporary file left by a crash is not
read). Every part has the same, explicit schema (:func:`arrow_schema`); rows are keyed by
``case_id``.
"""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..errors import OutputPathError, ResultFileError
from .case import CASE_FIELDS, FIELD_KINDS, Case

__all__ = ["ResultStore", "arrow_schema", "case_columns", "table_row", "table_columns", "read_results"]


def _text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, tuple) and v and isinstance(v[0], tuple):
        return ",".join(f"{a:g}:{b:g}" for a, b in v)
    if isinstance(v, tuple):
        return ",".join(str(x) if isinstance(x, str) else repr(float(x)) for x in v)
    return str(v)


def case_columns(case: Case) -> dict[str, Any]:
    """A case's fields as table scalars, by their kind (:data:`~flexjoint.experiments.case.FIELD_KINDS`):
    text fields as text (tuples comma-joined, "" for None: the source's spring data, an
    unlimited torque, the default windows), None numbers as NaN (``gravity``: the source's;
    ``omega_o``, ``omega_c``, ``lam``, ``dt``: the design's choice)."""
    out: dict[str, Any] = {}
    for k in CASE_FIELDS:
        v, kind = getattr(case, k), FIELD_KINDS[k]
        if kind == "text":
            out[k] = _text(v)
        elif kind == "int":
            out[k] = int(v)
        elif kind == "bool":
            out[k] = bool(v)
        else:
            out[k] = float("nan") if v is None else float(v)
    return out


def arrow_schema(metric_columns: Iterable[str]):
    """The pyarrow schema of a results table with these metric columns."""
    import pyarrow as pa  # optional heavy dependency of the tables, loaded when a store is made

    kinds = {"text": pa.string(), "int": pa.int64(), "bool": pa.bool_(), "float": pa.float64()}
    fields = [pa.field("case_id", pa.string())]
    for k in CASE_FIELDS:
        fields.append(pa.field(k, kinds[FIELD_KINDS[k]]))
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string())]
    fields += [pa.field(c, pa.float64()) for c in metric_columns]
    fields.append(pa.field("wall_time_s", pa.float64()))
    return pa.schema(fields)


def table_row(case: Case, row: dict[str, Any], metric_columns: Iterable[str]) -> dict[str, Any]:
    """A case's row on the table's columns: ``case_id``, case fields, ``status``, ``error``, the
    metric columns (NaN where the row has none, e.g. a failed case), ``wall_time_s``."""
    out = {"case_id": case.case_id, **case_columns(case), "status": str(row.get("status", "error")),
           "error": str(row.get("error", ""))}
    for c in metric_columns:
        v = row.get(c, np.nan)
        out[c] = float(v) if v is not None else np.nan
    out["wall_time_s"] = float(row.get("wall_time_s", np.nan))
    return out


def table_columns(metric_columns: Iterable[str]) -> list[str]:
    """All column names of a results table, in order."""
    return ["case_id", *CASE_FIELDS, "status", "error", *metric_columns, "wall_time_s"]


def read_results(directory: str | os.PathLike):
    """All parts under ``directory`` (a ``results/`` folder) as one DataFrame, one row per
    ``case_id`` (the first part's row kept if a case was stored twice)."""
    import pandas as pd

    d = Path(directory)
    if not d.is_dir() or not any(d.glob("part-*.parquet")):
        return None
    try:
        df = pd.read_parquet(d)
    except Exception as exc:  # pyarrow raises several types for a bad part
        raise ResultFileError(f"{d}: cannot read the Parquet parts ({type(exc).__name__}: {exc})") from None
    return df.drop_duplicates("case_id", keep="first").reset_index(drop=True)


class ResultStore:
    """Append-only Parquet parts in ``directory`` with a fixed schema.

    Parameters
    ----------
    directory : path
        The ``results/`` folder (created).
    metric_columns : list of str
        The metric columns every row is reindexed to (missing: NaN).
    batch_rows, batch_seconds : int, float
        A part is written when this many rows are buffered, or when the oldest buffered row is
        this old, and always by :meth:`flush`.
    """

    def __init__(self, directory: str | os.PathLike, metric_columns: list[str], *, batch_rows: int = 16,
                 batch_seconds: float = 5.0) -> None:
        self.directory = Path(directory)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{self.directory}: cannot create the results folder ({exc.strerror})") from None
        self.schema = arrow_schema(metric_columns)
        self.metric_columns = list(metric_columns)
        self.batch_rows, self.batch_seconds = int(batch_rows), float(batch_seconds)
        self._rows: list[dict[str, Any]] = []
        self._since = 0.0
        self._check_existing()

    def _parts(self) -> list[Path]:
        return sorted(self.directory.glob("part-*.parquet"))

    def _check_existing(self) -> None:
        import pyarrow.parquet as pq

        parts = self._parts()
        if parts:
            try:
                old = pq.read_schema(parts[0])
            except Exception as exc:
                raise ResultFileError(f"{parts[0]}: not a readable Parquet part ({exc})") from None
            if old.names != self.schema.names:
                raise ResultFileError(
                    f"{self.directory}: holds results with other columns (a different spec or robot); "
                    "use another --out folder or remove it")

    def case_ids(self) -> set[str]:
        """Ids of the cases already stored."""
        import pyarrow.parquet as pq

        ids: set[str] = set()
        for p in self._parts():
            ids.update(pq.read_table(p, columns=["case_id"]).column(0).to_pylist())
        return ids

    def add(self, case: Case, row: dict[str, Any]) -> None:
        """Buffer one finished case; writes a part when the batch is full or old enough."""
        if not self._rows:
            self._since = time.monotonic()
        self._rows.append(self.full_row(case, row))
        if len(self._rows) >= self.batch_rows or time.monotonic() - self._since >= self.batch_seconds:
            self.flush()

    def full_row(self, case: Case, row: dict[str, Any]) -> dict[str, Any]:
        """``row`` on the store's columns (:func:`table_row`)."""
        return table_row(case, row, self.metric_columns)

    def flush(self) -> Path | None:
        """Write the buffered rows as one part (atomically); returns its path or None."""
        if not self._rows:
            return None
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(self._rows, schema=self.schema)
        seq = len(self._parts())
        name = f"part-{seq:06d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.directory / f".{name}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.directory / name)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._rows = []
        return self.directory / name

    def read(self):
        """The stored table (see :func:`read_results`)."""
        return read_results(self.directory)
