"""Sweeps that never duplicate, poison or mix results (issue #22), one section per class of fault:
the exit code, one stderr line naming the input, no traceback, and the folder's state (unchanged,
or complete with every case_id once).

1. one writer per folder (the lock) · 2. lost workers · 3. nothing written before the checks ·
4. signals · 5. files in the way · 6. the Dask scheduler · 7. plan size · 8. accepted bad input ·
9. messages · 10. the manifest never deletes outside --out.

The cases run on the printed plant (the paper's M, C, G as printed), 0.2 s each. Locks, signals
and killed workers use real processes; the long ones (the 20-fold stress tests) are ``slow``.
"""

from __future__ import annotations

import gc
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import flexjoint
from flexjoint import _io, cli, design
from flexjoint.errors import (EXIT_BAD_INPUT, EXIT_BUSY, EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED,
                              InvalidArgument, InvalidArgumentType, OutputBusy)
from flexjoint.experiments import Case, LocalExecutor, Plan, ResultStore, collect, execute, plan_columns
from flexjoint.experiments import spec as sp
from flexjoint.experiments.executors import MAX_ATTEMPTS, _connect, check_address
from flexjoint.experiments.run import run_case
from flexjoint.experiments.store import WORKER_LOST, is_lost

SRC = str(Path(__file__).resolve().parents[1] / "src")
# faulthandler on: a crash of the CLI at a signal (return code −11, seen in 2 of many runs of these
# and test_dask's signal tests) prints every thread's stack into the assertion's message
ENV = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
       "PYTHONFAULTHANDLER": "1"}
#: 4 cases of 0.2 s on the printed plant.
SPEC = 'robot = "paper-printed"\nscheme = ["csmc", "adrc"]\nduration = 0.2\n[grid]\nomega_o = [40, 60]\n'
#: 16 cases of 2 s (≈ 0.1 s each once compiled): long enough to deliver a signal or kill a worker.
LONG = ('robot = "paper-printed"\nscheme = ["csmc", "adrc"]\nduration = 2.0\n'
        '[grid]\nomega_o = [40, 45, 50, 55, 60, 65, 70, 75]\n')


# ----------------------------------------------------------------------------------------------
# helpers


def snapshot(folder: Path) -> dict[str, str]:
    """Every entry under ``folder`` (hidden ones too; links by their target) → a digest."""
    if not os.path.lexists(folder):
        return {}
    out = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        if p.is_symlink():
            out[key] = "-> " + os.readlink(p)
        elif p.is_file():
            out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[key] = "dir"
    return out


def one_line(err: str, command: str, *names: str) -> str:
    """The single stderr line ``flexjoint <command>: error: …`` naming every one of ``names``."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flexjoint {command}: error: "), lines[0]
    for n in names:
        assert n in lines[0], (n, lines[0])
    assert "Traceback" not in err
    return lines[0]


def cli_run(argv: list[str], capsys) -> tuple[int, str]:
    code = cli.main(argv)
    return code, capsys.readouterr().err


def sweep_cmd(spec: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "flexjoint.cli", "sweep", str(spec), "--out", str(out), "--quiet", *extra]


def stored_ids(out: Path) -> list[str]:
    """Every stored case id, duplicates included (the raw parts, no de-duplication)."""
    ids: list[str] = []
    for p in sorted((out / "results").glob("part-*.parquet")):
        ids += pq.read_table(p, columns=["case_id"]).column(0).to_pylist()
    return ids


def plan_ids(spec: Path) -> set[str]:
    return set(sp.load_plan(spec)[2].case_ids)


@pytest.fixture
def spec_file(tmp_path) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture
def long_spec(tmp_path) -> Path:
    p = tmp_path / "long.toml"
    p.write_text(LONG)
    return p


def _plan(n: int = 4, duration: float = 0.2) -> Plan:
    return Plan.of([Case(robot="paper-printed", scheme=s, omega_o=40.0 + 5 * k, duration=duration)
                    for s in ("csmc", "adrc") for k in range(n // 2)], name="faults")


# ----------------------------------------------------------------------------------------------
# 1. one writer per output folder


def test_lock_refuses_a_second_holder_and_names_its_pid(tmp_path):
    with _io.OutputLock(tmp_path / "out", "--out") as held:
        assert held.path.read_text().strip() == str(os.getpid())
        with pytest.raises(OutputBusy, match=f"process {os.getpid()} is writing") as info:
            _io.OutputLock(tmp_path / "out", "--out").acquire()
        assert info.value.pid == os.getpid() and "out" in str(info.value)
    assert not (tmp_path / "out").exists()  # the lock made the folder; empty, it is removed again


def test_a_lock_dies_with_its_holder(tmp_path):
    """A holder killed by SIGKILL leaves its lock file, but not its lock."""
    folder = tmp_path / "out"
    code = (f"import sys, time; sys.path.insert(0, {SRC!r}); from flexjoint import _io; "
            f"_io.OutputLock({str(folder)!r}).acquire(); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputBusy, match=f"process {holder.pid} "):
            _io.OutputLock(folder).acquire()
    finally:
        holder.kill()
        holder.wait()
    assert (folder / _io.LOCK_NAME).exists()  # stale file …
    with _io.OutputLock(folder):  # … taken at once
        pass


@pytest.mark.parametrize("argv", [
    ["sweep", "{spec}", "--workers", "1", "--quiet", "--out", "{out}"],
    ["simulate", "--robot", "paper-printed", "--duration", "0.01", "--out", "{out}"],
    ["reproduce", "--plant", "printed", "--duration", "0.01", "--no-investigation", "--quiet", "--out", "{out}"],
], ids=["sweep", "simulate", "reproduce"])
def test_every_command_refuses_a_locked_folder(argv, spec_file, tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "mine.txt").write_text("user file")
    with _io.OutputLock(out, "--out"):
        before = snapshot(out)
        t0 = time.perf_counter()
        code, err = cli_run([a.format(spec=spec_file, out=out) for a in argv], capsys)
        took = time.perf_counter() - t0
        assert code == EXIT_BUSY
        one_line(err, argv[0], str(out), f"process {os.getpid()}")
        assert snapshot(out) == before and took < 15  # refused at once: nothing run, nothing written
    assert snapshot(out) == {"mine.txt": before["mine.txt"]}


@pytest.mark.slow
def test_two_sweeps_started_together_store_every_case_once(spec_file, tmp_path):
    out = tmp_path / "sw"
    procs = [subprocess.Popen(sweep_cmd(spec_file, out, "--workers", "1"), env=ENV, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in results)
    assert codes == [EXIT_OK, EXIT_BUSY], results
    busy = next(e for c, e in results if c == EXIT_BUSY)
    one_line(busy, "sweep", str(out), "is writing this folder")
    ids = stored_ids(out)
    assert sorted(ids) == sorted(plan_ids(spec_file))  # every case once


# ----------------------------------------------------------------------------------------------
# 2. lost workers are not results


def _kill_every_worker(ex: LocalExecutor, stop: threading.Event, killed: list[int]) -> None:
    """Kill each pool worker process as soon as it appears (until ``stop``)."""
    while not stop.is_set():
        pool = ex._pool  # a pool being torn down has _processes = None
        for p in list((getattr(pool, "_processes", None) or {}).values()):
            if p.pid not in killed and p.is_alive():
                os.kill(p.pid, signal.SIGKILL)
                killed.append(p.pid)
        time.sleep(0.01)


def test_a_killed_pool_worker_loses_no_case(tmp_path):
    plan = _plan(8)
    ex = LocalExecutor(2)
    done: list[str] = []

    def kill_one(case, row):
        done.append(case.case_id)
        if len(done) == 2:  # cases are in flight on both workers now
            pid = next(iter(ex._pool._processes.values())).pid
            os.kill(pid, signal.SIGKILL)

    t = collect(plan, ex, store=str(tmp_path / "results"), on_row=kill_one, progress=False).table
    assert sorted(stored_ids(tmp_path)) == sorted(plan.case_ids)  # every case once
    assert set(t["status"]) == {"ok"}  # the cases on the dead worker ran again


def test_cases_whose_worker_always_dies_are_lost_rows_then_resume_runs_them(tmp_path):
    plan = _plan(4)
    store = str(tmp_path / "results")
    ex = LocalExecutor(2)
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_every_worker, args=(ex, stop, killed), daemon=True)
    killer.start()
    try:
        t = collect(plan, ex, store=store, progress=False).table
    finally:
        stop.set()
        killer.join()
    assert len(t) == 4 and t["case_id"].is_unique
    assert all(is_lost(s, e) for s, e in zip(t["status"], t["error"])), t[["status", "error"]]
    assert all(f"died {MAX_ATTEMPTS} times" in e for e in t["error"])  # bounded: MAX_ATTEMPTS runs each
    t2 = collect(plan, LocalExecutor(1), store=store, resume=True, progress=False).table
    assert set(t2["status"]) == {"ok"}
    assert sorted(stored_ids(tmp_path)) == sorted(plan.case_ids)  # the lost rows were replaced


@pytest.mark.slow
def test_a_dask_case_whose_worker_is_lost_is_a_lost_row_then_resume_runs_it(tmp_path):
    """Dask gives up on a task at once (allowed-failures = 0) when its worker dies: KilledWorker is
    a "worker lost" row, and --resume's collect runs it again."""
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")  # its defaults in dask.config before the override below
    from flexjoint.experiments import DaskExecutor

    plan = _plan(4, duration=20.0)
    store = str(tmp_path / "results")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        ex = DaskExecutor(n_workers=1)
    try:
        pid = next(iter(ex.worker_pids().values()))
        killed: list[int] = []

        def kill(case, row):
            if not killed:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        t = collect(plan, ex, store=store, on_row=kill, progress=False).table
    finally:
        ex.close()
    lost = [e for s, e in zip(t["status"], t["error"]) if is_lost(s, e)]
    assert killed and lost and all("KilledWorker" in e and "died 1 time " in e for e in lost), t["error"]
    assert sorted(stored_ids(tmp_path)) == sorted(plan.case_ids)
    t2 = collect(plan, LocalExecutor(1), store=store, resume=True, progress=False).table
    assert set(t2["status"]) == {"ok"} and sorted(stored_ids(tmp_path)) == sorted(plan.case_ids)


def test_a_cases_own_exception_stays_an_error_row_on_resume(tmp_path):
    bad = Case(robot="paper-printed", motor_inertia=(0.1,), variation="paper", duration=0.2)  # true J < 0
    good = _plan(2).cases[0]
    store = tmp_path / "results"
    st = ResultStore(store, plan_columns(Plan.of([bad, good])))
    st.add(good, {"case_id": good.case_id, "status": "error", "error": f"{WORKER_LOST}: died 3 times"})
    st.flush()
    t = collect(Plan.of([bad, good]), LocalExecutor(1), store=str(store), resume=True, progress=False).table
    row = t.set_index("case_id")
    assert row.loc[good.case_id, "status"] == "ok"  # the lost one ran again
    assert row.loc[bad.case_id, "status"] == "error" and "non-positive" in row.loc[bad.case_id, "error"]
    again = collect(Plan.of([bad, good]), LocalExecutor(1), store=str(store), resume=True, progress=False).table
    assert again.equals(t)  # nothing ran: a case's own error is its result
    assert sorted(stored_ids(tmp_path)) == sorted([bad.case_id, good.case_id])


# ----------------------------------------------------------------------------------------------
# 3. nothing written before the checks pass


@pytest.fixture
def interrupted(spec_file, tmp_path, capsys) -> Path:
    """A folder with 2 of the spec's 4 cases stored (an interrupted sweep) and its spec.toml."""
    out = tmp_path / "sw"
    plan = sp.load_plan(spec_file)[2]
    st = ResultStore(out / "results", plan_columns(plan), batch_rows=1)
    for c in plan.cases[:2]:
        row, _ = run_case(c, keep=True)
        st.add(c, row)
    (out / "spec.toml").write_text(spec_file.read_text())
    return out


@pytest.mark.parametrize("extra, argument", [
    (["--resume"], "--resume"),   # another spec
    ([], "--out"),                # results there, no --resume
    (["--scheduler", "http://127.0.0.1:8787"], "--scheduler"),
])
def test_a_refused_sweep_leaves_the_folder_as_it_was(extra, argument, interrupted, tmp_path, capsys):
    other = tmp_path / "b.toml"
    other.write_text(SPEC.replace("[40, 60]", "[40, 80]"))
    before = snapshot(interrupted)
    code, err = cli_run(["sweep", str(other), "--out", str(interrupted), "--quiet", *extra], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "sweep", argument)
    assert snapshot(interrupted) == before  # spec.toml is still A's


def test_resume_after_a_refusal_completes_the_first_spec(interrupted, spec_file, tmp_path, capsys):
    other = tmp_path / "b.toml"
    other.write_text(SPEC.replace("[40, 60]", "[40, 80]"))
    assert cli_run(["sweep", str(other), "--out", str(interrupted), "--quiet"], capsys)[0] == EXIT_BAD_INPUT
    assert cli_run(["sweep", str(spec_file), "--out", str(interrupted), "--quiet", "--resume", "--workers", "1"],
                   capsys)[0] == EXIT_OK
    assert sorted(stored_ids(interrupted)) == sorted(plan_ids(spec_file))


# ----------------------------------------------------------------------------------------------
# 4. signals


def test_an_interrupt_python_drops_in_a_gc_callback_is_delivered_again():
    """The "Exception ignored in … _gc_callback" of a SIGINT during Dask's GC diagnosis: the
    interrupt comes back to the main thread instead of being lost."""
    def callback(phase, info):
        if phase == "start" and not fired:
            fired.append(1)
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs here, inside the callback: Python drops it
                pass

    fired: list[int] = []
    with _io.signals_as_exceptions(force=True):
        gc.callbacks.append(callback)
        try:
            with pytest.raises(KeyboardInterrupt):
                try:
                    gc.collect()
                finally:
                    gc.callbacks.remove(callback)
                deadline = time.monotonic() + 5
                while time.monotonic() < deadline:
                    time.sleep(0.01)
        finally:
            if callback in gc.callbacks:
                gc.callbacks.remove(callback)
    assert fired


def test_an_interrupt_inside_a_case_is_never_an_error_row():
    """SIGINT 0.3 s into a 50 s case (≈ 1.5 s; in this process, as ``--workers 1`` runs it)."""
    case = Case(robot="paper-printed", duration=50.0)
    run_case(case.replace(duration=0.01))  # compiled before the clock starts
    timer = threading.Timer(0.3, os.kill, args=(os.getpid(), signal.SIGINT))
    with _io.signals_as_exceptions(force=True):
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            row = run_case(case)
            pytest.fail(f"the case ended before the signal, or as a row: {row['status']} {row['error']}")
    timer.join()


def test_an_interrupt_disguised_as_another_exception_is_an_interrupt():
    """The SystemError a compiled call raises when a signal handler raised as it returned, or any
    error that wraps a KeyboardInterrupt, is an interrupt (run_case re-raises it)."""
    try:
        try:
            raise _io.Terminated(signal.SIGINT)
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc
    except SystemError as exc:
        disguised = exc
    assert _io.caused_by_interrupt(disguised)
    assert not _io.caused_by_interrupt(ValueError("a case's own error"))


def test_quiet_still_says_a_case_failed(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('robot = "paper-printed"\nduration = 0.2\nvariation = "paper"\n[grid]\n'
                    'motor_inertia = [0.1, 1.0]\n')  # J = 0.1: the true J goes negative, the case raises
    code, err = cli_run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet", "--workers", "1"], capsys)
    assert code == EXIT_RUN_FAILED
    line = one_line(err, "sweep", "1 of 2 cases failed")
    assert "non-positive" in line


def _wait_for_parts(out: Path, n: int, proc: subprocess.Popen, limit: float = 240) -> None:
    deadline = time.monotonic() + limit
    while len(list((out / "results").glob("part-*.parquet"))) < n:
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.02)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.slow
@pytest.mark.parametrize("sig, group, opt", [
    (signal.SIGINT, True, ["--workers", "2"]), (signal.SIGTERM, False, ["--workers", "2"]),
    (signal.SIGINT, True, ["--dask-local", "1"]), (signal.SIGTERM, False, ["--dask-local", "1"]),
], ids=["SIGINT-group-pool", "SIGTERM-pool", "SIGINT-group-dask", "SIGTERM-dask"])
def test_signal_mid_sweep_then_resume(sig, group, opt, long_spec, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    cmd = sweep_cmd(long_spec, out, "--batch", "1", *opt)
    proc = subprocess.Popen(cmd, env=ENV, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_parts(out, 2, proc)
    (os.killpg if group else os.kill)(proc.pid, sig)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == EXIT_INTERRUPTED, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--resume" in lines[0] and "Traceback" not in err, err
    before = stored_ids(out)
    assert len(set(before)) == len(before) < 16
    done = subprocess.run(cmd + ["--resume"], env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == EXIT_OK, done.stderr
    assert sorted(stored_ids(out)) == sorted(plan_ids(long_spec))


#: Seconds after the sweep's first child process appears (the pool or the LocalCluster starting)
#: at which a terminal's Ctrl-C arrives: from its first instant to a started cluster.
START_DELAYS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.2, 1.6, 2.0)
#: LONG with 20 s cases: the sweep must still be running at the last start moment. LONG's 16
#: cases of 2 s take 3.3 s in all on a quiet 2-core machine (`--workers 2`, process start
#: included), so a signal 2.0 s after the first child came after the last case there, and the
#: test failed for the machine's speed, not for the code; these take 6.5 s.
LONGER = LONG.replace("duration = 2.0", "duration = 20.0")


@pytest.mark.slow  # 20 sweeps interrupted at once: ≈ 30 s
def test_a_ctrl_c_at_the_first_instant_of_the_pool_start_prints_one_line(tmp_path):
    """SIGINT to the group the instant the pool's first worker exists, 20 times: exit 130 and the
    one line, every time. Before the workers' launch was kept whole and the workers were stopped
    before the pool's queues, 7 of 40 such interrupts printed a worker's traceback (6
    ``EOFError: Ran out of input`` reading an empty pipe, 1 ``FileNotFoundError`` rebuilding a
    ``SemLock`` whose semaphore was gone); a run of 20 then fails with probability ≈ 0.98. Before
    an interrupted pool's management thread was taken out of CPython's exit hook, about 1 in 20
    printed ``OSError: [Errno 9] Bad file descriptor`` from that hook (a run of 20 failed with
    probability ≈ 0.64; after: 120 interrupts in six runs, none)."""
    spec = tmp_path / "longer.toml"
    spec.write_text(LONGER)
    for k in range(20):
        proc = subprocess.Popen(sweep_cmd(spec, tmp_path / f"out{k}", "--batch", "1", "--workers", "2"), env=ENV,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        deadline = time.monotonic() + 120
        while not _children(proc.pid):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGINT)
        err = proc.communicate(timeout=60)[1]
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == EXIT_INTERRUPTED and len(lines) == 1 and "interrupted" in lines[0], (k, err)


@pytest.mark.slow
@pytest.mark.parametrize("sig, group, opt", [
    (signal.SIGINT, True, ["--dask-local", "1"]), (signal.SIGINT, True, ["--workers", "2"]),
    (signal.SIGTERM, False, ["--dask-local", "1"]),
], ids=["SIGINT-group-dask", "SIGINT-group-pool", "SIGTERM-dask"])
def test_a_signal_while_the_workers_start_is_never_lost(sig, group, opt, tmp_path):
    """A terminal's Ctrl-C (SIGINT to the process group), or SIGTERM to the main process, at ten
    moments of the workers' start: exit 130, one line, no traceback, no case stored twice, no
    process left; never all 16 cases run as if nothing had happened (before the workers started
    in sessions of their own, a Ctrl-C in the LocalCluster's start was lost: SIGINT was ignored
    in the whole process then)."""
    pytest.importorskip("distributed")
    long_spec = tmp_path / "longer.toml"
    long_spec.write_text(LONGER)
    assert "duration = 20.0" in LONGER
    for k, delay in enumerate(START_DELAYS):
        out = tmp_path / f"out{k}"
        proc = subprocess.Popen(sweep_cmd(long_spec, out, "--batch", "1", *opt), env=ENV,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
        deadline = time.monotonic() + 120
        while not _children(proc.pid):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.005)
        time.sleep(delay)
        kids = _children(proc.pid)
        (os.killpg if group else os.kill)(proc.pid, sig)
        err = proc.communicate(timeout=60)[1]
        assert proc.returncode == EXIT_INTERRUPTED, (delay, err)
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in err, (delay, err)
        ids = stored_ids(out) if (out / "results").is_dir() else []
        assert len(set(ids)) == len(ids) < 16, (delay, ids)
        end = time.monotonic() + 10
        while any(map(_alive, kids)) and time.monotonic() < end:
            time.sleep(0.1)
        assert not any(map(_alive, kids)), (delay, [_cmdline(k) for k in kids if _alive(k)])


@pytest.mark.slow
@pytest.mark.parametrize("opt", [["--workers", "2"], ["--dask-local", "2"]], ids=["pool", "dask"])
def test_workers_die_with_a_killed_main_process(opt, long_spec, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    proc = subprocess.Popen(sweep_cmd(long_spec, out, "--batch", "1", *opt), env=ENV, stderr=subprocess.PIPE,
                            text=True)
    _wait_for_parts(out, 1, proc)
    kids = _children(proc.pid)
    assert kids
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 10
    while any(map(_alive, kids)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(_alive, kids)), [k for k in kids if _alive(k)]


# ----------------------------------------------------------------------------------------------
# 5. files in the way: refused before any work, the folder as it was


def _in_the_way(kind: str, out: Path) -> None:
    if kind == "dangling":
        out.symlink_to(out.parent / "nowhere")
    elif kind == "loop":
        out.symlink_to(out)
    else:
        out.mkdir()
        name = {"manifest": _io.MANIFEST, "summary": "summary.csv", "figure": "iae.png",
                "results-file": "results"}.get(kind)
        if kind == "foreign":
            (out / "results").mkdir()
            (out / "results" / "notes.txt").write_text("mine")
        elif kind == "results-file":
            (out / name).write_text("a file")
        else:
            (out / name).mkdir()


@pytest.mark.parametrize("kind, named", [
    ("dangling", "nowhere"), ("loop", "symlink loop"), ("manifest", _io.MANIFEST), ("summary", "summary.csv"),
    ("figure", "iae.png"), ("results-file", "results"), ("foreign", "notes.txt"),
])
def test_sweep_refuses_what_is_in_the_way(kind, named, spec_file, tmp_path, capsys):
    out = tmp_path / "o"
    _in_the_way(kind, out)
    before = snapshot(out)
    code, err = cli_run(["sweep", str(spec_file), "--out", str(out), "--quiet", "--workers", "1"], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "sweep", named)
    assert snapshot(out) == before and not any((tmp_path / "o").parent.glob(".flexjoint-*"))


@pytest.mark.parametrize("kind", ["dangling", "loop", "manifest"])
def test_simulate_refuses_what_is_in_the_way(kind, tmp_path, capsys):
    out = tmp_path / "o"
    _in_the_way(kind, out)
    before = snapshot(out)
    code, err = cli_run(["simulate", "--robot", "paper-printed", "--duration", "0.01", "--out", str(out)], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "simulate", "--out")
    assert snapshot(out) == before


def test_reproduce_refuses_a_folder_named_report_md_before_any_run(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "report.md").mkdir(parents=True)
    t0 = time.perf_counter()
    code, err = cli_run(["reproduce", "--plant", "printed", "--duration", "0.01", "--out", str(out), "--quiet"],
                        capsys)
    assert code == EXIT_BAD_INPUT and time.perf_counter() - t0 < 10
    one_line(err, "reproduce", "report.md")
    assert snapshot(out) == {"report.md": "dir"}


# ----------------------------------------------------------------------------------------------
# 6. the Dask scheduler


@pytest.mark.parametrize("address, named", [
    ("http://127.0.0.1:8787", "scheme 'http'"), ("tcp://127.0.0.1", "no port"), ("tcp://host:abc", "'abc'"),
    ("tcp://host:70000", "1…65535"), ("", "expected tcp://HOST:PORT"), ("tcp://", "expected"),
])
def test_malformed_scheduler_addresses_name_the_option(address, named, spec_file, tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "o"
    code, err = cli_run(["sweep", str(spec_file), "--out", str(out), "--quiet", "--scheduler", address], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "sweep", "--scheduler", named)
    assert not out.exists()
    with pytest.raises(InvalidArgument, match="--scheduler"):
        check_address(address)


class _Http(BaseHTTPRequestHandler):
    def do_GET(self):  # pragma: no cover - the client never sends one
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args):
        pass


def test_an_http_server_on_the_port_does_not_hang_past_the_timeout():
    pytest.importorskip("distributed")
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Http)  # a handler waits for a request line forever
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        t0 = time.perf_counter()
        with pytest.raises(InvalidArgument, match=r"--scheduler: cannot reach a Dask scheduler"):
            _connect(f"tcp://127.0.0.1:{server.server_port}", timeout=1.0)
        took = time.perf_counter() - t0
    finally:
        server.shutdown()
    assert took < 1.0 + 2.0 + 1.0, took  # the timeout, the join's slack, and some


# ----------------------------------------------------------------------------------------------
# 7. the plan's size is counted before it is built


def test_a_huge_grid_is_refused_before_any_case_is_made(tmp_path, capsys):
    spec = tmp_path / "huge.toml"
    spec.write_text('robot = "paper-printed"\n[grid]\nomega_o = [' + ", ".join(str(40 + i) for i in range(10_000))
                    + ']\nomega_c = [' + ", ".join(str(1 + i) for i in range(1000)) + "]\n")
    t0 = time.perf_counter()
    code, err = cli_run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT and time.perf_counter() - t0 < 10
    line = one_line(err, "sweep", "grid.omega_o", "10,000,000 cases", f"{sp.MAX_CASES:,}", "split")
    assert "own --out" in line
    assert not (tmp_path / "o").exists()


def test_the_limit_itself_is_accepted_and_counted_exactly():
    spec = {"grid": {"omega_o": [40.0] * 10, "omega_c": [9.0] * 10}, "scheme": ["csmc", "adrc"],
            "random": {"n": 5, "stiffness_scale": [0.9, 1.1]}}
    assert sp.plan_size(spec) == 2 * 10 * 10 * 5
    spec["random"]["n"] = sp.MAX_CASES // 200
    assert sp.plan_size(spec) <= sp.MAX_CASES
    sp._check_size(spec)
    spec["random"]["n"] += 1
    with pytest.raises(InvalidArgument, match="random.n"):
        sp._check_size(spec)


# ----------------------------------------------------------------------------------------------
# 8. accepted bad input (the API's entry points and the spec's keys)


@pytest.mark.parametrize("call, kind, named", [
    (lambda: execute("x"), InvalidArgumentType, "plan"),
    (lambda: execute([Case()]), InvalidArgumentType, "Plan.of"),
    (lambda: execute(Plan.of([Case()]), "local"), InvalidArgumentType, "executor"),
    (lambda: design.design("ur5"), InvalidArgumentType, "flexjoint.load('ur5'"),
    (lambda: flexjoint.load(stiffness="abc"), InvalidArgument, "stiffness"),
    (lambda: Case(order=2.5), InvalidArgumentType, "order"),
    (lambda: Case(order="3"), InvalidArgumentType, "order"),
    (lambda: Case(order=True), InvalidArgumentType, "order"),
    (lambda: Case(lock="joint1"), InvalidArgumentType, "lock"),
    (lambda: Case(seed=-1), InvalidArgument, "seed"),
], ids=["execute-str", "execute-list", "execute-local", "design-name", "load-stiffness", "order-2.5",
        "order-str", "order-bool", "lock-str", "seed"])
def test_api_entry_points_raise_the_documented_types(call, kind, named):
    with pytest.raises(kind, match=named.replace("(", r"\(").replace(".", r"\.")):
        call()


@pytest.mark.parametrize("text, key", [
    ("seed = -3\n", "seed"),
    ("log_every = 10000\n", "log_every"),
    ('[study]\nname = "nonsense"\n', "study.name"),
    ("windows = [[1]]\n", "windows"),
    ("colour = 1\n", "colour"),
    ("[grid]\nomega_o = []\n", "grid.omega_o"),
    ("[random]\nn = 3\nstiffness_scale = [1.2, 0.8]\n", "random.stiffness_scale"),
])
def test_bad_spec_keys_are_one_line_naming_the_key(text, key, tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('robot = "paper-printed"\nduration = 0.2\n' + text)
    out = tmp_path / "o"
    code, err = cli_run(["sweep", str(spec), "--out", str(out), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "sweep", key)
    assert not out.exists()


# ----------------------------------------------------------------------------------------------
# 9. messages


def test_a_spec_that_is_not_utf8_names_the_file(tmp_path, capsys):
    spec = tmp_path / "latin1.toml"
    spec.write_bytes('robot = "paper-printed"\nname = "Übung"\n'.encode("latin-1"))
    code, err = cli_run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT
    one_line(err, "sweep", str(spec), "not UTF-8")


@pytest.mark.parametrize("argv, named", [
    (["simulate", "--lock", "joint1", "joint1"], "--lock"),
    (["simulate", "--order", "1000"], "--order"),
    (["design", "two-link", "--order", "1000"], "order"),
    (["design", "two-link", "--samples", "10000000"], "samples"),
], ids=["lock-twice", "simulate-order", "design-order", "design-samples"])
def test_out_of_range_options_are_one_short_line(argv, named, tmp_path, capsys):
    t0 = time.perf_counter()
    code, err = cli_run(argv + (["--out", str(tmp_path / "o")] if argv[0] == "simulate" else []), capsys)
    assert code == EXIT_BAD_INPUT and time.perf_counter() - t0 < 20
    line = one_line(err, argv[0], named)
    assert len(line) < 300 and "inf" not in line.split(": ", 2)[-1].split()


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="needs /sys (Linux)")
def test_an_unwritable_sweep_out_names_the_folder_not_a_temporary_file(spec_file, capsys):
    code, err = cli_run(["sweep", str(spec_file), "--out", "/sys", "--quiet"], capsys)
    assert code == EXIT_BAD_INPUT
    line = one_line(err, "sweep", "--out /sys")
    assert ".tmp" not in line and "probe" not in line


# ----------------------------------------------------------------------------------------------
# 10. the manifest never deletes outside --out


def test_a_manifest_entry_through_a_symlink_deletes_nothing(tmp_path, capsys):
    out, elsewhere = tmp_path / "o", tmp_path / "elsewhere"
    elsewhere.mkdir()
    victim = elsewhere / "victim.txt"
    victim.write_text("not flexjoint's")
    argv = ["simulate", "--robot", "paper-printed", "--duration", "0.01", "--out", str(out)]
    assert cli_run(argv, capsys)[0] == EXIT_OK
    (out / "lnk").symlink_to(elsewhere)
    man = json.loads((out / _io.MANIFEST).read_text())
    man["sets"]["simulate"]["files"]["lnk/victim.txt"] = hashlib.sha256(victim.read_bytes()).hexdigest()
    (out / _io.MANIFEST).write_text(json.dumps(man))
    code, err = cli_run(argv, capsys)
    assert code == EXIT_OK
    assert victim.read_text() == "not flexjoint's" and "victim" not in err
    assert _io.verify_result_set(out, kind="simulate") == []


# ----------------------------------------------------------------------------------------------
# stress (slow): 20 races on one folder, 20 random worker kills


@pytest.mark.slow
def test_stress_two_sweeps_racing_on_one_folder(spec_file, tmp_path):
    ids = plan_ids(spec_file)
    busy = 0
    for k in range(20):
        out = tmp_path / f"race{k}"
        resume = k % 2 == 1  # odd rounds: race two --resume on an interrupted folder
        if resume:
            first = subprocess.run(sweep_cmd(spec_file, out, "--workers", "1", "--batch", "1"), env=ENV,
                                   capture_output=True, timeout=300)
            assert first.returncode == EXIT_OK
            parts = sorted((out / "results").glob("part-*.parquet"))
            for p in parts[len(parts) // 2:]:
                p.unlink()  # as if interrupted after half the cases
        extra = ["--resume"] if resume else []
        procs = [subprocess.Popen(sweep_cmd(spec_file, out, "--workers", "1", *extra), env=ENV,
                                  stderr=subprocess.PIPE, text=True) for _ in range(2)]
        errs = [p.communicate(timeout=300)[1] for p in procs]  # read while waiting: a full pipe blocks
        codes = sorted(p.returncode for p in procs)
        assert EXIT_OK in codes and set(codes) <= {EXIT_OK, EXIT_BUSY, EXIT_BAD_INPUT}, (k, codes, errs)
        for p, err in zip(procs, errs):
            if p.returncode == EXIT_BAD_INPUT:
                # it reached the lock only after the other had finished the whole sweep: the folder
                # then holds a complete set, which a sweep without --resume refuses to add to
                assert not resume and "already holds" in err and "pass --resume" in err, (k, err)
        busy += EXIT_BUSY in codes
        got = stored_ids(out)
        assert sorted(got) == sorted(ids), (k, len(got))  # never a duplicate, never a case missing
    assert busy > 0  # some rounds raced for the lock (else this tested nothing)


@pytest.mark.slow
def test_stress_sigkill_of_a_random_worker(long_spec, tmp_path):
    rng = random.Random(20261222)
    ids = plan_ids(long_spec)
    for k in range(20):
        out = tmp_path / f"kill{k}"
        proc = subprocess.Popen(sweep_cmd(long_spec, out, "--workers", "2", "--batch", "1"), env=ENV,
                                stderr=subprocess.PIPE, text=True)
        _wait_for_parts(out, rng.randint(1, 6), proc)
        kids = [p for p in _children(proc.pid) if _alive(p) and b"spawn_main" in _cmdline(p)]
        if kids:
            os.kill(rng.choice(kids), signal.SIGKILL)
        err = proc.communicate(timeout=300)[1]
        assert proc.returncode in (EXIT_OK, EXIT_RUN_FAILED), (k, err)
        got = stored_ids(out)
        assert sorted(got) == sorted(ids), (k, err)  # never a duplicate
        resume = subprocess.run(sweep_cmd(long_spec, out, "--workers", "2", "--resume"), env=ENV,
                                capture_output=True, text=True, timeout=300)
        assert resume.returncode == EXIT_OK, (k, resume.stderr)  # never a poisoned resume
        assert sorted(stored_ids(out)) == sorted(ids)
        t = pq.read_table(out / "results", columns=["status", "error"]).to_pydict()
        assert not any(map(is_lost, t["status"], t["error"]))
