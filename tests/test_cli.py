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
