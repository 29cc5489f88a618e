"""``benchmarks/robot_corpus.py`` on a few names, each row against a direct computation: the
loader, the design at its own dt, the nominal 3 s run and the arm scenario's case."""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import flexjoint
from flexjoint import bench, metrics, scenarios, simulate
from flexjoint.design import design_with_dt
from flexjoint.errors import InvalidModel, ModelWarning
from flexjoint.experiments import Case, run_case

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "robot_corpus.py"
NAMES = ("ur5", "panda", "double_pendulum_continuous", "bravo7_no_ee", "hector")


def _script():
    spec = importlib.util.spec_from_file_location("robot_corpus", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus") / "robot_corpus"
    mod = _script()
    assert mod.main(["--only", ",".join(NAMES), "--out", str(out)]) == 0
    data = json.loads(out.with_suffix(".json").read_text())
    return (mod, data, {r["robot"]: r for r in data["rows"]}, out.with_suffix(".md").read_text(),
            out.with_name(out.name + "_arms.md").read_text())


@pytest.mark.slow  # a few rows of the corpus: designs and 3 s + 10 s runs (≈ 1 min on 2 cores)
def test_corpus_rows_equal_a_direct_computation(corpus):
    mod, data, rows, md, arms_md = corpus
    assert set(rows) == set(NAMES) and data["spring"] == bench.ARM_SPRING
    for name in NAMES[:4]:
        r = rows[name]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ModelWarning)
            robot = flexjoint.load(name, **bench.ARM_SPRING)
        assert r["loads"] and r["n"] == robot.n
        assert r["continuous"] == sum(k == "continuous" for k in robot.joint_kinds)
        assert sorted(r["locked"]) == sorted(robot.links.auto_locked)
        assert r["warnings"] == [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
        case = Case(robot=name, gains="design", scenario="arm", compute_xi=False, **bench.ARM_SPRING)
        arm = scenarios.arm_scenario(robot, torque_limit=scenarios.torque_limit_of(robot, "urdf"), duration=10.0)
        d = design_with_dt(robot, scenario=arm)
        assert r["dt"] == d.dt and r["design"]["omega_o"] == d.omega_o and r["design"]["omega_c"] == d.omega_c
        assert r["design"]["elastic_modes_rad_s"] == [d.modes.lowest, d.modes.highest]
        nominal = scenarios.arm_scenario(robot, variation=0.0, d1_fraction=0.0, d2_fraction=0.0, duration=3.0, dt=d.dt)
        res = simulate.simulate(robot, d.controller(), nominal, dt=d.dt, compute_xi=False, progress=False,
                                log_every=10)
        assert r["nominal"]["status"] == metrics.end_status(res)
        assert r["nominal"]["max_abs_error_last_s"] == float(np.max(metrics.max_abs_error(res)))
        row = run_case(case)
        e_arm = max(v for k, v in row.items() if k.startswith("max_abs_error_last_1s_q"))
        assert r["arm"]["status"] == row["status"] and r["arm"]["max_abs_error_last_s"] == pytest.approx(e_arm, rel=1e-12)
        tracks = (r["nominal"]["status"] == "ok" and r["nominal"]["max_abs_error_last_s"] <= mod.NOMINAL_TARGET
                  and row["status"] == "ok" and e_arm <= mod.ARM_TARGET)
        assert r["tracks"] == tracks and (r["why"] == []) == tracks
        assert f"| {name} |" in md
    assert rows["panda"]["locked"] and rows["double_pendulum_continuous"]["continuous"] == 2
    # bravo7's range middle needs more gravity torque than its 9 N·m motors have; the arm
    # scenario moves off it (scenarios.arm_configuration) and the arm tracks
    bravo = rows["bravo7_no_ee"]
    assert bravo["reference_torque_ratio"] < 1.0 and bravo["tracks"]
    for name in ("ur5", "panda", "bravo7_no_ee"):
        assert f"| {name} |" in arms_md
    assert "| hector |" not in arms_md and "| double_pendulum_continuous |" not in arms_md
    hector = rows["hector"]
    with pytest.raises(InvalidModel, match="no movable joints"):
        flexjoint.load("hector", **bench.ARM_SPRING)
    assert not hector["loads"] and hector["refusal_class"] == "no movable joints" and not hector["tracks"]
    assert hector["why"][0].startswith("refused (no movable joints)") and hector["movable_1dof_joints"] == 0
    s = data["summary"]
    assert s["names"] == 5 and s["loaded"] == 4 and s["refusals_by_class"] == {"no movable joints": 1}
    arms = ("ur5", "panda", "bravo7_no_ee")
    assert s["arms"] == 3 and s["arms_tracking"] == sum(rows[k]["tracks"] for k in arms)
    assert arms_md.startswith(f"{s['arms_tracking']} of 3 fixed-base arms track")
