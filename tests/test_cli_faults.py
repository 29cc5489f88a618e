"""Faults at the command line: every bad input is one line on stderr naming the option, with an
exact exit code and no traceback, checked before any work; output folders stay as they were, or
hold a complete and consistent result set; SIGINT/SIGTERM exit 130 and leave no temporary files.

Most cases run in-process through :func:`flexjoint.cli.main` (fast); one per command, and the
signal cases, run the console script as a real subprocess.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import flexjoint
from flexjoint import _io, cli
from flexjoint.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED
from flexjoint.simulate import SimulationResult

#: sysfs refuses new entries even for root (the tests may run as root, where chmod does not
#: stop writes): an existing folder nobody can write in.
UNWRITABLE = Path("/sys")
needs_unwritable = pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="needs /sys (Linux)")

#: The shortest simulate run that still logs enough samples: 100 control periods, 10 samples.
TINY = ["--duration", "0.01"]


# ----------------------------------------------------------------------------------------------
# helpers


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (hidden ones too) → sha256; {} when it does not exist."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def leftovers(*folders: Path) -> list[str]:
    """Temporary files and staging folders of flexjoint's writers left in ``folders``."""
    found = []
    for folder in folders:
        if folder.exists():
            for p in folder.rglob("*"):
                if p.name.startswith(_io.STAGING_PREFIX) or p.name.endswith(".tmp") \
                        or p.name.startswith(".flexjoint-probe-"):
                    found.append(str(p))
    return found


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def assert_one_line_error(err: str, command: str, argument: str) -> None:
    """One non-empty stderr line, ``flexjoint <command>: error: …``, naming ``argument``."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flexjoint {command}: error: "), lines[0]
    assert argument in lines[0], (argument, lines[0])
    assert "Traceback" not in err


def assert_consistent_set(folder: Path) -> dict:
    """The folder holds a complete simulate set whose two files belong together."""
    assert _io.verify_result_set(folder, kind="simulate") == []
    names = set(_io.read_manifest(folder)["sets"]["simulate"]["files"])
    assert names == {"result.npz", "metrics.json"}
    m = json.loads((folder / "metrics.json").read_text(),
                   parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    res = SimulationResult.from_npz(folder / "result.npz")
    assert res.status == m["status"]
    assert m["t_end"] == pytest.approx(res.t[-1] + m["sample_period"], rel=1e-12)
    assert m["settings"]["seed"] == res.meta["settings"]["seed"]
    return m


@pytest.fixture(scope="module")
def previous_set(tmp_path_factory) -> Path:
    """A folder holding a good earlier simulate set (seed 7), to be copied per test."""
    folder = tmp_path_factory.mktemp("prev") / "run"
    assert cli.main(["simulate", *TINY, "--noise", "1e-4", "--seed", "7", "--out", str(folder)]) == 0
    assert_consistent_set(folder)
    return folder


@pytest.fixture
def prior(previous_set, tmp_path) -> Path:
    """A private copy of the earlier set plus a file of the user's."""
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(previous_set, folder)
    (folder / "notes.txt").write_text("the user's own file\n")
    return folder


# ----------------------------------------------------------------------------------------------
# bad options: one line naming the option, exit 1, nothing written


SIMULATE_BAD = [
    (["--noise", "inf"], "--noise"),
    (["--noise", "nan"], "--noise"),
    (["--noise", "-1"], "--noise"),
    (["--quantization", "nan"], "--quantization"),
    (["--quantization", "-0.01"], "--quantization"),
    (["--seed", "-1"], "--seed"),
    (["--seed", "1.5"], "--seed"),
    (["--duration", "0"], "--duration"),
    (["--duration", "-1"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "1e300"], "--duration"),  # log size refused with the number
    (["--duration", "0.00015"], "--duration"),  # not a whole number of --dt periods
    (["--dt", "0"], "--dt"),
    (["--log-every", "0"], "--log-every"),
    (["--log-every", "2.5"], "--log-every"),
    (["--log-every", "100000"], "--log-every"),  # larger than the run
    (["--duration", "0.001"], "--log-every"),  # 10 periods, log every 10: one sample
    (["--windows", "10"], "--windows"),
    (["--windows", "20:10"], "--windows"),
    (["--windows", "nan:1"], "--windows"),
    (["--amplitude", "1,2,3"], "--amplitude"),
    (["--amplitude", "nan"], "--amplitude"),
    (["--disturbance-scale", "1,2,3"], "--disturbance-scale"),
    (["--torque-limit", "100,0,5"], "--torque-limit"),
    (["--torque-limit", "-1"], "--torque-limit"),
    (["--state-bound", "0"], "--state-bound"),
    (["--controller", "pid"], "--controller"),
    (["--omega-c", "nan"], "--omega-c"),
    (["--omega-o", "-1"], "--omega-o"),
    (["--lam", "inf"], "--lam"),
    (["--controller", "smc", "--eta", "0"], "--eta"),
    (["--stiffness", "0"], "--stiffness"),
    (["--motor-damping", "0.9,-0.1"], "--motor-damping"),
    (["--controller", "smc", "--compensation", "model"], "--compensation"),
    (["--scenario", "arm", "--variation", "paper"], "--variation"),  # the paper scenario's only
    (["--scenario", "none", "--disturbance-scale", "2"], "--disturbance-scale"),
    (["--lock", "joint1", "joint1"], "--lock"),
    (["--robot", "ur5"], "--stiffness"),  # no spring–motor data: the options, not load(...)
    (["--robot", "ur55"], "ur55"),
    (["--robot", "no/such/arm.urdf"], "arm.urdf"),
    (["--bogus"], "--bogus"),
]


@pytest.mark.parametrize("extra, argument", SIMULATE_BAD, ids=[" ".join(a) for a, _ in SIMULATE_BAD])
def test_simulate_refuses_before_any_work(extra, argument, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = run(["simulate", *TINY, *extra, "--out", str(out)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", argument)
    assert not out.exists() and list(tmp_path.iterdir()) == []  # not even an empty folder
    assert stdout == ""


def test_amplitude_message_names_the_joint_count(tmp_path, capsys):
    code, _, err = run(["simulate", *TINY, "--amplitude", "1,2,3", "--out", str(tmp_path / "o")], capsys)
    assert code == EXIT_BAD_INPUT and "3 values" in err and "2 joints" in err


def test_huge_duration_names_the_size(tmp_path, capsys):
    # 1e300 s / 1e-4 s = 1e304 periods: beyond flexjoint.rules.MAX_PERIODS, refused by count
    code, _, err = run(["simulate", "--duration", "1e300", "--out", str(tmp_path / "o")], capsys)
    assert code == EXIT_BAD_INPUT and "1e+304 control periods" in err and "--duration" in err
    # 1e8 s = 1e12 periods (the most a run may have), 1e11 logged rows of ~100 floats: the memory
    # estimate refuses it, naming the size in GB and the options to change
    code, _, err = run(["simulate", "--duration", "1e8", "--out", str(tmp_path / "o")], capsys)
    assert code == EXIT_BAD_INPUT and "GB" in err and "1e+12 control periods" in err and "--log-every" in err
    assert not (tmp_path / "o").exists()


def test_lock_hint_is_the_option(tmp_path, capsys):
    """A joint flexjoint cannot model (planar) is refused naming the --lock that removes it."""
    path = tmp_path / "planar.urdf"
    path.write_text(
        '<?xml version="1.0"?><robot name="planar"><link name="base"/>'
        '<link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" '
        'izz="0.1"/></inertial></link><joint name="slide" type="planar"><parent link="base"/>'
        '<child link="l1"/><axis xyz="0 0 1"/></joint></robot>')
    code, _, err = run(["simulate", *TINY, "--robot", str(path), "--stiffness", "1000",
                        "--motor-inertia", "0.5", "--motor-damping", "1"], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", "--lock slide")
    assert "lock=(" not in err and "flexjoint.load" not in err


FLATNESS_BAD = [
    (["--samples", "0"], "--samples"),
    (["--samples=-5"], "--samples"),
    (["--samples", "2.5"], "--samples"),
    (["--seed", "-3"], "--seed"),
    (["--budget", "0"], "--budget"),
    (["--budget", "0.001"], "--budget"),  # the derivation runs out of time: named, not raw
    (["--tolerance", "-1"], "--tolerance"),
    (["--perturb-symbolic", "nan"], "--perturb-symbolic"),
    (["ur5"], "--stiffness"),
]


@pytest.mark.parametrize("extra, argument", FLATNESS_BAD, ids=[" ".join(a) for a, _ in FLATNESS_BAD])
def test_flatness_check_refuses(extra, argument, capsys):
    code, stdout, err = run(["flatness-check", *extra], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "flatness-check", argument)
    assert "flexjoint.load" not in err and "budget_s" not in err
    assert stdout == ""


BENCH_BAD = [
    (["--arms", "bogus"], "--arms"),
    (["--arms", "ur5,bogus"], "--arms"),
    (["--arms", "none,ur5"], "--arms"),
    (["--kinds", "helical"], "--kinds"),
    (["--ns", "0"], "--ns"),
    (["--repeats", "1"], "--repeats"),
    (["--budget", "-1"], "--budget"),
    (["--json", "{tmp}/X.png"], "--json"),
    (["--json", "{tmp}"], "--json"),
    (["--json", "{tmp}/file.txt/b.json"], "--json"),
]


@pytest.mark.parametrize("extra, argument", BENCH_BAD, ids=[" ".join(a) for a, _ in BENCH_BAD])
def test_bench_refuses_before_the_run(extra, argument, tmp_path, capsys):
    (tmp_path / "file.txt").write_text("x")
    before = snapshot(tmp_path)
    t0 = time.perf_counter()
    code, stdout, err = run(["bench", "--quick", "--quiet",
                             *[a.format(tmp=tmp_path) for a in extra]], capsys)
    assert code == EXIT_BAD_INPUT
    assert time.perf_counter() - t0 < 5.0  # refused up front, not after a benchmark
    assert_one_line_error(err, "bench", argument)
    assert snapshot(tmp_path) == before and stdout == ""


def test_bench_arms_message_lists_the_valid_arms(capsys):
    code, _, err = run(["bench", "--arms", "bogus"], capsys)
    assert code == EXIT_BAD_INPUT
    for name in ("ur5", "ur10", "panda", "z1", "xarm7", "so100"):
        assert name in err


@needs_unwritable
@pytest.mark.parametrize("where", ["{u}/bench.json", "{u}/sub/bench.json"])
def test_bench_json_in_an_unwritable_place(where, capsys):
    code, _, err = run(["bench", "--quick", "--json", where.format(u=UNWRITABLE)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "bench", "--json")


INFO_BAD = [
    (["ur55"], "ur55"),
    (["missing/arm.urdf"], "arm.urdf"),
    (["--gravity", "nan"], "--gravity"),
    (["hector"], "hector"),
]


@pytest.mark.parametrize("extra, argument", INFO_BAD, ids=[" ".join(a) for a, _ in INFO_BAD])
def test_info_refuses(extra, argument, capsys):
    code, stdout, err = run(["info", *extra], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "info", argument)


# ----------------------------------------------------------------------------------------------
# the dispatcher itself


def test_no_command_prints_help_and_exits_1(capsys):
    code, stdout, err = run([], capsys)
    assert code == EXIT_BAD_INPUT and stdout == ""
    assert "usage: flexjoint" in err and err.strip().splitlines()[-1] == (
        "flexjoint: error: no command given (choose one of the commands above)")


def test_unknown_command(capsys):
    code, _, err = run(["frobnicate"], capsys)
    assert code == EXIT_BAD_INPUT
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flexjoint: error: ") and "frobnicate" in lines[0]


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["bench", "--help"]])
def test_help_exits_0(argv, capsys):
    code, stdout, _ = run(argv, capsys)
    assert code == EXIT_OK and "usage:" in stdout


def test_messages_of_raw_errors_name_the_option_or_the_file():
    from flexjoint.symbolic import DerivationTimeout

    raw = DerivationTimeout("symbolic derivation exceeded budget_s=1 s during jets; raise budget_s "
                            "or use the numeric flexjoint.flatness map")
    assert "raise --budget" in cli._message(raw) and "raise budget_s" not in cli._message(raw)
    msg = cli._message(PermissionError(13, "Permission denied", "/x/out.json"))
    assert msg == "/x/out.json: Permission denied"
    assert cli._message(MemoryError()).startswith("out of memory; shrink the size (--duration")


def test_every_command_module_is_registered():
    import pkgutil

    import flexjoint.commands as pkg

    public = {m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_")}
    assert public == set(cli.COMMANDS)


def test_a_missing_command_module_is_an_error():
    with pytest.raises(ImportError, match="flexjoint.commands.no_such_command is missing"):
        cli.build_parser(("simulate", "no_such_command"))


@pytest.mark.parametrize("argv", [["--debug", "info", "ur55"], ["info", "ur55", "--debug"]])
def test_debug_lets_the_exception_through(argv):
    with pytest.raises(ValueError, match="unknown robot 'ur55'"):
        cli.main(argv)


# ----------------------------------------------------------------------------------------------
# output folders


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "result.npz"
    f.write_bytes(b"not a folder")
    before = snapshot(tmp_path)
    code, _, err = run(["simulate", *TINY, "--out", str(f)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", "--out")
    assert "is a file" in err and snapshot(tmp_path) == before


def test_out_below_a_file(tmp_path, capsys):
    f = tmp_path / "FILE"
    f.write_text("x")
    before = snapshot(tmp_path)
    code, _, err = run(["simulate", *TINY, "--out", str(f / "sub")], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", "--out")
    assert snapshot(tmp_path) == before


def test_out_holds_a_folder_named_like_an_output(prior, capsys):
    (prior / "metrics.json").unlink()
    (prior / "metrics.json").mkdir()
    before = snapshot(prior)
    code, _, err = run(["simulate", *TINY, "--out", str(prior)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", "--out")
    assert "metrics.json is a folder" in err and snapshot(prior) == before


def test_flatness_check_samples_beyond_memory(capsys):
    code, _, err = run(["flatness-check", "--samples", str(10**12)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "flatness-check", "--samples")
    assert "GB" in err


@needs_unwritable
@pytest.mark.parametrize("out", [UNWRITABLE, UNWRITABLE / "flexjoint-out"])
def test_out_unwritable(out, capsys):
    code, _, err = run(["simulate", *TINY, "--out", str(out)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", "--out")
    assert "cannot write" in err


@pytest.mark.parametrize("extra, argument", [
    (["--windows", "5:1"], "--windows"),
    (["--amplitude", "1,2,3"], "--amplitude"),
    (["--log-every", "100"], "--log-every"),
    (["--noise", "nan"], "--noise"),
])
def test_a_good_earlier_set_survives_a_refused_run(prior, extra, argument, capsys):
    before = snapshot(prior)
    code, _, err = run(["simulate", *TINY, "--seed", "9", *extra, "--out", str(prior)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line_error(err, "simulate", argument)
    assert snapshot(prior) == before
    assert_consistent_set(prior)


def test_rerun_replaces_the_set_keeps_user_files_and_reports_stale_ones(prior, capsys):
    # an earlier set that also wrote a figure: listed in its manifest, absent from the new set
    (prior / "tracking.png").write_bytes(b"old figure")
    man = json.loads((prior / _io.MANIFEST).read_text())
    man["sets"]["simulate"]["files"]["tracking.png"] = hashlib.sha256(b"old figure").hexdigest()
    (prior / _io.MANIFEST).write_text(json.dumps(man))
    old = snapshot(prior)
    code, _, err = run(["simulate", *TINY, "--seed", "3", "--noise", "1e-4", "--out", str(prior)],
                       capsys)
    assert code == EXIT_OK
    assert "removed" in err and "tracking.png" in err and "Traceback" not in err
    assert not (prior / "tracking.png").exists()
    assert (prior / "notes.txt").read_text() == "the user's own file\n"
    m = assert_consistent_set(prior)
    assert m["settings"]["seed"] == 3
    new = snapshot(prior)
    assert new["result.npz"] != old["result.npz"] and new["metrics.json"] != old["metrics.json"]
    assert leftovers(prior.parent) == []


def test_a_fresh_folder_gets_a_complete_set(tmp_path, capsys):
    out = tmp_path / "a" / "b" / "run"
    code, stdout, err = run(["simulate", *TINY, "--out", str(out)], capsys)
    assert code == EXIT_OK and err == ""
    assert sorted(os.listdir(out)) == [_io.MANIFEST, "metrics.json", "result.npz"]
    assert_consistent_set(out)
    assert str(out / "metrics.json") in stdout
    assert leftovers(tmp_path) == []


def test_a_diverged_run_exits_3_with_a_consistent_set(prior, capsys):
    code, _, err = run(["simulate", "--robot", "paper-printed", "--scenario", "none",
                        "--duration", "0.5", "--state-bound", "0.05", "--log-every", "1",
                        "--out", str(prior)], capsys)
    assert code == EXIT_RUN_FAILED
    assert "diverged at t =" in err and "Traceback" not in err
    m = assert_consistent_set(prior)
    assert m["ok"] is False


def test_windows_the_run_does_not_reach_are_null(tmp_path, capsys):
    out = tmp_path / "w"
    code, _, err = run(["simulate", *TINY, "--windows", "0:0.005,10:20,0.005:1", "--out", str(out)],
                       capsys)
    assert code == EXIT_OK
    notes = err.strip().splitlines()
    assert len(notes) == 2 and "--windows 10:20 lie outside the run [0, 0.01) s" in notes[0]
    assert "0.005:1 (0.005 of 0.995 s) reach past the run" in notes[1]
    m = assert_consistent_set(out)
    inside, outside, partly = m["windows"]
    assert outside["covered"] == 0.0 and outside["iae"] == [None, None] and outside["itae"] == [None, None]
    assert inside["covered"] == pytest.approx(0.005) and all(v > 0 for v in inside["iae"])
    # windows are additive: [0, 0.005) + [0.005, 1) = the whole run [0, 0.01)
    np.testing.assert_allclose(np.add(inside["iae"], partly["iae"]), m["iae"], rtol=1e-12)


def test_torque_limit_zero_means_unlimited_per_joint(tmp_path, capsys):
    out = tmp_path / "t"
    code, _, err = run(["simulate", *TINY, "--torque-limit", "100,0", "--out", str(out)], capsys)
    assert code == EXIT_OK and err == ""
    res = SimulationResult.from_npz(out / "result.npz")
    assert_consistent_set(out)
    # The oracle for "0 = unlimited" is a run whose joint-2 limit is never reached (1e12 N·m):
    # the same law on the same plant, so both runs are equal to the last bit. Joint 1 is clipped
    # at 100 (its first command is ≈ 617 N·m), joint 2 asks for ≈ 280 N·m at the start and gets it
    # (a limit that clamps it, e.g. 1e-9, changes joint 2 and, through the coupling, joint 1).
    ref_out = tmp_path / "ref"
    assert run(["simulate", *TINY, "--torque-limit", "100,1e12", "--out", str(ref_out)], capsys)[0] == EXIT_OK
    ref = SimulationResult.from_npz(ref_out / "result.npz")
    np.testing.assert_array_equal(res.tau, ref.tau)
    np.testing.assert_array_equal(res.q, ref.q)
    assert np.abs(res.tau[:, 0]).max() == 100.0
    assert np.abs(res.tau[:, 1]).max() > 100.0


def test_a_bug_exits_70_with_one_line_and_the_folder_as_it_was(prior, capsys, monkeypatch):
    """An unexpected exception (a bug: here a ZeroDivisionError raised where the run's metrics
    are computed, after the closed loop ran and before anything is written) is exit 70, one
    line naming it as a bug and pointing at --debug, no traceback, the earlier set untouched;
    --debug raises it. (Fault injection: no input of flexjoint's reaches a real bug.)"""
    import flexjoint.experiments as experiments
    from flexjoint.errors import EXIT_INTERNAL_ERROR

    def broken(case, result):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(experiments, "case_metrics", broken)
    before = snapshot(prior)
    code, out, err = run(["simulate", *TINY, "--out", str(prior)], capsys)
    assert code == EXIT_INTERNAL_ERROR == 70
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("flexjoint simulate: internal error: ZeroDivisionError: float division by zero")
    assert "a bug in flexjoint" in lines[0] and "--debug" in lines[0]
    assert snapshot(prior) == before and leftovers(prior.parent) == []
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", "simulate", *TINY, "--out", str(prior)])
    assert snapshot(prior) == before and leftovers(prior.parent) == []


# ----------------------------------------------------------------------------------------------
# the console script as a real subprocess


def console() -> list[str]:
    script = Path(sys.executable).with_name("flexjoint")
    return [str(script)] if script.exists() else [sys.executable, "-m", "flexjoint.cli"]


def env(**extra: str) -> dict[str, str]:
    src = str(Path(flexjoint.__file__).resolve().parents[1])
    e = dict(os.environ, PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))
    e.update(extra)
    return e


#: Each is a real subprocess of the console script (≈ 2 s each); the default suite runs two of them
#: (every command's one-line errors are checked in-process in this file as well), the slow suite all.
SUBPROCESS = [
    (["simulate", *TINY, "--out", "{tmp}/FILE"], "simulate", "--out"),
    pytest.param(["flatness-check", "--samples", "0"], "flatness-check", "--samples", marks=pytest.mark.slow),
    pytest.param(["bench", "--arms", "bogus"], "bench", "--arms", marks=pytest.mark.slow),
    pytest.param(["info", "ur55"], "info", "ur55", marks=pytest.mark.slow),
    (["reproduce", "--plant", "moon"], "reproduce", "--plant"),
]


@pytest.mark.parametrize("argv, command, argument", SUBPROCESS,
                         ids=["simulate", "flatness-check", "bench", "info", "reproduce"])
def test_console_script(argv, command, argument, tmp_path):
    (tmp_path / "FILE").write_text("x")
    before = snapshot(tmp_path)
    p = subprocess.run(console() + [a.format(tmp=tmp_path) for a in argv], env=env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == EXIT_BAD_INPUT, p.stderr
    assert_one_line_error(p.stderr, command, argument)
    assert snapshot(tmp_path) == before


def test_console_script_sweep_with_a_failing_case_exits_3(tmp_path):
    """A sweep whose case raises (true J = 0.1 + 0.2 sin 0.2t turns negative) as a real
    subprocess: exit 3, every case a row (the failing one with status "error" and the reason,
    the other "ok"), the summary written, the count of errors on stderr, no traceback."""
    import pandas as pd

    spec = tmp_path / "spec.toml"
    spec.write_text('robot = "paper-printed"\nscheme = "csmc"\nduration = 0.2\nvariation = "paper"\n'
                    "[grid]\nmotor_inertia = [0.1, 1.0]\n")
    out = tmp_path / "sweep"
    p = subprocess.run(console() + ["sweep", str(spec), "--out", str(out), "--workers", "1"], env=env(),
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == EXIT_RUN_FAILED, p.stderr
    assert "Traceback" not in p.stderr
    table = pd.read_csv(out / "summary.csv").sort_values("motor_inertia")
    assert list(table["status"]) == ["error", "ok"]
    assert "non-positive" in table["error"].iloc[0]
    assert "(1 ok, 1 error)" in p.stderr or "(1 error, 1 ok)" in p.stderr, p.stderr
    assert len(pd.read_parquet(out / "results")) == 2


def test_console_script_no_command_and_debug(tmp_path):
    p = subprocess.run(console(), env=env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == EXIT_BAD_INPUT and "Traceback" not in p.stderr
    p = subprocess.run(console() + ["--debug", "info", "ur55"], env=env(), capture_output=True,
                       text=True, timeout=60)
    assert p.returncode != 0 and "Traceback" in p.stderr  # --debug: the traceback, on request


def test_a_reader_closing_stdout_early_is_not_an_error():
    proc = subprocess.Popen(console() + ["info", "--list"], env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # `| head -0`, closed long before the command has imported and printed
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == EXIT_OK and err == ""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_while_the_set_is_being_written(sig, prior):
    """The set is staged; the test hook holds it there; the signal arrives: exit 130, one line,
    the staging folder removed, the earlier set untouched."""
    before = snapshot(prior)
    proc = subprocess.Popen(console() + ["simulate", *TINY, "--seed", "5", "--out", str(prior)],
                            env=env(**{_io.HOLD_ENV: "60"}), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        staged = []
        while time.monotonic() < deadline and proc.poll() is None:
            staged = [d for d in prior.glob(_io.STAGING_PREFIX + "*")
                      if (d / "result.npz").is_file() and (d / "metrics.json").is_file()]
            if staged:
                break
            time.sleep(0.05)
        assert staged, "the run never staged its files"
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == EXIT_INTERRUPTED, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("flexjoint simulate: interrupted"), err
    assert signal.Signals(sig).name in lines[0]
    assert "Traceback" not in err
    assert leftovers(prior.parent) == []
    assert snapshot(prior) == before


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_while_simulating(sig, prior):
    """Interrupted in the closed loop (the progress bar has started): exit 130, one line about
    the interrupt, the earlier set untouched, nothing staged."""
    before = snapshot(prior)
    proc = subprocess.Popen(console() + ["simulate", "--duration", "60", "--progress",
                                         "--out", str(prior)],
                            env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        first = proc.stderr.read(1)  # the progress bar's first character: the loop is running
        assert first, "the run ended before it started"
        proc.send_signal(sig)
        _, rest = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = (first + rest).decode()
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last == f"flexjoint simulate: interrupted by {signal.Signals(sig).name}; partial " \
                   "outputs were removed"
    assert snapshot(prior) == before and leftovers(prior.parent) == []


@pytest.mark.parametrize("wrap", ["class body", "library"])
def test_an_interrupt_re_raised_as_another_error_is_still_an_interrupt(wrap, monkeypatch, capsys):
    """A real SIGINT whose KeyboardInterrupt Python turns into ``RuntimeError: Error calling
    __set_name__`` (it landed in a class being built while a module imported: seen once in 150
    Ctrl-C of ``flexjoint simulate``'s start, reported as an internal error, exit 70), or that a
    library wraps in an error of its own: exit 130 and the interrupt's one line. An error that
    only mentions an interrupt, with no signal received, stays what it is."""
    from flexjoint.commands import info

    class Field:
        def __set_name__(self, owner, name):
            signal.raise_signal(signal.SIGINT)  # the handler raises Terminated right here

    def interrupted(args):
        if wrap == "class body":
            type("Case", (), {"field": Field()})
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt as exc:
            raise OSError("a library's own error") from exc

    monkeypatch.setattr(info, "run", interrupted)
    code, _, err = run(["info", "paper-printed"], capsys)
    assert code == EXIT_INTERRUPTED and err.strip() == ("flexjoint info: interrupted by SIGINT; partial "
                                                       "outputs were removed"), err

    def disguised(args):  # no signal: a KeyboardInterrupt in a chain is not enough
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise RuntimeError("not a signal") from exc

    monkeypatch.setattr(info, "run", disguised)
    code, _, err = run(["info", "paper-printed"], capsys)
    assert code == 70 and "internal error: RuntimeError: not a signal" in err


def test_variation_note_only_when_it_is_true(tmp_path, capsys):
    """ur5's wrist body (0.19 kg) cannot take the paper's ±0.2 kg: one note, worded with the
    option; the two-link can, so it gets none (test_a_fresh_folder_gets_a_complete_set)."""
    code, _, err = run(["simulate", *TINY, "--robot", "ur5", "--stiffness", "1000",
                        "--motor-inertia", "0.5", "--motor-damping", "1", "--scenario", "paper",
                        "--gains", "paper", "--out", str(tmp_path / "ur5")], capsys)
    assert code in (EXIT_OK, EXIT_RUN_FAILED)
    notes = [line for line in err.splitlines() if "note:" in line]
    assert len(notes) == 1 and "body mass non-positive" in notes[0]
    assert notes[0].endswith("using --variation relative") and "variation='" not in notes[0]
    assert json.loads((tmp_path / "ur5" / "metrics.json").read_text())["settings"]["variation"] == "relative"
