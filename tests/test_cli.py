"""The command line (``flexjoint …``): each sub-command run as a user runs it, through the dispatcher
or with only its own parser registered; exit codes and the files it writes."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from flexjoint import metrics as mt
from flexjoint.cli import main as cli_main
from flexjoint.simulate import SimulationResult


# ---------------------------------------------------------------------------------------------
# flexjoint info
# ---------------------------------------------------------------------------------------------


def test_cli_info(capsys):
    assert cli_main(["info"]) == 0
    out = capsys.readouterr().out
    for text in ("two-link", "joint1, joint2", "[100, 100]", "[0.9, 0.9]", "[2, 3]"):
        assert text in out
    assert cli_main(["info", "paper-printed"]) == 0
    assert "paper-printed" in capsys.readouterr().out
    # erd robots without spring–motor data: the link side, and how to give K, J, B
    assert cli_main(["info", "ur5"]) == 0
    out = capsys.readouterr().out
    assert "shoulder_pan_joint" in out and "--stiffness" in out
    assert cli_main(["info", "ur5", "--stiffness", "1000", "--motor-inertia", "0.5", "--motor-damping", "1"]) == 0
    assert "[1000, 1000, 1000, 1000, 1000, 1000]" in capsys.readouterr().out
    assert cli_main(["info", "kinova"]) == 0  # continuous joints: revolute without limits
    assert "joint kinds:   continuous, revolute" in capsys.readouterr().out
    assert cli_main(["info", "hector"]) == 1
    assert "no movable joints" in capsys.readouterr().err


def test_cli_info_rejects_an_impossible_urdf(tmp_path, capsys):
    """A link with a negative mass: `info` fails with exit 1 and names the link (it used to print
    the model and exit 0)."""
    from flexjoint.loading import TWO_LINK_URDF

    bad = tmp_path / "negative.urdf"
    bad.write_text(TWO_LINK_URDF.read_text().replace('<mass value="3"/>', '<mass value="-3"/>'))
    assert cli_main(["info", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "link2" in err and "negative mass" in err and "Traceback" not in err


# ---------------------------------------------------------------------------------------------
# flexjoint simulate
# ---------------------------------------------------------------------------------------------


def _cli(argv):
    """``flexjoint simulate …`` as the dispatcher (flexjoint.cli.main) runs it, with only this
    sub-command registered (so a sibling command under construction cannot break this test)."""
    import argparse

    from flexjoint.commands import simulate as cmd

    parser = argparse.ArgumentParser(prog="flexjoint")
    cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


def test_cli_simulate_writes_both_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert _cli(["simulate", "--duration", "0.5", "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == [".flexjoint-manifest.json", "metrics.json", "result.npz"]
    m = json.loads((out / "metrics.json").read_text())
    for key in ("iae", "itae", "max_abs_error_last", "chattering_index", "wall_time_s", "wall_time_total_s",
                "windows", "joint_names", "status", "settings", "versions"):
        assert key in m, key
    assert m["status"] == "ok" and m["robot"] == "two-link" and m["settings"]["controller"] == "csmc"
    assert m["scenario"] == "paper" and len(m["iae"]) == len(m["itae"]) == 2
    assert m["t_end"] == pytest.approx(0.5) and m["windows"][0]["t0"] == 0.0  # paper window [0, 10)
    res = SimulationResult.from_npz(out / "result.npz")
    assert res.t.size == 500 and res.meta["log_every"] == 10  # default log_every = 10
    np.testing.assert_allclose(m["iae"], mt.metrics(res)["iae"], rtol=1e-12)
    assert "IAE" in capsys.readouterr().out


STIFF_TWO_LINK = ["--robot", "two-link", "--stiffness", "40000", "--motor-inertia", "0.05", "--gains", "auto",
                  "--scenario", "none", "--duration", "0.01", "--log-every", "1"]


def test_cli_simulate_runs_at_the_designs_dt_unless_told(tmp_path, capsys):
    """No --dt: the design's own period, said in one note; the too-coarse warning is for a --dt
    given (a stiff two-link whose design needs ω_o·dt ≤ 0.2 below 1e-4 s)."""
    assert _cli(["simulate", *STIFF_TWO_LINK, "--out", str(tmp_path / "own")]) == 0
    err = capsys.readouterr().err
    m = json.loads((tmp_path / "own" / "metrics.json").read_text())
    dt = m["settings"]["dt"]
    assert dt < 1e-4 and m["settings"]["dt_from"] == "design" and m["dt"] == dt
    notes = [line for line in err.splitlines() if "dt =" in line]
    assert notes == [f"flexjoint simulate: note: dt = {dt:g} s, the design's for ω_o = "
                     f"{m['settings']['omega_o']:.4g} rad/s (ω_o·dt = {m['settings']['omega_o'] * dt:.3g}; "
                     "--dt sets another)"]
    assert "too coarse" not in err
    assert _cli(["simulate", *STIFF_TWO_LINK, "--dt", "1e-4", "--out", str(tmp_path / "given")]) == 0
    err = capsys.readouterr().err
    assert "too coarse" in err and f"proposes --dt {dt:g}" in err and "the design's for" not in err
    assert json.loads((tmp_path / "given" / "metrics.json").read_text())["settings"]["dt"] == 1e-4


def test_cli_a_run_that_does_not_track_says_so_and_exits_3(tmp_path, capsys):
    """Issue #24's example: ur5 at ω_o = 200, ω_c = 15 ran to the end with a last-second error
    several times the 0.3 rad motion and used to end "ok"; now "not tracking", both files kept."""
    out = tmp_path / "ur5"
    code = _cli(["simulate", "--robot", "ur5", "--stiffness", "1000", "--motor-inertia", "1", "--motor-damping", "1",
                 "--scenario", "none", "--amplitude", "0.3", "--omega-o", "200", "--omega-c", "15", "--duration", "3",
                 "--no-xi", "--out", str(out)])
    assert code == 3
    err = capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    res = SimulationResult.from_npz(out / "result.npz")
    assert res.t.size == 3000 and m["t_end"] == pytest.approx(3.0)  # the whole run, not a partial one
    e_last, motion = np.array(m["max_abs_error_last"]), mt.motion(res)
    j = int(np.argmax(e_last / motion))
    assert e_last[j] > motion[j] and m["ok"] is False
    line = f"not tracking: joint {m['joint_names'][j]}, |e| = {e_last[j]:.3g} rad (motion {motion[j]:.3g} rad)"
    assert m["status"].startswith(line) and f"flexjoint simulate: {line}" in err and "partial" not in err


def test_cli_diverging_run_exit_code_and_partial_files(tmp_path, capsys):
    out = tmp_path / "bad"
    code = _cli(["simulate", "--robot", "paper-printed", "--scenario", "none", "--duration", "0.5",
                 "--state-bound", "0.05", "--log-every", "1", "--out", str(out)])
    assert code != 0
    err = capsys.readouterr().err
    assert re.search(r"diverged at t = [0-9.]+ s: (q|dq|theta|dtheta)\[joint[12]\]", err)
    m = json.loads((out / "metrics.json").read_text())
    assert m["ok"] is False and "diverged" in m["status"]
    res = SimulationResult.from_npz(out / "result.npz")
    assert 0 < res.t.size < 5000 and res.status == m["status"]


def test_the_cli_keeps_pyarrow_off_its_bundled_mimalloc():
    import subprocess
    import sys

    code = ("import sys; from flexjoint.cli import main; main(sys.argv[1:]); "
            "import pyarrow as pa; print(pa.default_memory_pool().backend_name)")
    env = {k: v for k, v in os.environ.items() if k != "ARROW_DEFAULT_MEMORY_POOL"}
    run = [sys.executable, "-c", code, "info", "--robot", "paper-printed"]
    out = subprocess.run(run, env=env, capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "system"
    env["ARROW_DEFAULT_MEMORY_POOL"] = "mimalloc"  # a user's choice stands
    out = subprocess.run(run, env=env, capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == "mimalloc"
