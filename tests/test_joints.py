"""Continuous joints as revolute joints without limits, and mimic joints locked with the joint
they mimic (:mod:`flexjoint.joints`, the loader's steps 3 and 4).

Continuous joints are checked three ways: the rebuilt model against Pinocchio's own model of the
same URDF at ``(cos q, sin q)`` (an independent parametrization of the same joints); the robot
against the same arm written with revolute joints and wide limits (an independent URDF); and
everything downstream — the packed kernels through the flatness map and the closed loop, the
SymPy map, the arm scenario, the design's configuration sampling and ``info`` — on the robot.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from arm_urdfs import continuous_arm, gripper_arm
from flexjoint import flatness, scenarios
from flexjoint.cli import main as cli_main
from flexjoint.errors import InvalidModel, ModelWarning
from flexjoint.joints import UNLIMITED, revolute_for_continuous
from flexjoint.loading import _erd_urdf_path, load_links

SPRING = dict(stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)


def _load(source, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)  # these robots need no note
        return flexjoint.load(source, **SPRING, **kw)


def _as_cos_sin(original: pin.Model, q: np.ndarray) -> np.ndarray:
    """A configuration of the rebuilt model (one angle per joint) in the original's coordinates."""
    out = []
    for j in range(1, original.njoints):
        x = q[j - 1]
        out += [math.cos(x), math.sin(x)] if original.joints[j].nq == 2 else [x]
    return np.array(out)


def _matrices(robot, q, v, a):
    return (robot.mass_matrix(q), robot.coriolis_matrix(q, v), robot.gravity(q), robot.inverse_dynamics(q, v, a))


# ---------------------------------------------------------------------------------------------
# continuous joints
# ---------------------------------------------------------------------------------------------


def test_continuous_joints_are_revolute_joints_without_limits(tmp_path):
    path = continuous_arm(tmp_path)
    original = pin.buildModelFromUrdf(str(path))
    kinds = [original.joints[j].shortname() for j in range(1, original.njoints)]
    assert kinds == ["JointModelRUBZ", "JointModelRY", "JointModelRevoluteUnboundedUnaligned"]  # the fixture
    robot = _load(path)
    model = robot.links.model
    assert robot.n == 3 and model.nq == model.nv == 3
    assert robot.joint_kinds == ("continuous", "revolute", "continuous")
    assert [model.joints[j].shortname() for j in range(1, 4)] == [
        "JointModelRZ", "JointModelRY", "JointModelRevoluteUnaligned"]
    np.testing.assert_allclose(model.joints[3].extract().axis, [0.0, 0.6, 0.8], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.lowerPositionLimit, [-UNLIMITED, -2.0, -UNLIMITED])
    np.testing.assert_array_equal(model.upperPositionLimit, [UNLIMITED, 1.5, UNLIMITED])
    np.testing.assert_array_equal(model.effortLimit, original.effortLimit)
    np.testing.assert_array_equal(model.velocityLimit, original.velocityLimit)
    assert [f.name for f in model.frames] == [f.name for f in original.frames]


def test_rebuilt_model_equals_pinocchios_at_cos_sin(tmp_path, rng):
    """RNEA, CRBA, C, G and every frame placement of the rebuilt model at q equal Pinocchio's
    unbounded joints at (cos q, sin q) — the same arithmetic, so to rounding."""
    original = pin.buildModelFromUrdf(str(continuous_arm(tmp_path)))
    model = revolute_for_continuous(original)
    d0, d1 = original.createData(), model.createData()
    for _ in range(10):
        q, v, a = rng.uniform(-7, 7, 3), rng.normal(size=3), rng.normal(size=3)
        qc = _as_cos_sin(original, q)
        scale = 1.0 + np.abs(pin.rnea(model, d1, q, v, a)).max()
        np.testing.assert_allclose(pin.rnea(model, d1, q, v, a), pin.rnea(original, d0, qc, v, a), rtol=0,
                                   atol=1e-14 * scale)
        np.testing.assert_allclose(pin.crba(model, d1, q), pin.crba(original, d0, qc), rtol=0, atol=1e-15)
        np.testing.assert_allclose(pin.computeCoriolisMatrix(model, d1, q, v),
                                   pin.computeCoriolisMatrix(original, d0, qc, v), rtol=0, atol=1e-14)
        pin.framesForwardKinematics(model, d1, q)
        pin.framesForwardKinematics(original, d0, qc)
        for f in range(model.nframes):
            np.testing.assert_allclose(d1.oMf[f].homogeneous, d0.oMf[f].homogeneous, rtol=0, atol=1e-14)
    assert revolute_for_continuous(model) is model  # nothing left to rebuild


def test_continuous_arm_equals_the_revolute_rewrite(tmp_path, rng):
    cont = _load(continuous_arm(tmp_path))
    rev = _load(continuous_arm(tmp_path, continuous=False))
    assert rev.joint_kinds == ("revolute",) * 3
    for _ in range(10):
        q, v, a = rng.uniform(-7, 7, 3), rng.normal(size=3), rng.normal(size=3)
        for x, y in zip(_matrices(cont, q, v, a), _matrices(rev, q, v, a)):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * (1 + np.abs(y).max()))


def test_continuous_joint_in_a_raw_pinocchio_model_for_the_links_and_the_symbolic_map(tmp_path, rng):
    """PinocchioLinks and flexjoint.symbolic take a pin.Model with unbounded joints as it is."""
    from flexjoint import symbolic
    from flexjoint.links import PinocchioLinks

    original = pin.buildModelFromUrdf(str(continuous_arm(tmp_path)))
    links = PinocchioLinks(original)
    assert links.joint_kinds == ("continuous", "revolute", "continuous") and links.n == 3
    q, v, a = rng.uniform(-4, 4, 3), rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(links.inverse_dynamics(q, v, a),
                               pin.rnea(original, original.createData(), _as_cos_sin(original, q), v, a),
                               rtol=0, atol=1e-13)
    M, C, G = symbolic.link_dynamics(original).numeric()(q, v)
    np.testing.assert_allclose(M, links.mass_matrix(q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(C, links.coriolis_matrix(q, v), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(G, links.gravity(q), rtol=1e-12, atol=1e-12)


@pytest.mark.slow  # 7 s: a SymPy derivation
def test_symbolic_flatness_map_of_a_continuous_arm_equals_the_numeric_one(tmp_path, rng):
    from flexjoint import symbolic

    robot = _load(continuous_arm(tmp_path))
    sym = symbolic.derive(robot)
    jets = rng.normal(size=(4, 5, 3))
    jets[:, 0] *= 3.0  # angles beyond ±π on the continuous joints
    num = flatness.forward(robot, jets)
    out = sym.numeric()(jets)
    for key in ("theta", "dtheta", "tau"):
        ref = getattr(num, key)
        np.testing.assert_allclose(getattr(out, key), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_arm_scenario_and_design_sample_a_full_turn_on_continuous_joints(tmp_path):
    robot = _load(continuous_arm(tmp_path))
    lo, hi = scenarios.joint_limits(robot)
    np.testing.assert_array_equal(lo, [-np.pi, -2.0, -np.pi])
    np.testing.assert_array_equal(hi, [np.pi, 1.5, np.pi])
    np.testing.assert_array_equal(scenarios.nominal_configuration(robot), [0.0, -0.25, 0.0])
    sc = scenarios.arm_scenario(robot)
    jets = sc.reference.jets(np.array([0.0]), 1)
    # amplitude min(0.1 · range, 0.5): 0.5 rad on the continuous joints (range 2π), 0.35 on the other
    np.testing.assert_allclose(jets[1, 0], [0.5 * 1.0, 0.35 * (0.5 + 0.75), 0.5 * 1.0], rtol=1e-14)
    from flexjoint import design

    modes = design.elastic_modes(robot, samples=32)
    for q in (modes.q_lowest, modes.q_highest):
        assert np.all(q >= lo) and np.all(q <= hi)
    assert modes.lowest > 0 and modes.highest >= modes.lowest


def test_info_says_continuous(tmp_path, capsys):
    assert cli_main(["info", "kinova"]) == 0
    out = capsys.readouterr().out
    assert "joint kinds:   continuous, revolute, revolute, continuous, revolute, continuous" in out


# ---------------------------------------------------------------------------------------------
# Kinova against its continuous joints rewritten as revolute joints
# ---------------------------------------------------------------------------------------------


def _kinova_as_revolute(tmp_path):
    """kinova.urdf with every continuous joint written as revolute with limits ±1000 rad (its
    effort and velocity limits kept)."""
    tree = ET.parse(_erd_urdf_path("kinova"))
    count = 0
    for joint in tree.getroot().findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", "-1000")
            limit.set("upper", "1000")
            count += 1
    assert count == 3
    path = tmp_path / "kinova_revolute.urdf"
    tree.write(path)
    return path


@pytest.fixture(scope="module")
def kinova_pair(tmp_path_factory):
    cont = _load("kinova")
    rev = _load(_kinova_as_revolute(tmp_path_factory.mktemp("kinova")))
    return cont, rev


def test_kinova_link_side_and_limits_equal_the_revolute_rewrite(kinova_pair, rng):
    cont, rev = kinova_pair
    assert cont.joint_kinds.count("continuous") == 3 and rev.joint_kinds == ("revolute",) * 6
    np.testing.assert_array_equal(cont.links.model.effortLimit, rev.links.model.effortLimit)
    np.testing.assert_array_equal(scenarios.effort_limits(cont), scenarios.effort_limits(rev))
    for _ in range(20):
        q, v, a = rng.uniform(-6, 6, 6), rng.normal(size=6), rng.normal(size=6)
        for x, y in zip(_matrices(cont, q, v, a), _matrices(rev, q, v, a)):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * (1 + np.abs(y).max()))


def test_kinova_flatness_map_equals_the_revolute_rewrite(kinova_pair, rng):
    cont, rev = kinova_pair
    jets = rng.normal(size=(16, 5, 6))
    jets[:, 0] *= 3.0
    a, b = flatness.forward(cont, jets), flatness.forward(rev, jets)
    for key in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
        y = getattr(b, key)
        np.testing.assert_allclose(getattr(a, key), y, rtol=1e-12, atol=1e-12 * (1 + np.abs(y).max()))
    np.testing.assert_allclose(flatness.alpha(cont, jets[0, 0]), flatness.alpha(rev, jets[0, 0]), rtol=1e-12)


def test_kinova_closed_loop_equals_the_revolute_rewrite(kinova_pair):
    """1 s of the designed CSMC on the arm scenario (K, J, mass variation, disturbances, the URDF's
    torque limits), both from the same design gains."""
    from flexjoint import design
    from flexjoint.simulate import simulate

    cont, rev = kinova_pair
    sc_c, sc_r = scenarios.arm_scenario(cont, duration=1.0), scenarios.arm_scenario(rev, duration=1.0)
    d = design.design(cont, scenario=sc_c, samples=16)
    runs = [simulate(robot, d.controller(), sc, duration=1.0, log_every=10, progress=False)
            for robot, sc in ((cont, sc_c), (rev, sc_r))]
    assert runs[0].status == runs[1].status
    assert np.isfinite(runs[0].q).all() and np.ptp(runs[0].q) > 0
    for key in ("q", "theta", "tau"):
        x, y = np.asarray(getattr(runs[0], key)), np.asarray(getattr(runs[1], key))
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * (1 + np.abs(y).max()))


# ---------------------------------------------------------------------------------------------
# mimic joints
# ---------------------------------------------------------------------------------------------


def _reduced_mass_matrix(path, positions, q):
    """M(q) of Pinocchio's own model of ``path`` with the joints ``positions`` locked there."""
    full = pin.buildModelFromUrdf(str(path))
    q_ref = pin.neutral(full)
    for name, value in positions.items():
        q_ref[full.joints[full.getJointId(name)].idx_q] = value
    model = pin.buildReducedModel(full, [full.getJointId(n) for n in positions], q_ref)
    M = pin.crba(model, model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def test_mimic_gripper_is_locked_with_the_joint_it_mimics(tmp_path, rng):
    path = gripper_arm(tmp_path)
    with pytest.warns(ModelWarning) as record:
        robot = flexjoint.load(path, **SPRING)
    assert robot.joint_names == ("j1", "j2")
    # finger_left at its neutral 0; finger_right where its relation puts it: −1 · 0 + 0.01
    assert dict(robot.links.locked) == {"finger_left": 0.0, "finger_right": 0.01}
    assert dict(robot.links.auto_locked) == {"finger_left": "mimicked", "finger_right": "mimics 'finger_left'"}
    lines = [str(w.message) for w in record if issubclass(w.category, ModelWarning)]
    assert len(lines) == 1  # one line, naming both and how to choose otherwise
    for word in ("finger_left = 0", "finger_right = 0.01 (mimics 'finger_left')", "lock={'finger_left': POSITION}"):
        assert word in lines[0], lines[0]
    assert "pad_mount" not in lines[0]  # a fixed joint's <mimic> moves nothing
    q = rng.uniform(-1, 1, 2)
    np.testing.assert_allclose(robot.mass_matrix(q), _reduced_mass_matrix(path, robot.links.locked, q), rtol=1e-14)


def test_mimic_positions_follow_the_lock_given(tmp_path):
    path = gripper_arm(tmp_path)
    with pytest.warns(ModelWarning, match=r"locked finger_right = -0.02 \(mimics 'finger_left'\)"):
        robot = flexjoint.load(path, lock={"finger_left": 0.03}, **SPRING)
    assert dict(robot.links.locked) == pytest.approx({"finger_left": 0.03, "finger_right": -0.02}, abs=1e-15)
    assert dict(robot.links.auto_locked) == {"finger_right": "mimics 'finger_left'"}
    with warnings.catch_warnings():  # both named: the caller chose, nothing to say
        warnings.simplefilter("error", ModelWarning)
        named = flexjoint.load(path, lock=("finger_left", "finger_right"), **SPRING)
    assert dict(named.links.locked) == {"finger_left": 0.0, "finger_right": 0.0} and not named.links.auto_locked
    both = _load(path, lock={"finger_left": 0.01, "finger_right": None})
    assert dict(both.links.locked) == {"finger_left": 0.01, "finger_right": 0.0}


def test_panda_by_name_is_the_seven_joint_arm(panda, rng):
    with pytest.warns(ModelWarning, match="panda_finger_joint1 = 0, panda_finger_joint2 = 0"):
        by_name = flexjoint.load("panda", **SPRING)
    assert by_name.joint_names == panda.joint_names and by_name.n == 7
    for _ in range(5):
        q = rng.uniform(-1, 1, 7)
        np.testing.assert_allclose(by_name.mass_matrix(q), panda.mass_matrix(q), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(by_name.gravity(q), panda.gravity(q), rtol=1e-14, atol=1e-13)


def test_mimic_loop_is_refused(tmp_path):
    path = gripper_arm(tmp_path)
    text = path.read_text().replace(
        '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>',
        '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/><mimic joint="finger_right"/></joint>')
    path.write_text(text)
    with pytest.raises(InvalidModel, match="mimic relations .* form a loop"):
        load_links(path)


def test_cli_notes_what_it_locked_and_takes_positions(tmp_path, capsys):
    path = gripper_arm(tmp_path)
    assert cli_main(["info", str(path), "--lock", "finger_left=0.02"]) == 0
    out, err = capsys.readouterr()
    assert "locked:        finger_left = 0.02 (--lock), finger_right = -0.01 (mimics 'finger_left')" in out
    notes = [line for line in err.splitlines() if line]
    assert len(notes) == 1 and notes[0].startswith("flexjoint info: note: robot 'gripper_arm': locked ")
    assert "--lock finger_left=POSITION" in notes[0] and "lock={" not in notes[0]
