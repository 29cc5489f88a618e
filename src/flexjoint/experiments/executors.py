"""Where cases run: :class:`LocalExecutor` (a process pool on this machine; the default, nothing
to start) and :class:`DaskExecutor` (``distributed``: a running cluster, or a ``LocalCluster``
of worker processes on loopback). Both run the same case function
(:func:`flexjoint.experiments.run.run_case`) and stream ``(row, result)`` pairs back as cases
finish, in completion order.

Lost workers are not results. A case whose worker process died (the pool's
``BrokenProcessPool``: killed, out of memory, a crash in compiled code) is run again in a new
pool, alone, up to :data:`MAX_ATTEMPTS` times in all; Dask reschedules a case whose worker was
lost itself (``distributed.scheduler.allowed-failures``). A case that still has no result then is
an error row whose message begins with :data:`~flexjoint.experiments.store.WORKER_LOST`, which
``--resume`` runs again. A case whose own run raised is an error row of
:func:`~flexjoint.experiments.run.run_case` and stays one.

Worker processes never see a terminal's Ctrl-C: while an executor is open, the processes
``multiprocessing`` spawns (pool workers, Dask's worker processes) start in a session of their own
(:func:`own_sessions`), so SIGINT sent to the terminal's process group reaches the main process
alone, from the first instant of their start; the main process handles it and stops them. They
also ignore SIGINT, and end when the main process is gone, however it ended (SIGKILL included): a
watchdog thread in each compares ``os.getppid()`` with the main process's pid
(:func:`watch_parent`).

Batching hook: an executor receives the whole list of cases; a future version can group cases
that share a robot and a scheme into one ensemble call of the simulator inside a worker, and
still yield one row per case.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import signal
import subprocess
import threading
import time
import uuid
from typing import Any, Iterator, Sequence

from .. import _io
from ..errors import InvalidArgument, InvalidArgumentType
from .case import Case, checked_dt
from .run import run_case
from .store import WORKER_LOST

__all__ = ["Executor", "LocalExecutor", "DaskExecutor", "make_executor", "warm_up", "watch_parent",
           "check_address", "own_sessions", "MAX_ATTEMPTS"]

#: Runs of a case whose worker process died, in all, before it is an error row ("worker lost").
MAX_ATTEMPTS = 3
#: Seconds between two looks of a worker's watchdog at its parent.
WATCH_PERIOD = 0.5


def watch_parent(parent: int, ignore_sigint: bool = True) -> None:
    """In a worker process: end it (``os._exit``) as soon as its parent ``parent`` is gone (a
    daemon thread polls ``os.getppid()``; a process whose parent died is re-parented), and
    ignore SIGINT (the parent handles Ctrl-C). Idempotent; a pool initializer and a Dask worker
    plugin call it."""
    if ignore_sigint and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if getattr(watch_parent, "_started", False):
        return
    watch_parent._started = True  # type: ignore[attr-defined]

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCH_PERIOD)
        os._exit(1)  # the parent is gone: nobody wants this work any more

    threading.Thread(target=watch, name="flexjoint-parent-watchdog", daemon=True).start()


def _spawnv_passfds_new_session(path: str, args: list[str], passfds: Sequence[int]) -> int:
    """:func:`multiprocessing.util.spawnv_passfds` (how the ``spawn`` start method starts a child:
    ``path`` executed with ``args``, only ``passfds`` kept open), the child in a new session."""
    proc = subprocess.Popen(args, executable=path, pass_fds=tuple(sorted(map(int, passfds))), close_fds=True,
                            restore_signals=False, start_new_session=True)
    # multiprocessing waits for this pid itself (os.waitpid); the Popen object must never reap it
    # (its finalizer would, through subprocess's list of unwaited children), so it is marked done
    proc.returncode = 0
    if not any("resource_tracker" in os.fsdecode(a) for a in args):  # the process-wide helper is nobody's worker
        for record in list(_spawned_records):
            record.append(proc.pid)
    return proc.pid


def _our_child(pid: int) -> bool:
    """Whether ``pid`` is still a child of this process (a pid recorded earlier in a long run may
    belong to somebody else by now); without ``/proc`` (not Linux) the record is trusted."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return not os.path.isdir("/proc")
    return int(stat.rsplit(b")", 1)[1].split()[1]) == os.getpid()  # "pid (comm) state ppid ..."


#: Lists that :func:`_spawnv_passfds_new_session` appends each child's pid to (see DaskExecutor).
_spawned_records: list[list[int]] = []
_sessions_lock = threading.Lock()
_sessions_users = 0
_sessions_saved: Any = None


@contextlib.contextmanager
def own_sessions() -> Iterator[None]:
    """While open, every process the ``spawn`` (and ``forkserver``) start method of
    :mod:`multiprocessing` starts in this process begins in a session of its own (``setsid``).

    A terminal's Ctrl-C is SIGINT to its foreground process group; children in another session are
    not in it, so the main process alone receives it, also in the first second of a child's start
    (before the child could set SIGINT aside itself) and while Dask's LocalCluster starts. Nested
    and thread-safe (a count); on exit the standard function is back.
    """
    import multiprocessing.popen_spawn_posix as mp_spawn
    import multiprocessing.util as mp_util

    global _sessions_users, _sessions_saved
    with _sessions_lock:
        if _sessions_users == 0:
            _sessions_saved = (mp_util.spawnv_passfds, mp_spawn.Popen._launch)
            mp_util.spawnv_passfds = _spawnv_passfds_new_session
            mp_spawn.Popen._launch = _launch_whole(mp_spawn.Popen._launch)
        _sessions_users += 1
    try:
        yield
    finally:
        with _sessions_lock:
            _sessions_users -= 1
            if _sessions_users == 0:
                mp_util.spawnv_passfds, mp_spawn.Popen._launch = _sessions_saved
                _sessions_saved = None


def _launch_whole(launch: Any) -> Any:
    """``multiprocessing``'s spawn ``Popen._launch`` (start the child, then write it its
    preparation data through a pipe) with a SIGINT/SIGTERM in between raised after the write
    (:func:`flexjoint._io.interrupts_deferred`): a Ctrl-C at the instant a pool worker starts made
    the child read an empty pipe and print ``EOFError: Ran out of input`` on the user's terminal
    (seen at the first of the ten start moments of the slow signal test, on a clean-clone CI run)."""
    def whole(self: Any, process_obj: Any) -> Any:
        with _io.interrupts_deferred():
            return launch(self, process_obj)

    return whole


#: Exceptions of a Dask future whose case has no result because a worker (or the scheduler) was lost.
_DASK_LOST = ("KilledWorker", "FutureCancelledError", "CancelledError", "CommClosedError")


def _allowed_failures() -> int:
    import dask

    return int(dask.config.get("distributed.scheduler.allowed-failures", 3))


def _lost_row(case: Case, exc: BaseException, attempts: int) -> dict[str, Any]:
    return {"case_id": case.case_id, "status": "error",
            "error": f"{WORKER_LOST}: the worker process running this case died {attempts} time"
                     f"{'s' if attempts > 1 else ''} ({type(exc).__name__}: {exc}); --resume runs it again",
            "wall_time_s": float("nan")}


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
        warm_up(cases[0])
        finished = False
        spawned: list[int] = []  # every worker this run started, registered or not (own_sessions)
        try:
            with own_sessions():
                _spawned_records.append(spawned)
                try:
                    yield from self._pooled(cases, keep)
                finally:
                    _spawned_records.remove(spawned)
                finished = True
        finally:
            self.close(terminate=not finished, pids=spawned)

    def _new_pool(self, n: int):
        import concurrent.futures as cf
        import multiprocessing as mp

        self.close(terminate=True, wait=True)
        self._pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                            initializer=watch_parent, initargs=(os.getpid(),))
        return self._pool

    def _pooled(self, cases: list[Case], keep: bool):
        """At most ``workers`` cases in flight (so a dead worker is charged to the cases that were
        running); a case charged once is retried alone in a new pool."""
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool

        queue, retry = list(cases), []
        attempts = {c.case_id: 0 for c in cases}
        size = min(self.workers, len(cases))
        pool, running = self._new_pool(size), {}
        respawns = 0  # pools in a row that could not even start a worker
        while queue or retry or running:
            try:
                while queue and not retry and len(running) < self.workers \
                        and not any(attempts[c.case_id] for c in running.values()):
                    fut = pool.submit(run_case, queue[0], keep)
                    running[fut] = queue.pop(0)
                if retry and not running:
                    fut = pool.submit(run_case, retry[0], keep)
                    running[fut] = retry.pop(0)
            except (BrokenProcessPool, OSError, ValueError) as exc:
                # a worker died while idle (BrokenProcessPool), or the pool could not spawn one
                # (multiprocessing's "bad value(s) in fds_to_keep" when a killed pool's pipes are
                # still being torn down): nothing was lost, start again, a bounded number of times
                respawns += not isinstance(exc, BrokenProcessPool)
                if respawns > MAX_ATTEMPTS:
                    raise
                lost, running = list(running.values()), {}
                retry[:0] = [c for c in lost if attempts[c.case_id]]
                queue[:0] = [c for c in lost if not attempts[c.case_id]]
                pool = self._new_pool(size)
                continue
            respawns = 0
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            died: list[tuple[Case, BaseException]] = []
            for fut in done:
                c = running.pop(fut)
                try:
                    out = fut.result()
                except BrokenProcessPool as exc:
                    died.append((c, exc))
                    continue
                except Exception as exc:  # the result could not come back: an error row
                    yield c, _error_row(c, exc), None
                    continue
                row, res = out if keep else (out, None)
                yield c, row, res
            if not died:
                continue
            died += [(c, died[0][1]) for c in running.values()]  # in flight: they died with the pool
            running = {}
            for c, exc in died:
                attempts[c.case_id] += 1
                if attempts[c.case_id] >= MAX_ATTEMPTS:
                    yield c, _lost_row(c, exc, attempts[c.case_id]), None
                else:
                    retry.append(c)
            pool = self._new_pool(size)

    def close(self, terminate: bool = False, wait: bool = False, pids: Sequence[int] = ()) -> None:
        """Shut the pool down; with ``terminate`` (an interrupted run) stop the running cases too
        instead of waiting for them, and first every process of ``pids`` (the workers the run
        started); with ``wait`` return only once the pool's processes and its management thread
        are gone (before a new pool: a pool torn down while the next one spawns can close the
        new one's pipes).

        The workers are stopped *before* the pool is shut down: a worker still starting when the
        pool's queues and their semaphores are gone prints a traceback on the user's terminal
        (``FileNotFoundError`` rebuilding a ``SemLock``, measured in 1 of 40 Ctrl-Cs at the first
        instant of the start), while a SIGTERM ends it silently wherever it is.

        An interrupted pool's management thread is then taken out of CPython's exit hook
        (:func:`_forget_wakeup`): about 1 in 20 Ctrl-Cs at the first instant of the start printed
        ``OSError: [Errno 9] Bad file descriptor`` from that hook before (none in 120 since)."""
        if self._pool is not None:
            procs = list(getattr(self._pool, "_processes", {}).values()) if terminate else []
            if terminate:
                for pid in set(pids) - {p.pid for p in procs}:  # started, not yet in the pool's table
                    if _our_child(pid):
                        with contextlib.suppress(ProcessLookupError, PermissionError):
                            os.kill(pid, signal.SIGTERM)
                for p in procs:  # the executor has no public way to stop running work
                    p.terminate()
            manager = getattr(self._pool, "_executor_manager_thread", None)
            self._pool.shutdown(wait=False, cancel_futures=True)
            if terminate and manager is not None:
                _forget_wakeup(manager)
            if wait:
                for p in procs:
                    p.join(timeout=10)
                self._pool.shutdown(wait=True)
            self._pool = None


def _forget_wakeup(manager) -> None:
    """Take an interrupted pool's management thread out of CPython's exit hook.

    At exit, ``concurrent.futures.process._python_exit`` writes to the wake-up pipe of every pool's
    management thread still registered, without the lock under which that thread closes the
    pipe when it ends (CPython 3.11; 3.12 added the lock): a thread ending just then (an
    interrupted pool's does, its workers stopped) makes the write fail with ``OSError: [Errno 9]
    Bad file descriptor``, printed on the user's terminal. The thread was woken by ``shutdown``
    already and ends on its own; the interpreter still joins it (it is not a daemon), only the
    hook no longer writes to its pipe."""
    from concurrent.futures import process as _cfp  # lazy: only an interrupted pool needs it

    wakeups = getattr(_cfp, "_threads_wakeups", None)
    if wakeups is not None:
        with contextlib.suppress(KeyError, TypeError):
            del wakeups[manager]


#: Scheduler addresses :class:`DaskExecutor` accepts: ``[tcp://|tls://]HOST:PORT``.
_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+)"
                      r"(?::(?P<port>[^\s:/]*))?$")


def check_address(address: Any, argument: str = "--scheduler") -> str:
    """A Dask scheduler address, ``tcp://HOST:PORT`` (``tls://`` too; ``HOST:PORT`` means tcp).

    Raises
    ------
    InvalidArgument, InvalidArgumentType
        Naming ``argument``: not a text, another scheme (``http://`` is a dashboard, not a
        scheduler), no host, no port or a port outside 1…65535.
    """
    if not isinstance(address, str):
        raise InvalidArgumentType(argument, f"expected a scheduler address tcp://HOST:PORT, got {address!r}")
    m = _ADDRESS.match(address.strip())
    want = "expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)"
    if m is None:
        raise InvalidArgument(argument, f"{want}, got {address!r}")
    scheme, port = (m["scheme"] or "tcp").lower(), m["port"]
    if scheme not in ("tcp", "tls"):
        raise InvalidArgument(argument, f"unknown address scheme {scheme!r} in {address!r}: {want} (a Dask "
                                        "scheduler speaks tcp or tls; http:// is its dashboard)")
    if port is None or port == "":
        raise InvalidArgument(argument, f"no port in {address!r}: {want}")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InvalidArgument(argument, f"port {port!r} in {address!r} is not an integer in 1…65535: {want}")
    return f"{scheme}://{m['host']}:{int(port)}"


def _connect(address: str, timeout: float):
    """A ``distributed.Client`` on ``address``, or InvalidArgument naming ``--scheduler`` within
    ``timeout`` (+ a few seconds) whatever listens there: the client is made on a helper thread,
    so a server that accepts and never answers (an HTTP server) cannot hold the command."""
    from distributed import Client

    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=timeout)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            box["error"] = exc

    t = threading.Thread(target=connect, name="flexjoint-dask-connect", daemon=True)
    t.start()
    t.join(timeout + 2.0)
    if "client" in box:
        return box["client"]
    exc = box.get("error")
    why = f"{type(exc).__name__}: {exc}" if exc is not None else f"no answer within {timeout:g} s"
    raise InvalidArgument("--scheduler", f"cannot reach a Dask scheduler at {address} ({why}); is a scheduler "
                                         "listening there (not its dashboard or another server)?")


def _parent_watch(parent: int):
    """A Dask worker plugin that runs :func:`watch_parent` (parent watchdog, SIGINT ignored) in
    every worker of a LocalCluster, also in the ones its nannies restart (made here:
    ``distributed`` is optional)."""
    from distributed import WorkerPlugin

    class ParentWatch(WorkerPlugin):
        name = "flexjoint-parent-watch"

        def setup(self, worker: Any) -> None:  # in the worker process's main thread (its event loop)
            watch_parent(parent)

    return ParentWatch()


@contextlib.contextmanager
def _quiet_logger(name: str) -> Iterator[None]:
    """The logger ``name`` (and its children) silent for the block."""
    logger = logging.getLogger(name)
    old, logger.disabled = logger.disabled, True
    saved = {n: lg.disabled for n, lg in logging.Logger.manager.loggerDict.items()
             if isinstance(lg, logging.Logger) and n.startswith(name + ".")}
    for n in saved:
        logging.getLogger(n).disabled = True
    try:
        yield
    finally:
        logger.disabled = old
        for n, was in saved.items():
            logging.getLogger(n).disabled = was


def _discard(cluster: Any) -> None:
    """Close a LocalCluster whose start did not finish (its constructor never returned), as far
    as it lets itself be closed within a few seconds, and take it off ``distributed``'s list of
    clusters to close at exit (which would otherwise print a traceback about workers still
    starting). Its worker processes end with this process in any case: each watches a pipe from
    it."""
    from distributed.deploy.spec import SpecCluster

    with contextlib.suppress(Exception):
        cluster.close(timeout=5)
    SpecCluster._instances.discard(cluster)


#: Seconds an interrupted LocalCluster start is given to finish, so that it can be closed cleanly.
START_GRACE = 30.0


def _start_local_cluster(n_workers: int):
    """``LocalCluster(n_workers)`` on 127.0.0.1, started on a helper thread.

    A SIGINT or SIGTERM in the main thread meanwhile does not tear the start apart halfway (which
    leaves worker processes spawning after this process has gone on to exit: each then prints
    multiprocessing's "EOFError: Ran out of input"; and a half-built cluster whose close at exit
    asserts): the start is allowed to finish (at most :data:`START_GRACE` s), the cluster is
    closed, and the interrupt is raised. A start that does not finish in that time is abandoned:
    the processes it spawned are killed (before they can print anything) and it is discarded.
    """
    from distributed import LocalCluster
    from distributed.deploy.spec import SpecCluster

    box: dict[str, Any] = {}
    before, spawned = set(SpecCluster._instances), []

    def start() -> None:
        try:
            box["cluster"] = LocalCluster(n_workers=n_workers, processes=True, threads_per_worker=1,
                                          dashboard_address=None, host="127.0.0.1", silence_logs=logging.ERROR)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            box["error"] = exc

    _spawned_records.append(spawned)
    try:
        t = threading.Thread(target=start, name="flexjoint-local-cluster", daemon=True)
        t.start()
        interrupt: BaseException | None = None
        deadline = math.inf
        while t.is_alive() and time.monotonic() < deadline:
            try:
                t.join(0.05)
            except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM as _io.Terminated: let the start finish
                interrupt = interrupt or exc
                deadline = min(deadline, time.monotonic() + START_GRACE)
        if interrupt is None and "error" in box:
            raise box["error"]
        if interrupt is None:
            return box["cluster"]
        with _quiet_logger("distributed"):  # the teardown's complaints are this interruption's
            if "cluster" in box:
                with contextlib.suppress(Exception):
                    box["cluster"].close(timeout=10)
            else:
                for pid in spawned:
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
                for half_built in set(SpecCluster._instances) - before:
                    _discard(half_built)
        raise interrupt
    finally:
        _spawned_records.remove(spawned)


class DaskExecutor(Executor):
    """Dask ``distributed``: join the scheduler at ``address`` (``tcp://HOST:PORT``), or start a
    ``LocalCluster(n_workers, processes=True, threads_per_worker=1)`` on 127.0.0.1 (no dashboard).

    Tasks that were on a worker that died are rescheduled by the scheduler (up to
    ``distributed.scheduler.allowed-failures`` times); each case yields exactly one row, an
    error row "worker lost: …" (:data:`~flexjoint.experiments.store.WORKER_LOST`) when the
    scheduler gave up on it. A LocalCluster's worker processes start in sessions of their own
    (:func:`own_sessions`, from the start until :meth:`close`), ignore SIGINT and end with the
    main process (:func:`watch_parent`).
    """

    name = "dask"

    def __init__(self, address: str | None = None, n_workers: int | None = None, *,
                 timeout: float = 30.0) -> None:
        from distributed import Client

        if (address is None) == (n_workers is None):
            raise InvalidArgument("executor", "give exactly one of a scheduler address or a LocalCluster size")
        self._cluster = self._sessions = None
        if address is not None:
            address = check_address(address)
            self.client = _connect(address, timeout)
            self.address = address
        else:
            if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
                raise InvalidArgument("--dask-local", f"must be an integer ≥ 1, got {n_workers!r}")
            self._sessions = own_sessions()  # its workers (also the ones restarted later) out of Ctrl-C's way
            self._sessions.__enter__()
            try:
                self._cluster = _start_local_cluster(n_workers)
                self.client = Client(self._cluster)
                self.client.register_plugin(_parent_watch(os.getpid()))
            except BaseException:  # Ctrl-C while it started: no cluster left behind
                with _quiet_logger("distributed"):
                    self.close()
                raise
            self.address = self._cluster.scheduler_address
        self.n_workers = n_workers
        self.allowed_failures = _allowed_failures()  # as the scheduler read it (for the messages)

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
                except Exception as exc:  # KilledWorker: the scheduler gave up after worker deaths
                    lost = type(exc).__name__ in _DASK_LOST
                    yield c, (_lost_row(c, exc, 1 + self.allowed_failures) if lost else _error_row(c, exc)), None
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
        sessions, self._sessions = getattr(self, "_sessions", None), None
        if sessions is not None:
            sessions.__exit__(None, None, None)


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
