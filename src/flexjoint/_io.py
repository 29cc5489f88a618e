"""Everything flexjoint writes goes through here: strict JSON, atomic files, result sets, run
metadata, output-path checks and the signal handling that keeps folders consistent.

Writing
    :func:`atomic_open` / :func:`atomic_write`
        One file: a temporary file beside it, flushed, fsynced and renamed into place. Readers
        never see a partial file; an existing file survives a failed write.
    :func:`write_json` / :func:`to_json` / :func:`sanitize`
        The only JSON writer: NaN and ±inf become ``null``, NumPy scalars and arrays become plain
        numbers and lists, and the text is strict (``allow_nan=False``).
    :class:`ResultSet`
        Several files that belong together (``result.npz`` + ``metrics.json``, a report and its
        figures). They are staged in a hidden folder and moved into place at the end, with
        SIGINT/SIGTERM blocked during the few renames. A run that fails or is interrupted before
        that leaves the folder as it was; after it, the folder holds the complete new set. A small
        manifest (:data:`MANIFEST`) lists the set's files, so files of an earlier set of the same
        kind that the new one does not contain are removed (and reported), while files the user
        put there, or another command's set, are never touched.

One writer per folder
    :class:`OutputLock` takes an advisory ``fcntl`` lock on :data:`LOCK_NAME` inside an output
    folder for a whole command (taken after the argument checks, before any work); a second
    process on the same folder is refused at once with :class:`~flexjoint.errors.OutputBusy`,
    naming the folder and the holder's pid. The kernel drops the lock when its holder dies (even
    by SIGKILL), so a stale lock file never blocks; the file is removed at release, and a folder
    the lock had to create is removed again if the run left nothing in it.

Checking, before any work
    :func:`check_output_dir`, :func:`check_output_file`, :func:`check_distinct` raise
    :class:`~flexjoint.errors.OutputPathError` naming the argument: a file where a folder is
    needed or the reverse, a parent that is a file, a place that cannot be written (tested by
    creating and removing a probe file, so it also holds for root and read-only mounts), two
    outputs on one path.

Signals
    :func:`signals_as_exceptions` turns SIGTERM (and SIGINT) into an exception in the main thread
    (:class:`Terminated`, a ``KeyboardInterrupt``), so ``finally`` blocks remove temporary files
    and staging folders. Every such signal is counted (:func:`interrupt_count`), so code that
    turns exceptions into results (a sweep's error rows) can tell an interrupt that reached it
    in disguise; an interrupt that Python had to drop (raised inside a garbage-collector callback
    or a ``__del__``: "Exception ignored in …") is delivered again to the main thread.
    :func:`atomic_open` and :class:`ResultSet` install it for their duration
    when the process still has the default handlers; the command line installs it for the whole
    command.

Metadata
    :func:`versions` (Python and the packages the numbers depend on) and :func:`machine` (CPU,
    cores, memory, OS, load, numba threads) are the only sources of run metadata.

About 870 lines, over the house's ~600: every way of writing a file is here on purpose, so that no
writer can bypass the atomic rename, the strict JSON or the output lock.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import hashlib
import json
import math
import os
import platform
import re
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterable, Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import IO, Any

import numpy as np

from .errors import OutputBusy, OutputPathError

__all__ = [
    "LOCK_NAME",
    "MANIFEST",
    "OutputLock",
    "STAGING_PREFIX",
    "Terminated",
    "atomic_open",
    "atomic_write",
    "available_memory",
    "check_distinct",
    "check_output_dir",
    "check_output_file",
    "interrupt_count",
    "caused_by_interrupt",
    "machine",
    "read_manifest",
    "ResultSet",
    "sanitize",
    "signals_as_exceptions",
    "to_json",
    "verify_result_set",
    "versions",
    "write_json",
]

#: Name of the manifest a :class:`ResultSet` keeps in its folder.
MANIFEST = ".flexjoint-manifest.json"
#: Name of the lock file an :class:`OutputLock` holds in its folder.
LOCK_NAME = ".flexjoint-lock"
#: Prefix of the hidden staging folders of a :class:`ResultSet` (removed on every exit path).
STAGING_PREFIX = ".flexjoint-staging-"
#: Environment variable of the test hook: seconds a :class:`ResultSet` waits with its files staged
#: before it moves them into place (lets a test deliver a signal while a set is being written).
HOLD_ENV = "FLEXJOINT_TEST_HOLD_BEFORE_COMMIT"


# ----------------------------------------------------------------------------------------------
# signals


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM (or SIGINT) while
    :func:`signals_as_exceptions` is active; a ``KeyboardInterrupt``, so ordinary
    ``except Exception`` handlers do not swallow it.

    Attributes
    ----------
    signum : int
        The signal received.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


_INTERRUPTS = [0]


def interrupt_count() -> int:
    """How many SIGINT/SIGTERM :func:`signals_as_exceptions` has turned into :class:`Terminated`
    in this process so far: a change across a block of code means it was interrupted, whatever
    the exception that came out of it."""
    return _INTERRUPTS[0]


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a ``KeyboardInterrupt`` (SIGINT, or :class:`Terminated`) is ``exc`` or in its
    cause/context chain: an interrupt that Python or a library re-raised as another exception
    (``RuntimeError: Error calling __set_name__`` when it lands in a class body being built, a
    ``SystemError`` of a compiled call)."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


#: Depth of :func:`interrupts_deferred` blocks open in the main thread, and the signals they held.
_DEFERRED = [0]
_PENDING: list[int] = []


def _raise_terminated(signum: int, frame: Any) -> None:
    if _DEFERRED[0]:
        _PENDING.append(signum)
        return
    _INTERRUPTS[0] += 1
    raise Terminated(signum)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """In the main thread, while :func:`signals_as_exceptions` is active: a SIGINT/SIGTERM that
    arrives in the block is raised as :class:`Terminated` when the block ends, not inside it.

    For a few milliseconds of work that must not be torn in two: ``multiprocessing`` starting a
    child and then writing it the data it starts from (torn, the child reads an empty pipe and
    prints ``EOFError: Ran out of input`` to the user's terminal). Blocking the signal with
    ``pthread_sigmask`` would not do: with other threads running, the kernel hands the signal to
    one of them and Python still runs the handler in the main thread. Nested blocks raise when
    the outermost ends.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _DEFERRED[0] += 1
    try:
        yield
    finally:
        _DEFERRED[0] -= 1
        if not _DEFERRED[0] and _PENDING:
            signum = _PENDING[0]
            _PENDING.clear()
            _INTERRUPTS[0] += 1
            raise Terminated(signum)


def _redeliver_dropped(previous: Any, unraisable: Any) -> None:
    """``sys.unraisablehook`` while :func:`signals_as_exceptions` is active: an interrupt raised
    where Python cannot propagate it (a gc callback, a ``__del__``) is sent again to the main
    thread shortly after, so it is never swallowed; everything else goes to ``previous``."""
    exc = getattr(unraisable, "exc_value", None)
    if isinstance(exc, Terminated) and signal.getsignal(exc.signum) is _raise_terminated:
        main = threading.main_thread().ident
        timer = threading.Timer(0.05, signal.pthread_kill, args=(main, exc.signum))
        timer.daemon = True
        timer.start()
        return
    previous(unraisable)


_HANDLED = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def signals_as_exceptions(force: bool = False) -> Iterator[None]:
    """SIGTERM and SIGINT raise :class:`Terminated` in the main thread for the duration.

    Parameters
    ----------
    force : bool
        Replace any handler (the command line does). Otherwise only signals that still have
        their default disposition (SIGTERM: ``SIG_DFL``; SIGINT: Python's
        ``default_int_handler``) are taken over, so an application's own handlers are kept.
        Outside the main thread this does nothing (signals are delivered to the main thread).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hook = sys.unraisablehook
    sys.unraisablehook = functools.partial(_redeliver_dropped, hook)
    saved = {}
    for sig in _HANDLED:
        current = signal.getsignal(sig)
        default = signal.SIG_DFL if sig == signal.SIGTERM else signal.default_int_handler
        if force or current is default or current is _raise_terminated:
            saved[sig] = current
            signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        sys.unraisablehook = hook


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Defer SIGINT/SIGTERM (delivered when the block ends): for the short commit of a set."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HANDLED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


# ----------------------------------------------------------------------------------------------
# JSON


def sanitize(obj: Any) -> Any:
    """A JSON-ready copy of ``obj``: NaN/±inf → None, NumPy scalars → Python numbers, arrays and
    tuples → lists, paths → strings, mapping keys → strings. Other objects are left as they are
    (``json`` then refuses them by name)."""
    if isinstance(obj, Mapping):
        return {str(k): sanitize(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [sanitize(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return sanitize(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def to_json(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text (after :func:`sanitize`), ending in a newline."""
    return json.dumps(sanitize(obj), indent=indent, allow_nan=False, ensure_ascii=False) + "\n"


# ----------------------------------------------------------------------------------------------
# single files


def _umask() -> int:
    um = os.umask(0)
    os.umask(um)
    return um


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """Open a temporary file beside ``path`` for binary writing; on success it is flushed,
    fsynced and renamed onto ``path`` (:func:`os.replace`); on any error, SIGINT or SIGTERM it is
    removed. Readers never see a partial file and an existing ``path`` survives a failed write."""
    path = Path(path)
    with signals_as_exceptions():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; outputs get the usual mode
            with os.fdopen(fd, "wb") as fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns the path."""
    with atomic_open(path) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


def write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as strict JSON (NaN/inf → null, :func:`sanitize`) to ``path`` atomically."""
    return atomic_write(path, to_json(obj, indent=indent))


# ----------------------------------------------------------------------------------------------
# output-path checks (before any work)


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_links(path: Path, argument: str, shown: Path) -> None:
    """No component of ``path`` is a symlink that leads nowhere (dangling, or a loop)."""
    p = path
    while p != p.parent:
        if os.path.islink(p) and not p.exists():
            try:
                os.stat(p)
                why = "leads nowhere"
            except OSError as exc:
                why = ("is a symlink loop" if exc.errno == errno.ELOOP
                       else f"is a symlink to {os.readlink(p)}, which does not exist")
            raise OutputPathError(f"{argument} {shown}: {p} {why}; remove the link or point it at a "
                                  "folder, or choose another path")
        p = p.parent


def _probe_writable(folder: Path, argument: str, shown: Path) -> None:
    """Create and remove a probe file in ``folder`` (os.access is wrong for root and read-only
    mounts)."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".flexjoint-probe-")
    except OSError as exc:
        raise OutputPathError(
            f"{argument} {shown}: cannot write in {folder} ({exc.strerror or exc}); "
            "choose a folder you can write to") from None
    os.close(fd)
    os.unlink(probe)


def _check_ancestors(path: Path, argument: str, shown: Path) -> None:
    """The nearest existing ancestor of a path that does not exist must be a writable folder."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise OutputPathError(
            f"{argument} {shown}: {base} is a file, so {path.relative_to(base)} cannot be created "
            "under it; choose a path whose parents are folders")
    _probe_writable(base, argument, shown)


def check_output_dir(path: str | os.PathLike, argument: str,
                     names: Iterable[str] = ()) -> Path:
    """Check that ``path`` can be a result folder: an existing writable folder, or a path that
    can be created (every existing parent a writable folder). Creates nothing.

    ``names``: files the run will write there; none of them may be an existing folder.

    Raises
    ------
    OutputPathError
        Naming ``argument``, the path and what would be valid.
    """
    shown = Path(path)
    p = Path(os.path.abspath(shown))
    _check_links(p, argument, shown)
    if p.exists() and not p.is_dir():
        raise OutputPathError(
            f"{argument} {shown}: is a file, not a folder; give a folder name (it is created if "
            "missing) or remove the file")
    if p.is_dir():
        _probe_writable(p, argument, shown)
        for name in (*names, MANIFEST):
            target = p / name
            if target.is_dir():
                raise OutputPathError(f"{argument} {shown}: {name} is a folder there, but this "
                                      "run writes a file of that name; remove it or choose "
                                      "another folder")
            if os.path.islink(target) and not target.exists():
                raise OutputPathError(f"{argument} {shown}: {name} there is a symlink that leads "
                                      "nowhere, where this run writes a file; remove it")
    else:
        _check_ancestors(p, argument, shown)
    return p


def check_output_file(path: str | os.PathLike, argument: str,
                      suffixes: Iterable[str] | None = None) -> Path:
    """Check that ``path`` can be written as a file (replaced atomically if it exists). Creates
    nothing.

    Parameters
    ----------
    path : path-like
    argument : str
        The option or argument that named the path (``"--json"``), for the message.
    suffixes : iterable of str, optional
        Accepted file-name endings (``(".json",)``), case-insensitive.

    Raises
    ------
    OutputPathError
        A folder where a file is needed, a wrong suffix, an unwritable place.
    """
    shown = Path(path)
    p = Path(os.path.abspath(shown))
    if p.is_dir():  # before the suffix: a folder named like a file is still a folder
        raise OutputPathError(f"{argument} {shown}: is a folder; give a file name, e.g. "
                              f"{shown / ('out' + (next(iter(suffixes)) if suffixes else ''))}")
    _check_links(p.parent, argument, shown)
    if suffixes is not None:
        ok = tuple(s.lower() for s in suffixes)
        if not p.name.lower().endswith(ok):
            raise OutputPathError(
                f"{argument} {shown}: expected a file name ending in {' or '.join(ok)}")
    if p.exists():
        _probe_writable(p.parent, argument, shown)  # the atomic replace writes beside it
    else:
        _check_ancestors(p, argument, shown)
    return p


def check_distinct(paths: Mapping[str, str | os.PathLike]) -> None:
    """No two outputs on one path: ``{"--json": a, "the plot (--json with .png)": b}``.

    Raises
    ------
    OutputPathError
        Naming both outputs.
    """
    seen: dict[str, str] = {}
    for name, path in paths.items():
        key = os.path.normcase(os.path.abspath(path))
        if key in seen:
            raise OutputPathError(f"{seen[key]} and {name} both write {path}; give them different paths")
        seen[key] = name


# ----------------------------------------------------------------------------------------------
# one writer per folder


def _holder(fd: int) -> int | None:
    """The pid written in an open lock file, or None."""
    try:
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


class OutputLock:
    """An advisory lock (``fcntl.flock``) on :data:`LOCK_NAME` in ``folder``, held from
    :meth:`acquire` (or ``with``) to :meth:`release`: one writer per output folder.

    Parameters
    ----------
    folder : path-like
        The output folder; it is created if missing (and removed again at release if the run
        left it empty).
    argument : str
        The option that named it (``"--out"``), for the message.

    Raises
    ------
    OutputBusy
        From :meth:`acquire` when another process holds the lock: names the folder and the
        holder's pid.
    OutputPathError
        The folder cannot be created or the lock file not written.

    Notes
    -----
    The lock dies with its holder (the kernel drops it on any exit, SIGKILL included), so a lock
    file left by a killed run does not block the next one. The file is unlinked while the lock
    is still held and a taker checks that the file it locked is still the one at the path, so two
    processes never both believe they hold it.
    """

    def __init__(self, folder: str | os.PathLike, argument: str = "folder") -> None:
        self.shown = Path(folder)
        self.folder = Path(os.path.abspath(folder))
        self.argument = argument
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None
        self._created: list[Path] = []

    def _make_folder(self) -> None:
        missing = []
        p = self.folder
        while not os.path.lexists(p) and p != p.parent:
            missing.append(p)
            p = p.parent
        try:
            for d in reversed(missing):
                os.mkdir(d)
                self._created.append(d)
        except FileExistsError:  # made by a concurrent run: it is a folder now, or the open fails
            pass
        except OSError as exc:
            raise OutputPathError(f"{self.argument} {self.shown}: cannot create ({exc.strerror})") from None

    def acquire(self) -> "OutputLock":
        """Take the lock (at once, or raise :class:`OutputBusy`); returns self."""
        if self._fd is not None:
            return self
        self._make_folder()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise OutputPathError(f"{self.argument} {self.shown}: cannot write its lock file "
                                      f"{LOCK_NAME} ({exc.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _holder(fd)
                os.close(fd)
                self._remove_created()
                who = f"process {pid}" if pid is not None else "another process"
                raise OutputBusy(f"{self.argument} {self.shown}: {who} is writing this folder (it holds "
                                 f"{self.path}); wait for it to end or choose another folder",
                                 folder=str(self.shown), pid=pid) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:  # released (and unlinked) by its holder meanwhile
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Drop the lock and remove its file (idempotent); a folder it created and the run left
        empty is removed too."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # while still locked: a waiting taker sees another inode
        os.close(fd)
        self._remove_created()

    def _remove_created(self) -> None:
        for d in reversed(self._created):  # deepest first
            try:
                os.rmdir(d)
            except OSError:
                break
        self._created = []

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


# ----------------------------------------------------------------------------------------------
# result sets


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder: str | os.PathLike) -> dict | None:
    """The manifest in ``folder``: ``{"written_by": "flexjoint", "sets": {kind: {"files":
    {name: sha256}}}}`` (one entry per kind of result set written there), or None when there is
    none or it is not readable."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text("utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("sets"), dict):
        return None
    sets = {k: v for k, v in data["sets"].items()
            if isinstance(v, dict) and isinstance(v.get("files"), dict)}
    return {**data, "sets": sets}


def verify_result_set(folder: str | os.PathLike, kind: str | None = None) -> list[str]:
    """Problems of the set(s) in ``folder`` (one ``kind``, default all): files of the manifest
    that are missing or whose content differs from the manifest's hash. An empty list means
    complete and consistent."""
    folder = Path(folder)
    man = read_manifest(folder)
    if man is None:
        return [f"{folder}: no readable {MANIFEST}"]
    if kind is not None and kind not in man["sets"]:
        return [f"{folder}: the manifest holds no {kind!r} set"]
    problems = []
    for k, entry in man["sets"].items():
        if kind is not None and k != kind:
            continue
        for name, digest in entry["files"].items():
            f = folder / name
            if not _safe_name(name) or not f.is_file():
                problems.append(f"{name}: missing")
            elif _sha256(f) != digest:
                problems.append(f"{name}: content differs from the manifest")
    return problems


_NAME = re.compile(r"^[^/\\]+(/[^/\\]+)*$")


def _safe_name(name: object) -> bool:
    """A relative ``/``-separated path that stays inside its folder."""
    return isinstance(name, str) and bool(_NAME.match(name)) and not {"..", "."} & set(name.split("/"))


def _own_regular_file(folder: Path, name: str) -> bool:
    """``folder/name`` is a regular file reached without following a symlink (no component of
    ``name`` is a link), so removing it removes nothing outside ``folder``."""
    p = folder
    for part in name.split("/"):
        p = p / part
        if os.path.islink(p):
            return False
    return p.is_file()


class ResultSet:
    """Files that belong together, written as one set into ``folder``.

    Use it as a context manager; write with :meth:`write_text`, :meth:`write_bytes`,
    :meth:`write_json`, :meth:`save_figure`, or let another writer fill :meth:`path`. Nothing
    appears in ``folder`` until the block ends without an error; then the files are moved into
    place together (SIGINT/SIGTERM deferred for those renames), files of the previous set that
    the new one lacks are removed if unchanged since (listed in :attr:`removed`; changed ones are
kept and listed in :attr:`kept`), and the manifest is rewritten.
    On an error, SIGINT or SIGTERM inside the block the staging folder is removed and ``folder``
    is left exactly as it was (not created if it did not exist).

    Parameters
    ----------
    folder : path-like
        The result folder (created at the end if missing).
    argument : str
        The option that named it (``"--out"``), for messages.
    kind : str
        What writes the set (``"simulate"``, ``"reproduce"``): stale files are those of the
        previous set of the same kind, so two commands sharing a folder keep each other's files.
    manifest : bool
        Keep :data:`MANIFEST` in the folder and remove stale files of the previous set (True), or
        only write the files (False: for outputs that live among other files, e.g. ``--json``).

    Attributes
    ----------
    written : list of Path
        The files of the committed set (absolute), in the order they were added.
    removed : list of Path
        Files of the previous set that the new set does not contain, removed at commit.
    kept : list of Path
        Such files that were changed since that set was written: kept (they are the user's now).

    Examples
    --------
    >>> with ResultSet("out", argument="--out") as rs:          # doctest: +SKIP
    ...     result.to_npz(rs.path("result.npz"))
    ...     rs.write_json("metrics.json", report)
    """

    def __init__(self, folder: str | os.PathLike, argument: str = "folder", *,
                 kind: str = "results", manifest: bool = True) -> None:
        self.folder = check_output_dir(folder, argument)
        self.shown = Path(folder)
        self.argument = argument
        self.kind = str(kind)
        self.manifest = manifest
        self.written: list[Path] = []
        self.removed: list[Path] = []
        self.kept: list[Path] = []
        self._names: list[str] = []
        self._stage: Path | None = None
        self._signals: contextlib.ExitStack | None = None

    # -- context ---------------------------------------------------------------------------

    def __enter__(self) -> "ResultSet":
        self._signals = contextlib.ExitStack()
        self._signals.enter_context(signals_as_exceptions())
        try:
            if self.folder.is_dir():  # stage inside: same file system, renames stay atomic
                where = self.folder
            else:  # stage in the nearest existing parent: the folder appears with one rename
                where = _nearest_existing(self.folder.parent)
            self._stage = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=where))
            os.chmod(self._stage, 0o777 & ~_umask())  # mkdtemp makes 0700; a result folder is not
        except BaseException:
            self._signals.close()
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                hold = float(os.environ.get(HOLD_ENV, "0") or 0)
                if hold > 0:  # test hook (module docstring): a window to deliver a signal
                    import time

                    time.sleep(hold)
                self._commit()
        finally:
            if self._stage is not None and self._stage.exists():
                shutil.rmtree(self._stage, ignore_errors=True)
            self._stage = None
            if self._signals is not None:
                self._signals.close()

    # -- adding files ------------------------------------------------------------------------

    def path(self, name: str) -> Path:
        """The staging path for file ``name`` (relative, ``/``-separated), for writers that take
        a path (``np.savez``, ``SimulationResult.to_npz``, ``fig.savefig``).

        Raises
        ------
        OutputPathError
            ``name`` is used twice in the set, is the manifest, or leaves the folder.
        """
        if self._stage is None:
            raise RuntimeError("ResultSet.path() is only valid inside the 'with' block")
        if not _safe_name(name):
            raise OutputPathError(f"{self.argument}: file name {name!r} must be a relative path "
                                  "inside the folder")
        if name == MANIFEST:
            raise OutputPathError(f"{self.argument}: {MANIFEST} is the set's manifest")
        if name in self._names:
            raise OutputPathError(f"{self.argument}: two outputs of the set are both named {name!r}")
        for other in self._names:  # 'a' and 'a/b' cannot both be files
            if other.startswith(name + "/") or name.startswith(other + "/"):
                raise OutputPathError(f"{self.argument}: {other!r} and {name!r} cannot both be files")
        self._names.append(name)
        target = self._stage / name
        target.parent.mkdir(parents=True, exist_ok=True)
        return target

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Add file ``name`` with ``data``; returns its final path."""
        self.path(name).write_bytes(data)
        return self.folder / name

    def write_text(self, name: str, text: str) -> Path:
        """Add file ``name`` with ``text`` (UTF-8); returns its final path."""
        return self.write_bytes(name, text.encode("utf-8"))

    def write_json(self, name: str, obj: Any, indent: int | None = 2) -> Path:
        """Add ``obj`` as strict JSON (:func:`to_json`); returns its final path."""
        return self.write_text(name, to_json(obj, indent=indent))

    def save_figure(self, name: str, fig: Any, **kwargs: Any) -> Path:
        """Add a Matplotlib figure (``fig.savefig(path, **kwargs)``); returns its final path."""
        fig.savefig(self.path(name), **kwargs)
        return self.folder / name

    # -- commit ------------------------------------------------------------------------------

    def _commit(self) -> None:
        stage = self._stage
        assert stage is not None
        missing = [n for n in self._names if not (stage / n).is_file()]
        if missing:
            raise OutputPathError(f"{self.argument}: the set's files {missing} were never written")
        digests = {n: _sha256(stage / n) for n in self._names}
        old = read_manifest(self.folder) if self.manifest and self.folder.is_dir() else None
        previous = {} if old is None else old["sets"].get(self.kind, {}).get("files", {})
        if self.manifest:
            sets = {} if old is None else {
                k: {"files": {n: d for n, d in v["files"].items() if n not in digests}}
                for k, v in old["sets"].items() if k != self.kind}
            sets[self.kind] = {"files": digests}
            (stage / MANIFEST).write_text(to_json({"written_by": "flexjoint", "sets": sets}), "utf-8")
        with _signals_blocked():
            if not self.folder.exists():
                self.folder.parent.mkdir(parents=True, exist_ok=True)
                os.rename(stage, self.folder)
                self._stage = None
            else:
                self._replace_into(stage, digests, previous)
        self.written = [self.folder / n for n in self._names]

    def _replace_into(self, stage: Path, digests: dict[str, str], previous: dict) -> None:
        names = [*self._names, *([MANIFEST] if self.manifest else [])]
        for name in names:  # all checks first: a refusal must not leave a mixed folder
            target = self.folder / name
            blocked = target if target.is_dir() else next(
                (a for a in target.parents if a != self.folder and a.is_relative_to(self.folder)
                 and a.exists() and not a.is_dir()), None)
            if blocked is not None:
                raise OutputPathError(f"{self.argument} {self.shown}: {blocked.relative_to(self.folder)} "
                                      f"is in the way of {name}; remove it or choose another folder")
        for name in self._names:
            target = self.folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / name, target)
        if previous:
            for name, digest in previous.items():
                if name in digests or not _safe_name(name):
                    continue
                stale = self.folder / name
                if not _own_regular_file(self.folder, name):
                    continue
                if _sha256(stale) == digest:  # still the earlier set's file
                    stale.unlink()
                    self.removed.append(stale)
                else:  # changed since that run: the user's now
                    self.kept.append(stale)
        if self.manifest:
            os.replace(stage / MANIFEST, self.folder / MANIFEST)


# ----------------------------------------------------------------------------------------------
# metadata


def versions() -> dict[str, str | None]:
    """Versions of Python, flexjoint and the packages its numbers depend on."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("flexjoint", "numpy", "numba", "scipy", "sympy", "pin", "matplotlib", "tqdm",
                 "example-robot-data", "example-robot-data-loaders"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    try:
        import pinocchio

        out["pinocchio"] = pinocchio.__version__
    except ImportError:  # pragma: no cover - a dependency
        out["pinocchio"] = None
    return out


def _read(path: str, pattern: str) -> str | None:
    try:
        m = re.search(pattern, Path(path).read_text())
    except OSError:
        return None
    return m.group(1).strip() if m else None


def machine() -> dict[str, Any]:
    """Where a number was measured: platform, processor and CPU model, CPU count and the CPUs
    this process may use, memory [GB], load average, numba threads and threading layer."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }
    try:
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        pass
    try:
        info["cpus_usable"] = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        info["cpus_usable"] = os.cpu_count()
    cpu = _read("/proc/cpuinfo", r"model name\s*:\s*(.+)")
    if cpu:
        info["cpu_model"] = cpu
    mem = _read("/proc/meminfo", r"MemTotal:\s+(\d+)\s*kB")
    if mem:
        info["memory_gb"] = round(int(mem) / 1024**2, 2)
    try:
        import numba

        info["numba_threads"] = int(numba.get_num_threads())
        info["numba_threading_layer"] = str(numba.config.THREADING_LAYER)
    except Exception:  # pragma: no cover - numba is a dependency
        pass
    return info


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None."""
    kb = _read("/proc/meminfo", r"MemAvailable:\s+(\d+)\s*kB")
    return None if kb is None else int(kb) * 1024
