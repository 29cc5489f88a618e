"""Every bad input raises a clear error naming the problem and the fix; the output layer (strict
JSON, output-path checks, atomic files and result sets, signals) keeps folders consistent."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import flexjoint
from flexjoint.links import PinocchioLinks
from flexjoint.loading import MissingParameterError
from flexjoint.robot import TruePlant


def write_urdf(tmp_path: Path, joints_xml: str, extra: str = "", name: str = "arm") -> Path:
    """A URDF with a base link, the given joints (each a child link 'l<i>' with 1 kg at 0.5 m) and extras."""
    body = textwrap.dedent(joints_xml)
    links = "".join(
        f'<link name="l{i}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
        f'<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>\n'
        for i in range(1, body.count("<joint") + 1)
    )
    text = (
        f'<?xml version="1.0"?>\n<robot name="{name}" xmlns:flexjoint="urn:flexjoint:urdf:1">\n'
        f'<link name="base"/>\n{links}{body}{extra}</robot>\n'
    )
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def joint(name: str, kind: str, parent: str, child: str, extra: str = "") -> str:
    limit = '<limit lower="-3" upper="3" effort="10" velocity="10"/>' if kind in ("revolute", "prismatic") else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>{limit}{extra}</joint>\n'
    )


SPRING = dict(stiffness=10.0, motor_inertia=1.0, motor_damping=0.1)


# ---------------------------------------------------------------------------------------------
# sources
# ---------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no_such_arm.urdf"):
        flexjoint.load(tmp_path / "no_such_arm.urdf", **SPRING)
    with pytest.raises(FileNotFoundError, match="not found"):
        flexjoint.load("missing/arm.urdf", **SPRING)


def test_malformed_xml(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(ValueError, match=r"malformed XML in URDF file '.*broken\.urdf'.*line 1"):
        flexjoint.load(path, **SPRING)


def test_flexjoint_prefix_without_namespace_hints_the_xmlns(tmp_path):
    path = tmp_path / "nons.urdf"
    path.write_text('<robot name="x"><link name="a"/><flexjoint:gravity value="0 0 -9.8"/></robot>')
    with pytest.raises(ValueError, match="xmlns:flexjoint"):
        flexjoint.load(path, **SPRING)


def test_not_a_urdf(tmp_path):
    path = tmp_path / "model.urdf"
    path.write_text('<mujoco model="x"/>')
    with pytest.raises(ValueError, match="root element is <mujoco>, expected <robot>"):
        flexjoint.load(path, **SPRING)


def test_unknown_robot_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown robot 'ur55'") as info:
        flexjoint.load("ur55", **SPRING)
    for name in ("two-link", "paper-printed", "two-link-closed-form", "ur5", "panda", "xarm7"):
        assert name in str(info.value)


def test_erd_robot_without_urdf():
    with pytest.raises(ValueError, match="cassie.*no URDF"):
        flexjoint.load("cassie", **SPRING)


def test_source_of_wrong_type():
    with pytest.raises(ValueError, match="source must be a URDF path or a robot name"):
        flexjoint.load(42)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# joints flexjoint cannot model
# ---------------------------------------------------------------------------------------------


def test_floating_base(tmp_path):
    path = write_urdf(tmp_path, joint("root", "floating", "base", "l1") + joint("j2", "revolute", "l1", "l2"))
    with pytest.raises(ValueError, match=r"floating base 'root'.*lock=\('root',\)"):
        flexjoint.load(path, **SPRING)


def test_continuous_joint_in_a_urdf_loads_as_revolute(tmp_path):
    """A continuous joint is a revolute joint without limits (tests/test_joints.py checks its
    dynamics); a joint of another kind is still refused with the lock that removes it."""
    path = write_urdf(tmp_path, joint("spin", "continuous", "base", "l1") + joint("j2", "revolute", "l1", "l2"))
    robot = flexjoint.load(path, **SPRING)
    assert robot.joint_kinds == ("continuous", "revolute") and robot.links.model.nq == 2


def test_planar_joint(tmp_path):
    path = write_urdf(tmp_path, joint("slide", "planar", "base", "l1"))
    with pytest.raises(ValueError, match=r"'slide' \(JointModelPlanar, nq=4, nv=3\)"):
        flexjoint.load(path, **SPRING)


def test_spherical_joint():
    """URDF has no spherical joint; a Pinocchio model with one is refused by PinocchioLinks."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    with pytest.raises(ValueError, match=r"'ball' \(JointModelSpherical, nq=4, nv=3\).*lock=\('ball',\)"):
        PinocchioLinks(model)


def test_a_mimic_joint_is_not_refused(tmp_path):
    """A mimic joint is locked with the joint it mimics (tests/test_joints.py), not refused."""
    path = write_urdf(tmp_path, joint("a", "revolute", "base", "l1") + joint("b", "revolute", "l1", "l2")
                      + joint("c", "revolute", "l2", "l3", '<mimic joint="b"/>'))
    with pytest.warns(flexjoint.errors.ModelWarning, match="locked b = 0, c = 0 \\(mimics 'b'\\)"):
        robot = flexjoint.load(path, **SPRING)
    assert robot.joint_names == ("a",)


def test_lock_unknown_joint():
    with pytest.raises(ValueError, match=r"lock names joints that 'ur5' does not have: \['wrist_9'\]"):
        flexjoint.load("ur5", lock=("wrist_9",), **SPRING)


def test_lock_given_as_a_string():
    with pytest.raises(ValueError, match=r"lock=\('joint2',\)"):
        flexjoint.load(lock="joint2")


def test_lock_on_a_closed_form_robot():
    with pytest.raises(ValueError, match="no joints to lock"):
        flexjoint.load("paper-printed", lock=("joint2",))


def test_lock_everything():
    with pytest.raises(ValueError, match="at least one joint must remain"):
        flexjoint.load(lock=("joint1", "joint2"))


# ---------------------------------------------------------------------------------------------
# spring–motor parameters
# ---------------------------------------------------------------------------------------------


def test_missing_spring_motor_data_names_them():
    with pytest.raises(MissingParameterError) as info:
        flexjoint.load("ur5")
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    for key in ("stiffness", "motor_inertia", "motor_damping"):
        assert key in msg
    assert info.value.missing["stiffness"][0] == "shoulder_pan_joint"


def test_partly_missing_spring_motor_data_names_only_the_missing():
    with pytest.raises(MissingParameterError) as info:
        flexjoint.load("ur5", stiffness=1000.0)
    assert set(info.value.missing) == {"motor_inertia", "motor_damping"}
    assert "stiffness (" not in str(info.value)


def test_urdf_extension_missing_a_joint(tmp_path):
    extra = '<flexjoint:transmission joint="j1" stiffness="10" motor_inertia="1" motor_damping="0"/>\n'
    path = write_urdf(tmp_path, joint("j1", "revolute", "base", "l1") + joint("j2", "revolute", "l1", "l2"), extra)
    with pytest.raises(MissingParameterError, match="joints j2") as info:
        flexjoint.load(path)
    assert info.value.missing == {k: ("j2",) for k in ("stiffness", "motor_inertia", "motor_damping")}
    robot = flexjoint.load(path, lock=("j2",))  # the data cover the joint that remains
    np.testing.assert_array_equal(robot.K, [10.0])


def test_urdf_extension_unknown_joint(tmp_path):
    extra = '<flexjoint:transmission joint="jX" stiffness="10"/>\n'
    path = write_urdf(tmp_path, joint("j1", "revolute", "base", "l1"), extra)
    with pytest.raises(ValueError, match=r"joints not in the URDF: \['jX'\]"):
        flexjoint.load(path, **SPRING)


def test_urdf_extension_not_a_number(tmp_path):
    extra = '<flexjoint:transmission joint="j1" stiffness="stiff"/>\n'
    path = write_urdf(tmp_path, joint("j1", "revolute", "base", "l1"), extra)
    with pytest.raises(ValueError, match='stiffness="stiff" is not a number'):
        flexjoint.load(path, **SPRING)


@pytest.mark.parametrize("value", [0.0, -100.0, [100.0, 0.0]])
def test_non_positive_stiffness(value):
    with pytest.raises(ValueError, match=r"stiffness \(K\) must be positive"):
        flexjoint.load(stiffness=value)


@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_motor_inertia(value):
    with pytest.raises(ValueError, match=r"motor_inertia \(J\) must be positive.*'joint1'"):
        flexjoint.load(motor_inertia=value)


def test_negative_motor_damping():
    with pytest.raises(ValueError, match=r"motor_damping \(B\) must be non-negative.*'joint2' = -0.1"):
        flexjoint.load(motor_damping=[0.9, -0.1])


def test_nan_or_inf_parameter():
    with pytest.raises(ValueError, match="stiffness.*NaN or inf"):
        flexjoint.load(stiffness=[100.0, np.nan])
    with pytest.raises(ValueError, match="motor_inertia.*NaN or inf"):
        flexjoint.load(motor_inertia=np.inf)


def test_wrong_parameter_length():
    with pytest.raises(ValueError, match=r"stiffness \(K\) must be a scalar or an array of length 2.*got shape \(3,\)"):
        flexjoint.load(stiffness=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"motor_damping \(B\).*length 6.*shoulder_pan_joint"):
        flexjoint.load("ur5", stiffness=1.0, motor_inertia=1.0, motor_damping=[1.0, 1.0])


def test_gravity_of_wrong_shape():
    with pytest.raises(ValueError, match="gravity must be"):
        flexjoint.load(gravity=[0.0, -9.8])
    with pytest.raises(ValueError, match="gravity for a closed-form robot"):
        flexjoint.load("paper-printed", gravity=[1.0, 0.0, -9.8])


# ---------------------------------------------------------------------------------------------
# states and inputs
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=["two-link", "two-link-closed-form"])
def robot(request):
    return flexjoint.load(request.param)


def test_wrong_state_length(robot):
    with pytest.raises(ValueError, match=r"x must have shape \(8,\); got shape \(4,\)"):
        robot.state_derivative(0.0, np.zeros(4), np.zeros(2))


def test_wrong_q_v_tau_lengths(robot):
    with pytest.raises(ValueError, match=r"q must have shape \(2,\); got shape \(3,\)"):
        robot.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match=r"v must have shape \(2,\)"):
        robot.coriolis_matrix(np.zeros(2), np.zeros(1))
    with pytest.raises(ValueError, match=r"tau must have shape \(2,\)"):
        robot.state_derivative(0.0, np.zeros(8), np.zeros(3))
    with pytest.raises(ValueError, match=r"tau_link must have shape \(2,\)"):
        robot.forward_dynamics(np.zeros(2), np.zeros(2), np.zeros((2, 1)))
    with pytest.raises(ValueError, match=r"d1 must have shape \(2,\)"):
        robot.state_derivative(0.0, np.zeros(8), np.zeros(2), d1=np.zeros(4))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_in_q(robot, bad):
    with pytest.raises(ValueError, match=r"q contains NaN or inf at index \[1\]"):
        robot.gravity(np.array([0.0, bad]))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_in_v(robot, bad):
    with pytest.raises(ValueError, match=r"v contains NaN or inf at index \[0\]"):
        robot.coriolis_matrix(np.zeros(2), np.array([bad, 0.0]))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_in_tau(robot, bad):
    with pytest.raises(ValueError, match=r"tau contains NaN or inf"):
        robot.state_derivative(0.0, np.zeros(8), np.array([bad, 0.0]))
    with pytest.raises(ValueError, match=r"tau_link contains NaN or inf"):
        robot.forward_dynamics(np.zeros(2), np.zeros(2), np.array([0.0, bad]))


def test_nan_in_state(robot):
    x = np.zeros(8)
    x[5] = np.nan
    with pytest.raises(ValueError, match=r"x contains NaN or inf at index \[5\]"):
        robot.state_derivative(0.0, x, np.zeros(2))


def test_bad_mass_scale(robot):
    with pytest.raises(ValueError, match=r"mass_scale must have shape \(2,\)"):
        robot.mass_matrix(np.zeros(2), mass_scale=np.ones(3))
    with pytest.raises(ValueError, match="mass_scale must be positive"):
        robot.gravity(np.zeros(2), mass_scale=[1.0, 0.0])


def test_true_plant_bad_parameters(two_link):
    with pytest.raises(ValueError, match=r"TruePlant stiffness must give shape \(2,\)"):
        TruePlant(two_link, stiffness=lambda t: np.ones(3))
    plant = TruePlant(two_link, motor_inertia=lambda t: 1.0 - t)
    with pytest.raises(ValueError, match="TruePlant motor_inertia must be finite and positive at t = 2.0"):
        plant.state_derivative(2.0, np.zeros(8), np.zeros(2))


# ---------------------------------------------------------------------------------------------
# the output layer: strict JSON, output-path checks, atomic files, result sets, signals
# ---------------------------------------------------------------------------------------------

import hashlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

from flexjoint import _io  # noqa: E402
from flexjoint.errors import OutputPathError  # noqa: E402

#: sysfs refuses new entries even for root: an existing folder nobody can write in.
UNWRITABLE = Path("/sys")


def _strict(text: str):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))


def test_sanitize_nonfinite_and_numpy():
    obj = {"a": np.array([1.0, np.nan, np.inf, -np.inf]), "b": np.float32(2.5), "c": np.int64(3),
           "d": (np.bool_(True), None, "s"), 4: Path("x/y"), "e": [[np.nan]]}
    out = _io.sanitize(obj)
    assert out == {"a": [1.0, None, None, None], "b": 2.5, "c": 3, "d": [True, None, "s"],
                   "4": "x/y", "e": [[None]]}
    assert type(out["b"]) is float and type(out["c"]) is int and type(out["d"][0]) is bool
    assert _strict(_io.to_json(obj)) == out


def test_write_json_is_strict(tmp_path):
    p = _io.write_json(tmp_path / "m.json", {"x": float("nan"), "y": [np.inf, 1]})
    assert _strict(p.read_text()) == {"x": None, "y": [None, 1]}
    with pytest.raises(TypeError):  # an object json cannot encode is refused, not stringified
        _io.to_json({"x": object()})


def test_one_machine_and_versions_source():
    from flexjoint import bench

    assert bench.machine_info is _io.machine and bench.write_json is _io.write_json
    m = _io.machine()
    assert m["cpu_count"] == os.cpu_count() and m["python"] == sys.version.split()[0]
    assert _io.versions()["numpy"] == np.__version__


def test_check_output_dir(tmp_path):
    f = tmp_path / "FILE"
    f.write_text("x")
    assert _io.check_output_dir(tmp_path / "new" / "deeper", "--out") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # nothing is created by a check
    with pytest.raises(OutputPathError, match=r"--out .*FILE: is a file, not a folder"):
        _io.check_output_dir(f, "--out")
    with pytest.raises(OutputPathError, match=r"--out .*FILE is a file, so sub cannot be created"):
        _io.check_output_dir(f / "sub", "--out")
    with pytest.raises(OutputPathError, match=r"--out /sys.*cannot write in /sys"):
        _io.check_output_dir(UNWRITABLE, "--out")
    with pytest.raises(OutputPathError, match=r"--out .*cannot write in /sys"):
        _io.check_output_dir(UNWRITABLE / "a" / "b", "--out")
    assert isinstance(OutputPathError("x"), OSError)


def test_check_output_file(tmp_path):
    assert _io.check_output_file(tmp_path / "a.json", "--json", suffixes=(".json",))
    with pytest.raises(OutputPathError, match=r"--json .*X\.png: expected a file name ending in \.json"):
        _io.check_output_file(tmp_path / "X.png", "--json", suffixes=(".json",))
    (tmp_path / "d.json").mkdir()
    with pytest.raises(OutputPathError, match=r"--json .*d\.json: is a folder"):
        _io.check_output_file(tmp_path / "d.json", "--json", suffixes=(".json",))
    with pytest.raises(OutputPathError, match="cannot write in /sys"):
        _io.check_output_file(UNWRITABLE / "b.json", "--json")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is a file, so"):
        _io.check_output_file(tmp_path / "f" / "b.json", "--json")


def test_check_distinct(tmp_path):
    _io.check_distinct({"--json": tmp_path / "a.json", "--plot": tmp_path / "a.png"})
    with pytest.raises(OutputPathError, match="--json and --plot both write"):
        _io.check_distinct({"--json": tmp_path / "a.json", "--plot": tmp_path / "." / "a.json"})


def _tree(folder: Path) -> dict[str, str]:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_result_set_new_folder_appears_whole(tmp_path):
    out = tmp_path / "x" / "run"
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "A")
        rs.write_bytes("sub/b.bin", b"B")
        rs.write_json("m.json", {"v": np.nan})
        np.save(rs.path("arr.npy"), np.arange(3))
        assert not out.exists()  # nothing visible before the end
    assert sorted(_tree(out)) == sorted([_io.MANIFEST, "a.txt", "sub/b.bin", "m.json", "arr.npy"])
    assert _strict((out / "m.json").read_text()) == {"v": None}
    assert _io.verify_result_set(out) == [] and rs.removed == []
    assert rs.written == [Path(os.path.abspath(out)) / n for n in ("a.txt", "sub/b.bin", "m.json", "arr.npy")]
    assert oct(out.stat().st_mode & 0o777) != oct(0o700)  # not the staging folder's private mode
    assert [p.name for p in tmp_path.rglob(_io.STAGING_PREFIX + "*")] == []


def test_result_set_replaces_removes_stale_keeps_user_files(tmp_path):
    out = tmp_path / "run"
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "old A")
        rs.write_text("old_only.png", "stale")
    (out / "mine.txt").write_text("user")
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "new A")
        rs.write_text("b.txt", "new B")
    assert (out / "a.txt").read_text() == "new A" and (out / "b.txt").read_text() == "new B"
    assert not (out / "old_only.png").exists() and rs.removed == [Path(os.path.abspath(out)) / "old_only.png"]
    assert (out / "mine.txt").read_text() == "user"
    assert _io.verify_result_set(out) == []
    (out / "b.txt").write_text("tampered")
    assert _io.verify_result_set(out) == ["b.txt: content differs from the manifest"]


def test_result_set_never_deletes_outside_or_changed_files(tmp_path):
    out = tmp_path / "run"
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "A")
        rs.write_text("fig.png", "old figure")
    (out / "fig.png").write_text("edited by the user")
    outside = tmp_path / "precious.txt"
    outside.write_text("keep")
    man = json.loads((out / _io.MANIFEST).read_text())
    digest = hashlib.sha256(b"keep").hexdigest()
    man["sets"]["results"]["files"].update({"../precious.txt": digest, str(outside): digest, "./a.txt": digest})
    (out / _io.MANIFEST).write_text(json.dumps(man))
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("b.txt", "B")
    assert outside.read_text() == "keep"
    assert (out / "fig.png").read_text() == "edited by the user"
    assert rs.kept == [Path(os.path.abspath(out)) / "fig.png"]
    assert rs.removed == [Path(os.path.abspath(out)) / "a.txt"]


def test_result_sets_of_different_kinds_share_a_folder(tmp_path):
    """A second command writing into the same folder keeps the first one's set; a file both
    write belongs to the later set; a rerun of the first removes only its own stale files."""
    out = tmp_path / "shared"
    with _io.ResultSet(out, argument="--out", kind="simulate") as rs:
        rs.write_text("result.npz", "sim")
        rs.write_text("metrics.json", "sim metrics")
    with _io.ResultSet(out, argument="--out", kind="reproduce") as rs:
        rs.write_text("report.md", "report")
        rs.write_text("metrics.json", "reproduce metrics")
    assert rs.removed == [] and (out / "result.npz").read_text() == "sim"
    sets = _io.read_manifest(out)["sets"]
    assert set(sets["simulate"]["files"]) == {"result.npz"}
    assert set(sets["reproduce"]["files"]) == {"report.md", "metrics.json"}
    assert _io.verify_result_set(out) == []
    with _io.ResultSet(out, argument="--out", kind="simulate") as rs:
        rs.write_text("other.npz", "sim 2")
    assert rs.removed == [Path(os.path.abspath(out)) / "result.npz"]
    assert (out / "report.md").exists() and _io.verify_result_set(out) == []
    assert _io.verify_result_set(out, kind="sweep") == [f"{out}: the manifest holds no 'sweep' set"]


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt(), _io.Terminated(signal.SIGTERM)])
def test_result_set_failure_leaves_the_folder_as_it_was(tmp_path, exc):
    out = tmp_path / "run"
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "A")
    before = _tree(out)
    with pytest.raises(type(exc)):
        with _io.ResultSet(out, argument="--out") as rs:
            rs.write_text("a.txt", "half")
            raise exc
    assert _tree(out) == before
    fresh = tmp_path / "never"
    with pytest.raises(type(exc)):
        with _io.ResultSet(fresh, argument="--out") as rs:
            rs.write_text("a.txt", "half")
            raise exc
    assert not fresh.exists()
    assert list(tmp_path.rglob(_io.STAGING_PREFIX + "*")) == []


@pytest.mark.parametrize("names, match", [
    (["a.txt", "a.txt"], "both named 'a.txt'"),
    (["a", "a/b"], "cannot both be files"),
    (["../escape.txt"], "relative path inside the folder"),
    (["/abs.txt"], "relative path inside the folder"),
    ([_io.MANIFEST], "manifest"),
])
def test_result_set_refuses_clashing_names(tmp_path, names, match):
    out = tmp_path / "run"
    with pytest.raises(OutputPathError, match=match):
        with _io.ResultSet(out, argument="--out") as rs:
            for name in names:
                rs.write_text(name, "x")
    assert not out.exists() and not (tmp_path / "escape.txt").exists()


def test_result_set_refuses_a_file_where_the_folder_goes(tmp_path):
    (tmp_path / "run").write_text("x")
    with pytest.raises(OutputPathError, match="--out .*is a file"):
        _io.ResultSet(tmp_path / "run", argument="--out")


def test_result_set_refusal_at_commit_replaces_nothing(tmp_path):
    """A folder in the way of the second file is found before the first file is replaced."""
    out = tmp_path / "run"
    with _io.ResultSet(out, argument="--out") as rs:
        rs.write_text("a.txt", "old A")
        rs.write_text("b.txt", "old B")
    (out / "b.txt").unlink()
    (out / "b.txt").mkdir()
    before = _tree(out)
    with pytest.raises(OutputPathError, match="b.txt is in the way of b.txt"):
        with _io.ResultSet(out, argument="--out") as rs:
            rs.write_text("a.txt", "new A")
            rs.write_text("b.txt", "new B")
    assert _tree(out) == before and (out / "a.txt").read_text() == "old A"
    assert list(out.glob(_io.STAGING_PREFIX + "*")) == []


def test_result_set_unwritten_path_is_an_error(tmp_path):
    with pytest.raises(OutputPathError, match="never written"):
        with _io.ResultSet(tmp_path / "run", argument="--out") as rs:
            rs.path("promised.npz")
    assert not (tmp_path / "run").exists()


def test_signals_as_exceptions_raises_terminated_and_restores():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(_io.Terminated) as info:
        with _io.signals_as_exceptions():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # the handler runs at the next bytecode boundary
                pass
    assert info.value.signum == signal.SIGTERM and isinstance(info.value, KeyboardInterrupt)
    assert signal.getsignal(signal.SIGTERM) == before


def test_interrupts_deferred_raises_when_the_block_ends():
    """A SIGTERM inside the block runs no handler code there; the outermost block's end raises it
    (what keeps multiprocessing's start of a child whole)."""
    with _io.signals_as_exceptions():
        count = _io.interrupt_count()
        reached = []
        with pytest.raises(_io.Terminated) as info:
            with _io.interrupts_deferred():
                with _io.interrupts_deferred():
                    os.kill(os.getpid(), signal.SIGTERM)
                    for _ in range(1000):  # the handler runs at the next bytecode boundary
                        pass
                    reached.append("inner")
                reached.append("outer")  # the inner block's end does not raise either
        assert reached == ["inner", "outer"] and info.value.signum == signal.SIGTERM
        assert _io.interrupt_count() == count + 1
        with _io.interrupts_deferred():  # nothing pending: a plain block
            reached.append("again")
    assert reached[-1] == "again"


_WRITER = """
import signal, sys, time
# A job started in the background by a non-interactive shell inherits SIGINT ignored (as a CI
# runner may start this suite); an interactive program has Python's default handler. Restore it,
# so the test sees what a user's Ctrl-C does.
signal.signal(signal.SIGINT, signal.default_int_handler)
from flexjoint import _io
with _io.atomic_open(sys.argv[1]) as fh:
    fh.write(b"partial")
    print("ready", flush=True)
    time.sleep(60)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_atomic_open_leaves_no_tmp_on_a_signal(tmp_path, sig):
    """A real process killed while it writes: the old file survives, no hidden .tmp is left."""
    import flexjoint

    target = tmp_path / "out.json"
    target.write_text("old")
    src = str(Path(flexjoint.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert len(list(tmp_path.glob(".out.json*.tmp"))) == 1  # the write is in progress
        proc.send_signal(sig)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
