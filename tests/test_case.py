"""A Case is the one description of a run: validation of every field, the defaults it resolves
from the robot's name (and how they meet the case_id), the one builder (the drift fixes), the API's
documented errors, and ``flexjoint simulate`` ≡ ``flexjoint sweep`` on a case that sets every
simulate option (the same result files, bit for bit)."""

from __future__ import annotations

import argparse
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from flexjoint import cli, design, paper, scenarios
from flexjoint.columns import column
from flexjoint.commands import simulate as simulate_cmd
from flexjoint.errors import InvalidArgument, InvalidArgumentType
from flexjoint.experiments import LocalExecutor, Plan, build, case_metrics, execute, robot_for, run_case
from flexjoint.experiments import spec as sp
from flexjoint.experiments.case import CASE_FIELDS, Case, is_paper_arm
from flexjoint.loading import TWO_LINK_URDF
from flexjoint.simulate import SimulationResult

UR5 = dict(robot="ur5", stiffness=1000.0, motor_inertia=1.0, motor_damping=1.0)


# ---------------------------------------------------------------------------------------------
# validation: every field by type and range, one error naming it


@pytest.mark.parametrize("kw, key, kind", [
    ({"order": 2.5}, "order", InvalidArgumentType),
    ({"order": "3"}, "order", InvalidArgumentType),
    ({"order": True}, "order", InvalidArgumentType),
    ({"order": 9}, "order", InvalidArgument),
    ({"lock": "joint1"}, "lock", InvalidArgumentType),
    ({"lock": ("joint1", "joint1")}, "lock", InvalidArgument),
    ({"seed": -1}, "seed", InvalidArgument),
    ({"seed": 1.0}, "seed", InvalidArgumentType),
    ({"duration": 0.001}, "log_every", InvalidArgument),  # 10 periods logged every 10: one sample
    ({"duration": 0.00015}, "duration", InvalidArgument),
    ({"windows": [[1]]}, "windows", InvalidArgument),
    ({"windows": "0:1"}, "windows", InvalidArgumentType),
    ({"windows": []}, "windows", InvalidArgument),
    ({"plant": "bullet"}, "plant", InvalidArgument),
    ({"scheme": 5}, "scheme", InvalidArgumentType),
    ({"scheme": "pid"}, "scheme", InvalidArgument),
    ({"gains": "auto"}, "gains", InvalidArgument),
    ({"compensation": "model", "scheme": "smc"}, "compensation", InvalidArgument),
    ({"scenario": "none"}, "scenario", InvalidArgument),
    ({"scenario": "nominal", "variation": "paper"}, "variation", InvalidArgument),
    ({"scenario": "arm", "disturbance_scale": 2.0}, "disturbance_scale", InvalidArgument),
    ({"torque_limit": "max"}, "torque_limit", InvalidArgument),
    ({"torque_limit": (100.0, -1.0)}, "torque_limit", InvalidArgument),
    ({"torque_limit": float("inf")}, "torque_limit", InvalidArgument),
    ({"amplitude": float("nan")}, "amplitude", InvalidArgument),
    ({"amplitude": "big"}, "amplitude", InvalidArgumentType),
    ({"stiffness": "abc"}, "stiffness", InvalidArgumentType),
    ({"stiffness": (100.0, 0.0)}, "stiffness", InvalidArgument),
    ({"compute_xi": "yes"}, "compute_xi", InvalidArgumentType),
    ({"substeps": 0}, "substeps", InvalidArgument),
    ({"noise_std": -1e-3}, "noise_std", InvalidArgument),
    ({"gravity": "down"}, "gravity", InvalidArgumentType),
    ({"robot": ""}, "robot", InvalidArgumentType),
])
def test_every_field_is_checked_and_named(kw, key, kind):
    with pytest.raises(kind) as exc:
        Case(**{"robot": "paper-printed", "duration": 0.05, **kw})
    assert exc.value.argument == key and type(exc.value) is kind, str(exc.value)


def test_messages_say_what_would_be_valid():
    with pytest.raises(InvalidArgument, match="one of flexjoint, mujoco"):
        Case(plant="bullet")
    with pytest.raises(InvalidArgument, match="use log_every ≤ 9"):
        Case(duration=0.001)
    with pytest.raises(InvalidArgumentType, match=r"\('joint1',\)"):
        Case(lock="joint1")
    with pytest.raises(InvalidArgument) as exc:
        Case.from_dict({"robot": "two-link", "colour": "red"})
    assert exc.value.argument == "colour"


def test_values_are_normalised_once():
    a = Case(robot="paper-printed", lock=["a"], stiffness=100, torque_limit=[50, 0], amplitude=[0.5],
             windows=[[0, 1]], duration=1.0)
    assert a.lock == ("a",) and a.stiffness == (100.0,) and a.amplitude == 0.5 and a.windows == ((0.0, 1.0),)
    assert a.torque_limit == (50.0, 0.0)  # 0: unlimited on that joint
    assert Case(robot="paper-printed", torque_limit=0).torque_limit is None  # 0 everywhere: unlimited
    assert Case(robot="paper-printed", torque_limit=[0, 0]).torque_limit is None
    assert Case(scheme="proposed") == Case(scheme="csmc")  # Table 2's row name
    assert hash(Case(lock=["a"])) == hash(Case(lock=("a",)))


# ---------------------------------------------------------------------------------------------
# defaults resolved from the robot's name, and the case_id


def test_robot_dependent_defaults():
    for name in ("two-link", "two-link-closed-form", "paper-printed", str(TWO_LINK_URDF)):
        c = Case(robot=name)
        assert (c.scenario, c.gains, c.duration, c.torque_limit, c.amplitude) == ("paper", "paper", 50.0, 100.0, 1.0)
        assert (c.omega_o, c.omega_c, c.lam, c.order) == (40.0, 9.0, 2500.0, 5)
    u = Case(**UR5)
    assert (u.scenario, u.gains, u.duration, u.torque_limit, u.amplitude) == ("arm", "design", 10.0, "urdf", None)
    assert (u.omega_o, u.omega_c, u.lam) == (None, None, None)
    # the scenario decides the rest: ur5 on the paper scenario gets its length, limit, amplitude
    p = Case(**UR5, scenario="paper")
    assert (p.duration, p.torque_limit, p.amplitude, p.gains) == (50.0, 100.0, 1.0, "design")
    assert Case(scheme="adrc").order == 1 and Case(**UR5, gains="paper").omega_o == 40.0


def test_the_packaged_urdf_is_the_papers_arm_and_a_copy_is_not(tmp_path):
    assert is_paper_arm(str(TWO_LINK_URDF)) and is_paper_arm("two-link") and not is_paper_arm("ur5")
    copy = tmp_path / "arm.urdf"
    shutil.copy(TWO_LINK_URDF, copy)
    assert not is_paper_arm(str(copy))  # the loader names it "arm": not the paper's built-in names
    assert robot_for(Case(robot=str(TWO_LINK_URDF))).name == "two-link"
    assert robot_for(Case(robot=str(copy))).name == "arm"


def test_written_out_defaults_give_the_same_case_and_id():
    u = Case(**UR5)
    explicit = Case(**UR5, scenario="arm", gains="design", duration=10.0, torque_limit="urdf", order=5)
    assert explicit == u and explicit.case_id == u.case_id
    paper_written = Case(robot="paper-printed", scenario="paper", gains="paper", omega_o=40, omega_c=9.0,
                         lam=2500, duration=50, torque_limit=100, amplitude=1, order=5)
    assert paper_written.case_id == Case(robot="paper-printed").case_id
    # "auto" variation is decided by the robot's K, J, masses in the builder: kept as asked
    assert Case(variation="auto").case_id != Case(variation="paper").case_id
    assert Case(omega_o=41.0).case_id != Case().case_id


def test_replace_resolves_the_defaulted_fields_again():
    two = Case()
    assert two.replace(**UR5) == Case(**UR5)  # ur5's scenario, gains, duration, torque limit
    assert Case(**UR5).replace(robot="paper-printed", stiffness=None, motor_inertia=None,
                               motor_damping=None) == Case(robot="paper-printed")
    given = Case(duration=3.0, torque_limit=None)  # given fields stay
    moved = given.replace(**UR5)
    assert moved.duration == 3.0 and moved.torque_limit is None and moved.scenario == "arm"
    assert Case(scheme="adrc").replace(scheme="csmc").order == 5  # the scheme's own order again


def test_json_round_trip_and_fields():
    c = Case(**UR5, lock=("wrist_3_joint",), amplitude=(0.1, 0.2, 0.1, 0.2, 0.1), torque_limit=(150, 0, 150, 28, 28),
             windows=((0.0, 1.0),), compute_xi=False, duration=2.0)
    d = json.loads(c.to_json())
    assert list(c.to_dict()) == list(CASE_FIELDS) and set(d) == set(CASE_FIELDS)
    back = Case.from_dict(d)
    assert back == c and back.case_id == c.case_id


# ---------------------------------------------------------------------------------------------
# the API's documented errors


@pytest.mark.parametrize("call, argument", [
    (lambda: execute("x"), "plan"),
    (lambda: execute([Case()]), "plan"),
    (lambda: execute(Plan.of([Case(duration=0.05)]), "local"), "executor"),
    (lambda: Plan("x"), "plan"),
    (lambda: Plan.of([Case(), "case"]), "plan"),
    (lambda: build("two-link"), "case"),
])
def test_entry_points_raise_the_documented_types(call, argument):
    with pytest.raises(InvalidArgumentType) as exc:
        call()
    assert exc.value.argument == argument


def test_a_case_that_cannot_be_built_is_an_error_row_or_raises():
    bad = Case(robot="paper-printed", amplitude=(1.0, 2.0, 3.0), duration=0.05)  # 3 values, 2 joints
    row = run_case(bad)
    assert row["status"] == "error" and "amplitude" in row["error"] and "2 joints" in row["error"]
    with pytest.raises(InvalidArgument, match="amplitude"):
        run_case(bad, errors="raise")


# ---------------------------------------------------------------------------------------------
# the one builder: the drift fixes


@pytest.mark.slow  # 15 s cold: two ur5 arm-scenario builds with the design
def test_arm_scenario_takes_the_urdf_efforts_and_the_cases_amplitude():
    robot = robot_for(Case(**UR5))
    s = build(Case(**UR5, duration=1.0)).scenario
    np.testing.assert_array_equal(s.torque_limits, scenarios.effort_limits(robot))  # not 100 N·m
    assert np.all(np.isfinite(s.torque_limits)) and not np.all(s.torque_limits == 100.0)
    lo, hi = scenarios.joint_limits(robot)
    t = np.linspace(0.0, 3.0, 7)
    shape = np.array([[1.0, 0.0], [0.5, 0.5]])[np.arange(robot.n) % 2]
    pattern = shape[:, 0] * np.sin(t)[:, None] + shape[:, 1] * np.sin(1.5 * t)[:, None]
    mid = 0.5 * (lo + hi)
    default = np.minimum(0.1 * (hi - lo), 0.5)
    np.testing.assert_allclose(s.reference(t), mid + default * pattern, rtol=0, atol=1e-12)
    given = build(Case(**UR5, duration=1.0, amplitude=0.05)).scenario
    np.testing.assert_allclose(given.reference(t), mid + 0.05 * pattern, rtol=0, atol=1e-12)
    unlimited = build(Case(**UR5, duration=1.0, torque_limit=None)).scenario
    assert unlimited.torque_limit is None


def test_the_case_holds_compensation_design_substeps_quantization():
    case = Case(**UR5, duration=0.02, log_every=1, compensation="model", substeps=2, quantization=1e-6,
                noise_std=1e-6, seed=3, omega_c=15.0)
    setup = build(case)
    want = design.design(setup.robot, dt=setup.dt, scenario=setup.scenario, compensation="model", omega_c=15.0)
    assert setup.design is not None and setup.design.omega_o == pytest.approx(want.omega_o, rel=1e-12)
    assert setup.controller.compensation == "model" and setup.settings["omega_c"] == 15.0
    row, res = run_case(case, keep=True, setup=setup, errors="raise")
    assert res.meta["substeps"] == 2 and res.meta["quantization"] == 1e-6 and res.meta["seed"] == 3
    assert res.meta["compensation"] == "model" and res.meta["settings"]["case_id"] == case.case_id
    assert row["status"] == res.status


def test_auto_variation_falls_back_to_relative_with_the_reason():
    setup = build(Case(**UR5, scenario="paper", duration=0.05))
    assert setup.variation == "relative" and "body mass non-positive" in setup.variation_note
    printed = build(Case(robot="paper-printed", duration=0.05))
    assert printed.variation == "paper" and printed.variation_note is None


# ---------------------------------------------------------------------------------------------
# the command line and the spec: one case, the same defaults


def _args(argv):
    parser = argparse.ArgumentParser(prog="flexjoint")
    simulate_cmd.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["simulate", *argv])


def test_cli_words_map_to_the_cases_names():
    none, nominal = (simulate_cmd.case_from_args(_args(["--scenario", s, "--robot", "paper-printed"]))
                     for s in ("none", "nominal"))
    assert none == nominal and none.scenario == "nominal"
    assert simulate_cmd.case_from_args(_args(["--gains", "auto"])).gains == "design"
    # every option of the command but --out and --progress sets a case field
    dests = set(vars(_args([]))) - {"command", "func", "out", "progress"}
    assert dests == {o.lstrip("-").replace("-", "_") for o in simulate_cmd.OPTIONS.values()}
    assert set(simulate_cmd.OPTIONS) <= set(CASE_FIELDS)


def test_a_spec_gets_the_same_defaults_as_simulate():
    argv = ["--robot", "ur5", "--stiffness", "1000", "--motor-inertia", "1", "--motor-damping", "1"]
    cli_case = simulate_cmd.case_from_args(_args(argv))
    spec = sp.parse_spec({**UR5, "scheme": "csmc"})
    assert sp.plan_from_spec(spec).cases == (cli_case,)


def _toml(d: dict) -> str:
    """A flat TOML table of a case's fields (strings, numbers, booleans, lists of them)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)
    return "".join(f"{k} = {value(v)}\n" for k, v in d.items() if v is not None)


#: Every option of ``flexjoint simulate`` but --out and --progress, none at its default.
EVERY_OPTION = [
    "--robot", "ur5", "--stiffness", "1000,900,800,700,600", "--motor-inertia", "1",
    "--motor-damping", "1,1,1,0.5,0.5", "--lock", "wrist_3_joint", "--gravity", "9.7",
    "--controller", "csmc", "--scenario", "paper", "--duration", "0.3", "--dt", "2e-4",
    "--start", "reference", "--log-every", "3", "--discretization", "zoh", "--substeps", "2",
    "--gains", "auto", "--omega-o", "800", "--omega-c", "12", "--order", "4", "--lam", "5000",
    "--anti-windup", "clamp", "--compensation", "model", "--eta", "11", "--phi", "0.4",
    "--torque-limit", "150,150,0,28,28", "--amplitude", "0.2,0.1,0.1,0.3,0.2",
    "--disturbance-scale", "0.5", "--variation", "relative", "--noise", "1e-5",
    "--quantization", "1e-6", "--seed", "4", "--state-bound", "1e5", "--windows", "0:0.1,0.1:0.3",
    "--no-xi",
]


def test_sweep_of_a_case_writes_what_simulate_writes(tmp_path):
    """A case with every simulate option set: ``flexjoint simulate`` and ``flexjoint sweep
    --keep-results`` of that case give the same result.npz (every array bit for bit), the same
    metrics.json (timings and the command line aside), and the sweep's row holds metrics.json's
    numbers."""
    case = simulate_cmd.case_from_args(_args(EVERY_OPTION))
    assert all(getattr(case, f) is not None for f in CASE_FIELDS)  # nothing left to a default
    sim = tmp_path / "sim"
    assert cli.main(["simulate", *EVERY_OPTION, "--out", str(sim)]) in (0, 3)
    spec = tmp_path / "case.toml"
    d = case.to_dict()
    spec.write_text(_toml(d))
    sweep = tmp_path / "sweep"
    assert cli.main(["sweep", str(spec), "--out", str(sweep), "--workers", "1", "--quiet", "--keep-results"]) == 0
    kept = sweep / "cases" / case.case_id
    a, b = np.load(sim / "result.npz"), np.load(kept / "result.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        if k != "meta":
            assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k
    meta_a, meta_b = (json.loads(str(z["meta"])) for z in (a, b))
    meta_a.pop("wall_time_s"), meta_b.pop("wall_time_s")
    assert meta_a == meta_b and meta_a["settings"]["case_id"] == case.case_id
    ja, jb = (json.loads((p / "metrics.json").read_text()) for p in (sim, kept))
    for k in ("wall_time_s", "wall_time_total_s", "argv"):
        ja.pop(k, None), jb.pop(k, None)
    assert ja == jb
    # the row: the same numbers as metrics.json, under the columns' names
    row = pd.read_parquet(sweep / "results").iloc[0]
    assert row["case_id"] == case.case_id and row["status"] == ja["status"]
    res = SimulationResult.from_npz(kept / "result.npz")
    n = res.n
    for w in ja["windows"]:
        for metric in ("iae", "itae"):
            want = [np.nan if v is None else v for v in w[metric]]
            got = [row[column(metric, j, (w["t0"], w["t1"]))] for j in range(n)]
            np.testing.assert_array_equal(got, want)
    for metric, key in (("max_abs_error_last_1s", "max_abs_error_last"), ("chattering", "chattering_index")):
        np.testing.assert_array_equal([row[column(metric, j)] for j in range(n)], ja[key])
    assert row["t_end"] == ja["t_end"]
    np.testing.assert_array_equal([row[column("max_abs_tau_cmd", j)] for j in range(n)],
                                  np.abs(res.tau_cmd).max(axis=0))
    again = case_metrics(case, res).row()  # the stored row is the metrics object's row of this result
    np.testing.assert_array_equal([row[k] for k in again], list(again.values()))


def test_paper_gains_of_a_case_are_the_papers():
    c = Case(robot="paper-printed", duration=0.05)
    ctl = build(c).controller
    ref = paper.scheme("csmc").controller(2)
    np.testing.assert_array_equal(ctl.observer_gains.L, ref.observer_gains.L)
    assert execute(Plan.of([c]), LocalExecutor(1), progress=False)["status"].iloc[0] == "ok"


STIFF = dict(robot="two-link", stiffness=4.0e4, motor_inertia=0.05, gains="design")


def test_an_unset_dt_is_the_designs_and_a_given_one_is_kept():
    """Item 5's one rule: the paper's gains resolve dt to 0.1 ms in the case; the design's leave it
    unset (its own id) and the builder runs at the design's period (design_with_dt)."""
    assert Case(robot="paper-printed").dt == paper.SECTION4["dt"] and Case(robot="ur5").dt is None
    assert Case(robot="ur5") != Case(robot="ur5", dt=1e-4)
    assert Case(robot="ur5").replace(robot="two-link").dt == paper.SECTION4["dt"]  # defaulted: resolved again
    case = Case(**STIFF, duration=0.01, log_every=1)
    setup = build(case)
    want = design.design_with_dt(setup.robot, scenario=setup.scenario)
    assert setup.dt_from_design and setup.dt == want.dt < design.BASE_DT and setup.design.dt_ok
    assert setup.observer.dt == setup.dt and setup.scenario.dt == setup.dt
    assert setup.settings["dt"] == setup.dt and setup.settings["dt_from"] == "design"
    row, res = run_case(case, keep=True, setup=setup, errors="raise")
    assert res.meta["dt"] == setup.dt and row["t_end"] == pytest.approx(0.01)
    np.testing.assert_allclose(np.diff(res.t), setup.dt, rtol=1e-9)
    kept = build(Case(**STIFF, duration=0.01, dt=1e-4))
    assert not kept.dt_from_design and kept.dt == 1e-4 and not kept.design.dt_ok


def test_a_sweep_of_cases_without_dt_runs_them_at_the_designs_dt(tmp_path, capsys):
    """sweep: the cases that leave dt to the design run at its period (as simulate without --dt),
    and the sweep says in one line how many do."""
    spec = tmp_path / "stiff.toml"
    spec.write_text(_toml({k: v for k, v in STIFF.items() if k != "robot"} | {"robot": "two-link"})
                    + 'scenario = "nominal"\nduration = 0.01\nlog_every = 1\n')
    out = tmp_path / "sweep"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet", "--keep-results"]) == 0
    err = capsys.readouterr().err
    assert "flexjoint sweep: note: 1 of 1 cases leave dt to the design" in err
    (case_dir,) = (out / "cases").iterdir()
    m = json.loads((case_dir / "metrics.json").read_text())
    want = build(Case(**STIFF, scenario="nominal", duration=0.01, log_every=1)).dt
    assert m["settings"]["dt"] == want < 1e-4 and m["settings"]["dt_from"] == "design" and m["dt"] == want
