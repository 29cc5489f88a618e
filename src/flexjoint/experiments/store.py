"""Results that survive interruption: Parquet parts under ``DIR/results/``.

Rows are appended in batches as cases finish; each batch is one Parquet file (pyarrow), written
to a hidden temporary name in the same folder and moved into place with :func:`os.replace`, so a
reader sees whole parts only. ``pandas.read_parquet(DIR / "results")`` reads all parts as one
table (pyarrow ignores names starting with "." or "_", so a temporary file left by a crash is not
read). Every part has the same, explicit schema (:func:`arrow_schema`); rows are keyed by
``case_id``, one per case: a sweep holds its folder's lock (:class:`flexjoint._io.OutputLock`)
while it appends, and the only rows ever replaced are those of cases whose worker was lost
(status "error", message starting with :data:`WORKER_LOST`): :meth:`ResultStore.drop_lost`
rewrites each part that holds some without them (one atomic replace per part) before
``--resume`` runs those cases again. A folder that holds anything but parts (a foreign
``notes.txt``) is refused before any work.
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

__all__ = ["ResultStore", "arrow_schema", "case_columns", "table_row", "table_columns", "read_results",
           "WORKER_LOST", "is_lost"]

#: How the error of a case whose worker process died (a pool's BrokenProcessPool, Dask's
#: KilledWorker) begins: not a result of the case; ``--resume`` runs such cases again.
WORKER_LOST = "worker lost"


def is_lost(status: Any, error: Any) -> bool:
    """Whether a row is an error row of a lost worker (:data:`WORKER_LOST`)."""
    return status == "error" and isinstance(error, str) and error.startswith(WORKER_LOST)


def _part_files(d: Path) -> list[Path]:
    return sorted(p for p in d.glob("part-*.parquet") if p.is_file() and not p.is_symlink())


def _foreign(d: Path) -> list[str]:
    """Entries of a results folder that are not parts nor hidden temporary files."""
    return sorted(p.name for p in d.iterdir()
                  if not p.name.startswith((".", "_")) and not (p.name.startswith("part-")
                                                                and p.name.endswith(".parquet") and p.is_file()))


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
    import pyarrow as pa
    import pyarrow.parquet as pq

    d = Path(directory)
    parts = _part_files(d) if d.is_dir() else []
    if not parts:
        return None
    try:  # the parts only: a file the user put beside them is not read
        df = pa.concat_tables([pq.read_table(p) for p in parts]).to_pandas()
    except Exception as exc:  # pyarrow raises several types for a bad part
        raise ResultFileError(f"{d}: cannot read the Parquet parts ({type(exc).__name__}: {exc})") from None
    return df.drop_duplicates("case_id", keep="first").reset_index(drop=True)


class ResultStore:
    """Append-only Parquet parts in ``directory`` with a fixed schema.

    Parameters
    ----------
    directory : path
        The ``results/`` folder (created when the first part is written).
    metric_columns : list of str
        The metric columns every row is reindexed to (missing: NaN).
    batch_rows, batch_seconds : int, float
        A part is written when this many rows are buffered, or when the oldest buffered row is
        this old, and always by :meth:`flush`.
    """

    def __init__(self, directory: str | os.PathLike, metric_columns: list[str], *, batch_rows: int = 16,
                 batch_seconds: float = 5.0) -> None:
        self.directory = Path(directory)
        if os.path.lexists(self.directory) and not self.directory.is_dir():
            raise OutputPathError(f"{self.directory}: is not a folder (a sweep keeps its results there); "
                                  "remove it or choose another --out")
        self.schema = arrow_schema(metric_columns)
        self.metric_columns = list(metric_columns)
        self.batch_rows, self.batch_seconds = int(batch_rows), float(batch_seconds)
        self._rows: list[dict[str, Any]] = []
        self._since = 0.0
        self._check_existing()

    def _parts(self) -> list[Path]:
        return _part_files(self.directory) if self.directory.is_dir() else []

    def _check_existing(self) -> None:
        import pyarrow.parquet as pq

        if self.directory.is_dir():
            foreign = _foreign(self.directory)
            if foreign:
                raise ResultFileError(f"{self.directory}: holds {foreign[0]!r}, which is not a results part; a "
                                      "results folder holds only part-*.parquet files: move it elsewhere")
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

    def case_ids(self, *, lost: bool = True) -> set[str]:
        """Ids of the cases already stored (``lost=False``: without the cases whose worker was
        lost, which ``--resume`` runs again)."""
        import pyarrow.parquet as pq

        ids: set[str] = set()
        for p in self._parts():
            t = pq.read_table(p, columns=["case_id", "status", "error"]).to_pydict()
            ids.update(i for i, s, e in zip(t["case_id"], t["status"], t["error"]) if lost or not is_lost(s, e))
        return ids

    def drop_lost(self) -> int:
        """Remove the rows of cases whose worker was lost (:func:`is_lost`) from the parts: each
        part that holds some is rewritten without them (to a hidden name, then
        :func:`os.replace`), or removed when nothing else is in it. Returns the rows dropped."""
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        dropped = 0
        for p in self._parts():
            t = pq.read_table(p)
            lost = pc.and_(pc.equal(t["status"], "error"), pc.starts_with(t["error"], WORKER_LOST))
            n = pc.sum(pc.cast(lost, "int64")).as_py() or 0
            if not n:
                continue
            keep = t.filter(pc.invert(lost))
            if keep.num_rows == 0:
                p.unlink()
            else:
                tmp = p.with_name(f".{p.name}.tmp")
                try:
                    pq.write_table(keep, tmp)
                    os.replace(tmp, p)
                except BaseException:
                    tmp.unlink(missing_ok=True)
                    raise
            dropped += n
        return dropped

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
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{self.directory}: cannot create the results folder ({exc.strerror})") from None
        seqs = [int(q.name.split("-")[1]) for q in self._parts() if q.name.split("-")[1].isdigit()]
        seq = max(seqs, default=-1) + 1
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
