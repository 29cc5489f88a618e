"""Where cases run: :class:`LocalExecutor` (a process pool on this machine; the default, nothing
to start) and :class:`DaskExecutor` (``distributed``: a running cluster, or a ``LocalCluster``
of worker processes on loopback). Both run the same case function
(:func:`flexjoint.experiments.run.run_case`) and stream ``(row, result)`` pairs back as cases
finish, in completion order.

Batching hook: an executor receives the whole list of cases; a future version can group cases
that share a robot and a scheme into one ensemble call of the simulator inside a worker, and
still yield one row per case.
"""

from __future__ import annotations

import os
import uuid
from typing import Any, Iterator, Sequence

from ..errors import InvalidArgument
from .case import Case, checked_dt
from .run import run_case

__all__ = ["Executor", "LocalExecutor", "DaskExecutor", "make_executor", "warm_up"]


def warm_up(case: Case) -> None:
    """Compile (or load from numba's on-disk cache) the loop kernels with a 10-period run of
    ``case``, so that worker processes sharing this source tree only load the cache."""
    length = 10 * checked_dt(case.dt)  # an unset dt (the design's) divides the checks' period
    run_case(case.replace(duration=length, log_every=1, windows=((0.0, length),)))


def _error_row(case: Case, exc: BaseException) -> dict[str, Any]:
    return {"case_id": case.case_id, "status": "error", "error": f"{type(exc).__name__}: {exc}",
            "wall_time_s": float("nan")}


class Executor:
    """Runs cases; :meth:`run` yields ``(case, row, result_or_None)`` as cases finish."""

    name = "executor"

    def run(self, cases: Sequence[Case], keep: bool = False) -> Iterator[tuple[Case, dict, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        """Release workers (idempotent)."""

    def describe(self) -> str:
        return self.name

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalExecutor(Executor):
    """A pool of ``workers`` spawned processes (1: run in this process, in plan order).

    Spawn, not fork: the parent has used OpenMP (Pinocchio), which ``fork()`` would break.
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        w = min(2, os.cpu_count() or 1) if workers is None else workers
        if isinstance(w, bool) or not isinstance(w, int) or w < 1:
            raise InvalidArgument("workers", f"must be an integer ≥ 1, got {workers!r}")
        self.workers = w
        self._pool = None

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker{'s' if self.workers > 1 else ''}"

    def run(self, cases, keep=False):
        cases = list(cases)
        if not cases:
            return
        if self.workers == 1 or len(cases) == 1:
            for c in cases:
                row, res = run_case(c, keep=True)
                yield c, row, res if keep else None
            return
        import concurrent.futures as cf
        import multiprocessing as mp

        warm_up(cases[0])
        self._pool = cf.ProcessPoolExecutor(max_workers=min(self.workers, len(cases)),
                                            mp_context=mp.get_context("spawn"))
        finished = False
        try:
            futs = {self._pool.submit(run_case, c, keep): c for c in cases}
            for fut in cf.as_completed(futs):
                c = futs.pop(fut)
                try:
                    out = fut.result()
                except Exception as exc:  # a worker that died: the case is an error row
                    yield c, _error_row(c, exc), None
                    continue
                row, res = out if keep else (out, None)
                yield c, row, res
            finished = True
        finally:
            self.close(terminate=not finished)

    def close(self, terminate: bool = False) -> None:
        """Shut the pool down; with ``terminate`` (an interrupted run) stop the running cases too
        instead of waiting for them."""
        if self._pool is not None:
            procs = list(getattr(self._pool, "_processes", {}).values()) if terminate else []
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # the executor has no public way to stop running work
                p.terminate()
            self._pool = None


class DaskExecutor(Executor):
    """Dask ``distributed``: join the scheduler at ``address`` (``tcp://HOST:PORT``), or start a
    ``LocalCluster(n_workers, processes=True, threads_per_worker=1)`` on 127.0.0.1 (no dashboard).

    Tasks that were on a worker that died are rescheduled by the scheduler (up to
    ``distributed.scheduler.allowed-failures`` times); each case yields exactly one row.
    """

    name = "dask"

    def __init__(self, address: str | None = None, n_workers: int | None = None, *,
                 timeout: float = 30.0) -> None:
        from distributed import Client, LocalCluster

        if (address is None) == (n_workers is None):
            raise InvalidArgument("executor", "give exactly one of a scheduler address or a LocalCluster size")
        self._cluster = None
        if address is not None:
            if not isinstance(address, str) or "://" not in address and ":" not in address:
                raise InvalidArgument("--scheduler", f"expected tcp://HOST:PORT, got {address!r}")
            try:
                self.client = Client(address, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise InvalidArgument("--scheduler", f"cannot reach a Dask scheduler at {address}: {exc}") from None
            self.address = address
        else:
            if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
                raise InvalidArgument("--dask-local", f"must be an integer ≥ 1, got {n_workers!r}")
            self._cluster = LocalCluster(n_workers=n_workers, processes=True, threads_per_worker=1,
                                         dashboard_address=None, host="127.0.0.1")
            self.client = Client(self._cluster)
            self.address = self._cluster.scheduler_address
        self.n_workers = n_workers

    def describe(self) -> str:
        what = f"LocalCluster of {self.n_workers}" if self._cluster is not None else "cluster"
        return f"dask {what} at {self.address}, {len(self.client.scheduler_info()['workers'])} workers"

    def worker_pids(self) -> dict[str, int]:
        """Worker address → process id."""
        return self.client.run(os.getpid)

    def run(self, cases, keep=False):
        from distributed import as_completed

        cases = list(cases)
        if not cases:
            return
        if self._cluster is not None:
            warm_up(cases[0])  # the workers share this source tree's numba cache
        token = uuid.uuid4().hex[:8]
        keys = [f"flexjoint-case-{c.case_id}-{token}" for c in cases]
        futs = self.client.map(run_case, cases, keep=keep, key=keys, pure=False)
        by_key = {f.key: c for f, c in zip(futs, cases)}
        try:
            for fut in as_completed(futs):
                c = by_key[fut.key]
                try:
                    out = fut.result()
                except Exception as exc:  # e.g. KilledWorker after too many worker deaths
                    yield c, _error_row(c, exc), None
                    continue
                finally:
                    fut.release()
                row, res = out if keep else (out, None)
                yield c, row, res
        finally:
            for f in futs:
                f.cancel()

    def close(self) -> None:
        client, self.client = getattr(self, "client", None), None
        if client is not None:
            client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  dask_local: int | None = None) -> Executor:
    """The executor the command-line options ask for (at most one of them given)."""
    given = [k for k, v in (("--workers", workers), ("--scheduler", scheduler), ("--dask-local", dask_local))
             if v is not None]
    if len(given) > 1:
        raise InvalidArgument(given[1], f"give only one of --workers, --scheduler, --dask-local (got {', '.join(given)})")
    if scheduler is not None:
        return DaskExecutor(address=scheduler)
    if dask_local is not None:
        return DaskExecutor(n_workers=dask_local)
    return LocalExecutor(workers)
