"""The Dask executor on a real ``distributed.LocalCluster`` (2 worker processes on loopback, no
mocks): the same sweep gives the same table as the local pool; a worker killed by its pid
mid-sweep loses no case and duplicates none; SIGINT to a real ``flexjoint sweep`` and then
``--resume`` loses no case and runs none twice; a case that raises is a row with status "error";
``flexjoint reproduce --scheduler`` gives the local Table 2; ``flexjoint sweep --dask-local`` the
local summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

pytest.importorskip("distributed")

from flexjoint import cli  # noqa: E402
from flexjoint.experiments import Case, DaskExecutor, LocalExecutor, Plan, collect  # noqa: E402

SRC = str(Path(__file__).resolve().parents[1] / "src")


def _plan(duration: float = 0.2) -> Plan:
    """8 short cases on the printed plant: 2 schemes × 2 bandwidths × 2 stiffness errors."""
    cases = [Case(robot="paper-printed", scheme=s, omega_o=w, stiffness_scale=k, duration=duration)
             for s in ("csmc", "adrc") for w in (40.0, 60.0) for k in (1.0, 0.9)]
    return Plan.of(cases, name="dask-test")


@pytest.fixture(scope="module")
def dask_ex():
    ex = DaskExecutor(n_workers=2)
    yield ex
    ex.close()


@pytest.fixture(scope="module")
def local_table():
    """The 8-case plan on the local pool of 2 spawned processes."""
    t0 = time.perf_counter()
    t = collect(_plan(), LocalExecutor(2), progress=False).table
    return t, time.perf_counter() - t0


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a.drop(columns="wall_time_s"), b.drop(columns="wall_time_s"), check_exact=True)


def test_dask_table_identical_to_local(dask_ex, local_table):
    plan = _plan()
    local, t_local = local_table
    t0 = time.perf_counter()
    dask = collect(plan, dask_ex, progress=False).table
    t_dask = time.perf_counter() - t0
    print(f"8 cases of 0.2 s, printed plant: local pool (2 processes) {t_local:.1f} s, "
          f"Dask LocalCluster (2 workers, warm) {t_dask:.1f} s")
    assert len(dask) == 8 and set(dask["status"]) == {"ok"}
    _same(local, dask)


def test_dask_error_case_is_a_row(dask_ex):
    bad = Case(robot="paper-printed", motor_inertia=(0.1,), variation="paper", duration=0.2)  # true J = 0.1 + 0.2 sin(0.2 t) < 0
    plan = Plan.of([bad, _plan().cases[0]])
    t = collect(plan, dask_ex, progress=False).table
    row = t[t["case_id"] == bad.case_id].iloc[0]
    assert row["status"] == "error" and "non-positive" in row["error"]
    assert (t["status"] == "ok").sum() == 1


@pytest.mark.slow  # 5 s: a reproduction on a LocalCluster (the sweep equivalence stays in the default suite)
def test_reproduce_on_dask_scheduler_matches_local(tmp_path, dask_ex):
    args = ["reproduce", "--plant", "printed", "--duration", "0.5", "--no-investigation", "--quiet"]
    assert cli.main(args + ["--out", str(tmp_path / "local"), "--jobs", "1"]) == 0
    assert cli.main(args + ["--out", str(tmp_path / "dask"), "--scheduler", dask_ex.address]) == 0
    a = json.loads((tmp_path / "local" / "table2.json").read_text())
    b = json.loads((tmp_path / "dask" / "table2.json").read_text())
    assert a == b and any(r["iae"] for r in a)
    meta = json.loads((tmp_path / "dask" / "metadata.json").read_text())
    assert meta["executor"].startswith("dask cluster at tcp://127.0.0.1")


def test_worker_killed_mid_sweep(dask_ex, local_table):
    """Last of the cluster tests: the nanny restarts the killed worker."""
    ex = dask_ex
    plan = _plan()
    pids = list(ex.worker_pids().values())
    assert len(pids) == 2 and os.getpid() not in pids
    killed = []

    def kill_one(case, row):
        if not killed:  # the first case is in: the other worker is mid-case now
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    t = collect(plan, ex, progress=False, on_row=kill_one).table
    assert killed and pids[0] not in ex.worker_pids().values()
    assert sorted(t["case_id"]) == sorted(plan.case_ids)  # every case exactly once
    assert t["case_id"].is_unique and set(t["status"]) == {"ok"}
    _same(t, local_table[0])  # the results do not depend on which worker ran a case


def _rows_in_parts(results: Path) -> list[str]:
    """Every stored case id, duplicates included (no de-duplication on read)."""
    ids = []
    for p in sorted(results.glob("part-*.parquet")):
        ids += pq.read_table(p, columns=["case_id"]).column(0).to_pylist()
    return ids


def test_sigint_then_resume(tmp_path):
    spec = tmp_path / "s.toml"
    # 4 s cases (≈ 0.1 s each once compiled): the signal lands while cases remain
    spec.write_text('robot = "paper-printed"\nscheme = ["csmc", "adrc"]\nduration = 4.0\n'
                    '[grid]\nomega_o = [40, 50, 60, 70]\n')
    out = tmp_path / "out"
    # faulthandler on: a crash of the CLI (seen once, return code −11 with an empty stderr, in a
    # loaded full-suite run) prints every thread's stack into the assertion's message
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "PYTHONFAULTHANDLER": "1"}
    cmd = [sys.executable, "-m", "flexjoint.cli", "sweep", str(spec), "--out", str(out), "--workers", "1",
           "--batch", "1", "--quiet"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(list((out / "results").glob("part-*.parquet"))) < 2:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, err
    assert "--resume" in err
    before = _rows_in_parts(out / "results")
    assert 2 <= len(before) < 8 and len(set(before)) == len(before)
    done = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    after = _rows_in_parts(out / "results")
    assert len(after) == 8 and len(set(after)) == 8  # no case lost, none run twice
    assert after[:len(before)] == before
    assert len(pd.read_parquet(out / "results")) == 8


def test_sweep_dask_local_matches_workers(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('robot = "paper-printed"\nscheme = ["csmc", "adrc"]\nduration = 0.1\n')
    for name, opt in (("local", ["--workers", "1"]), ("dask", ["--dask-local", "1"])):
        assert cli.main(["sweep", str(spec), "--out", str(tmp_path / name), "--quiet", *opt]) == 0
    a, b = (pd.read_csv(tmp_path / n / "summary.csv") for n in ("local", "dask"))
    _same(a, b)
    assert "dask LocalCluster of 1" in (tmp_path / "dask" / "summary.md").read_text()
