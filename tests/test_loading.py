"""Loading robots: names, the built-ins, the spring–motor extension, and the URDFs that are rejected.

Every impossible-URDF case is a small hand-written file that differs from a valid one-joint arm
(``_ONE_JOINT``) in one place; each must raise :class:`flexjoint.errors.InvalidModel` naming the
file and the link or joint, where urdfdom alone would print an ``Error:`` line and go on, or
Pinocchio would build a model whose M(q) is singular or negative.
"""

from __future__ import annotations

import numpy as np
import pytest

import flexjoint
from flexjoint.errors import InvalidArgument, InvalidModel
from flexjoint.loading import BUILTIN_ROBOTS, TWO_LINK_URDF, available_robots, load_links


# ---------------------------------------------------------------------------------------------
# load()
# ---------------------------------------------------------------------------------------------


def test_default_is_the_table1_two_link(two_link):
    """load(), load("two-link") and load("models/two_link_fj.urdf") are the same whole robot."""
    for robot in (two_link, flexjoint.load("two-link"), flexjoint.load("models/two_link_fj.urdf")):
        assert robot.name == "two-link"
        assert robot.n == 2 and robot.joint_names == ("joint1", "joint2")
        assert robot.links.kind == "pinocchio"
        np.testing.assert_array_equal(robot.K, [100.0, 100.0])
        np.testing.assert_array_equal(robot.J, [1.0, 1.0])
        np.testing.assert_array_equal(robot.B, [0.9, 0.9])
        np.testing.assert_array_equal(robot.links.body_masses, [2.0, 3.0])
        np.testing.assert_array_equal(robot.links.model.gravity.linear, [0.0, 0.0, -9.8])
    assert two_link.links.urdf_path == TWO_LINK_URDF


def test_closed_form_builtins(printed, two_link_cf):
    assert printed.name == "paper-printed" and printed.links.kind == "paper-printed"
    assert two_link_cf.name == "two-link-closed-form" and two_link_cf.links.kind == "two-link-physical"
    for robot in (printed, two_link_cf):
        assert dict(robot.links.params) == {"m1": 2.0, "m2": 3.0, "l1": 1.0, "l2": 1.0, "g": 9.8}
        np.testing.assert_array_equal(robot.K, [100.0, 100.0])
        np.testing.assert_array_equal(robot.J, [1.0, 1.0])
        np.testing.assert_array_equal(robot.B, [0.9, 0.9])


def test_scalars_broadcast_arrays_per_joint_and_calls_override_the_file():
    robot = flexjoint.load(stiffness=[200.0, 300.0], motor_damping=0.0)
    np.testing.assert_array_equal(robot.K, [200.0, 300.0])
    np.testing.assert_array_equal(robot.J, [1.0, 1.0])  # from the URDF
    np.testing.assert_array_equal(robot.B, [0.0, 0.0])  # B = 0 is allowed
    ur5 = flexjoint.load("ur5", stiffness=1000, motor_inertia=np.arange(1.0, 7.0), motor_damping=1)
    np.testing.assert_array_equal(ur5.K, np.full(6, 1000.0))
    np.testing.assert_array_equal(ur5.J, np.arange(1.0, 7.0))
    assert ur5.name == "ur5"


def test_parameters_are_read_only(two_link):
    for arr in (two_link.K, two_link.J, two_link.B, two_link.links.body_masses):
        with pytest.raises(ValueError):
            arr[0] = 1.0


def test_gravity_argument(two_link_cf):
    assert flexjoint.load(gravity=9.81).links.model.gravity.linear[2] == -9.81
    np.testing.assert_array_equal(flexjoint.load(gravity=[0.0, 1.0, -2.0]).links.model.gravity.linear, [0, 1, -2])
    zero_g = flexjoint.load("two-link-closed-form", gravity=0.0)
    np.testing.assert_array_equal(zero_g.gravity(np.array([0.3, 0.2])), [0.0, 0.0])
    # erd robots: Pinocchio's default unless given
    np.testing.assert_array_equal(load_links("ur5").model.gravity.linear, [0.0, 0.0, -9.81])
    assert load_links("ur5", gravity=9.8).model.gravity.linear[2] == -9.8


def test_lock_applies_spring_motor_data_to_the_remaining_joints():
    """Locking joint2 of the two-link leaves a one-link arm whose data come from the URDF's joint1."""
    one = flexjoint.load(lock=("joint2",))
    assert one.n == 1 and one.joint_names == ("joint1",)
    np.testing.assert_array_equal(one.K, [100.0])
    # joint 2 locked at 0: a 2 m rod with 2 kg at 1 m and 3 kg at 2 m
    np.testing.assert_allclose(one.mass_matrix(np.zeros(1)), [[2.0 + 3.0 * 4.0]], atol=1e-12)
    np.testing.assert_allclose(one.gravity(np.zeros(1)), [9.8 * (2.0 + 3.0 * 2.0)], atol=1e-12)
    # a lock position other than neutral: joint 2 folded up by π/2
    bent = flexjoint.load(lock={"joint2": np.pi / 2})
    np.testing.assert_allclose(bent.gravity(np.zeros(1)), [9.8 * (2.0 + 3.0)], atol=1e-12)


def test_available_robots_lists_builtins_and_erd():
    names = available_robots()
    assert names[: len(BUILTIN_ROBOTS)] == list(BUILTIN_ROBOTS)
    for name in ("ur5", "ur10", "panda", "z1", "xarm7", "kinova"):
        assert name in names
    assert "cassie" not in names  # SDF only


def test_ur3_is_the_ur3():
    """example-robot-data 5.0.0 maps "ur3" to the UR5 loader; flexjoint loads the UR3 URDF."""
    links3 = load_links("ur3")
    links5 = load_links("ur5")
    assert links3.urdf_path.name == "ur3_robot.urdf"
    assert links3.body_masses.sum() < links5.body_masses.sum()


# ---------------------------------------------------------------------------------------------
# impossible URDFs
# ---------------------------------------------------------------------------------------------

_ONE_JOINT = """<?xml version="1.0"?>
<robot name="probe" xmlns:flexjoint="urn:flexjoint:urdf:1">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
  </link>
  {extra}
  <flexjoint:transmission joint="joint1" stiffness="100" motor_inertia="1" motor_damping="0.9"/>
</robot>
"""

_SECOND_LINK = (
    '<link name="link2"><inertial><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
)
#: A point mass (zero rotational inertia) at its joint's origin: a joint about any axis through
#: that point moves no inertia at all.
_POINT_LINK2 = (
    '<link name="link2"><inertial><mass value="1"/>'
    '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
)


def _joint(name: str, parent: str, child: str, axis: str = "0 0 1") -> str:
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>')


def _urdf(tmp_path, **changes: str):
    fields = dict(axis="0 0 1", mass="1", ixx="0.1", iyy="0.1", izz="0.1", extra="")
    fields.update(changes)
    path = tmp_path / "probe.urdf"
    path.write_text(_ONE_JOINT.format(**fields))
    return path


def test_the_probe_urdf_itself_loads(tmp_path):
    """The valid base case: so each rejection below is caused by its one change."""
    robot = flexjoint.load(_urdf(tmp_path))
    # M = I_zz + m r² about the z axis through the joint: 0.1 + 1 · 0.5² (exact in binary)
    np.testing.assert_allclose(robot.mass_matrix(np.zeros(1)), [[0.35]], rtol=1e-15)


#: (case, URDF change, words the message must hold: the link or joint, and what to fix)
IMPOSSIBLE = [
    ("negative mass", dict(mass="-1"), ("link1", "negative mass")),
    ("mass nan", dict(mass="nan"), ("link1", "mass value=\"nan\"", "finite number")),
    ("mass text", dict(mass="heavy"), ("link1", "mass value=\"heavy\"", "finite number")),
    ("inertia entry text", dict(iyy="0.1kg"), ("link1", "inertia iyy", "finite number")),
    ("zero mass moving", dict(mass="0", ixx="0", iyy="0", izz="0"), ("joint1", "moves no mass")),
    ("inertia not positive semi-definite", dict(ixx="-0.1"), ("link1", "is not positive semi-definite")),
    ("zero axis", dict(axis="0 0 0"), ("joint1", "zero-length axis")),
    ("non-finite axis", dict(axis="0 inf 1"), ("joint1", "axis xyz", "finite numbers")),
    ("short axis", dict(axis="0 1"), ("joint1", "axis xyz", "3 finite numbers")),
    ("kinematic loop", dict(extra=_SECOND_LINK + _joint("joint2", "link1", "link2")
                            + _joint("joint3", "base_link", "link2")),
     ("link2", "child of two joints", "joint2", "joint3", "loop")),
    ("unknown child link", dict(extra=_joint("joint2", "link1", "link9")), ("joint2", "link9")),
    ("singular M", dict(extra=_POINT_LINK2 + _joint("joint2", "link1", "link2", axis="1 0 0")),
     ("mass matrix", "singular", "joint 'joint2' moves no inertia", "no inertia of its own", "lock=('joint2',)")),
]


@pytest.mark.parametrize("case, change, words", IMPOSSIBLE, ids=[c[0] for c in IMPOSSIBLE])
def test_impossible_urdfs_are_rejected_naming_the_place(tmp_path, case, change, words):
    path = _urdf(tmp_path, **change)
    with pytest.raises(InvalidModel) as info:
        flexjoint.load(path)
    message = str(info.value)
    assert str(path) in message or "probe.urdf" in message
    for word in words:
        assert word in message, (case, word, message)
    with pytest.raises(InvalidModel):  # the link side alone (what `flexjoint info` reads) too
        load_links(path)


def test_urdfdom_errors_are_fatal_and_quoted(tmp_path):
    """A value only urdfdom reads (a joint's damping): its ``Error:`` lines, printed on the C-level
    stderr, become the message instead of Pinocchio's bare "does not contain a valid URDF model"."""
    path = _urdf(tmp_path)
    path.write_text(path.read_text().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1"/><dynamics damping="abc"/>'))
    with pytest.raises(InvalidModel, match=r"damping value \(abc\) is not a valid float.*joint1"):
        flexjoint.load(path)


def test_singular_mass_matrix_case_is_singular_by_hand(tmp_path):
    """The "singular M" case is singular in Pinocchio's own M, not only by flexjoint's test: joint
    2 turns a point mass about an axis through it, so its row and column of M are exactly 0."""
    import pinocchio as pin

    path = _urdf(tmp_path, extra=_POINT_LINK2 + _joint("joint2", "link1", "link2", axis="1 0 0"))
    model = pin.buildModelFromUrdf(str(path))
    M = pin.crba(model, model.createData(), pin.neutral(model))
    M = np.triu(M) + np.triu(M, 1).T
    assert M[1, 1] == 0.0 and M[0, 1] == 0.0  # a zero lever arm and zero inertia: exact zeros
    assert np.linalg.eigvalsh(M)[1] > 0.3  # joint 1 alone is fine (0.1 + 0.5² = 0.35, plus link 2)


def test_lock_positions_must_be_finite():
    with pytest.raises(InvalidArgument, match="lock"):
        flexjoint.load("ur5", stiffness=1000, motor_inertia=0.5, motor_damping=1.0,
                       lock={"wrist_3_joint": float("nan")})


def test_example_robot_data_arms_pass_the_checks():
    """The arms the benchmark measures, and the zero-inertia point masses of the built-in two-link,
    are physical: the checks reject none of them."""
    for name in ("two-link", "ur5", "ur10", "z1", "xarm7", "so100"):
        assert load_links(name).n >= 2
    assert load_links("panda", lock=("panda_finger_joint1", "panda_finger_joint2")).n == 7


# ---------------------------------------------------------------------------------------------
# a singular M, joints that move no mass, no movable joint
# ---------------------------------------------------------------------------------------------


def test_singular_mass_matrix_names_the_joint_and_the_lock_that_fixes_it(tmp_path):
    """A wrist turning a point mass about an axis through it: M is singular everywhere; the message
    names that joint (and no other), says it carries no inertia of its own, and its suggested lock
    loads the arm."""
    from arm_urdfs import point_mass_wrist

    path = point_mass_wrist(tmp_path)
    with pytest.raises(InvalidModel) as info:
        load_links(path)
    msg = str(info.value)
    for word in ("singular at the neutral configuration", "joint 'wrist' moves no inertia there",
                 "carries no inertia of its own", "lock=('wrist',) makes M regular"):
        assert word in msg, (word, msg)
    assert "'j1'" not in msg and "'j2'" not in msg
    assert load_links(path, lock=("wrist",)).n == 2


def test_singular_mass_matrix_message_for_the_command_line(tmp_path, capsys):
    from arm_urdfs import point_mass_wrist

    from flexjoint.cli import main as cli_main

    assert cli_main(["info", str(point_mass_wrist(tmp_path))]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lock wrist makes M regular" in err[0] and "lock=(" not in err[0]


def test_joints_that_move_no_mass_are_locked_without_changing_the_dynamics(rng):
    """bravo7_gripper's fingers have no <inertial>: their rows and columns of M are zero, so
    locking them leaves M, G of the six arm joints exactly as in the full model."""
    import pinocchio as pin

    from flexjoint.errors import ModelWarning
    from flexjoint.joints import revolute_for_continuous

    with pytest.warns(ModelWarning, match="locked bravo_finger1_joint, bravo_finger2_joint: they move no mass"):
        links = load_links("bravo7_gripper")
    assert links.n == 6 and dict(links.auto_locked) == {"bravo_finger1_joint": "moves no mass",
                                                         "bravo_finger2_joint": "moves no mass"}
    full = revolute_for_continuous(pin.buildModelFromUrdf(str(links.urdf_path)))
    keep = [full.getJointId(name) - 1 for name in links.joint_names]
    drop = [full.getJointId(name) - 1 for name in links.auto_locked]
    for _ in range(5):
        q = np.zeros(full.nq)
        q[keep] = rng.uniform(-1, 1, 6)
        M = pin.crba(full, full.createData(), q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.all(M[drop] == 0.0)
        np.testing.assert_allclose(links.mass_matrix(q[keep]), M[np.ix_(keep, keep)], rtol=1e-14, atol=1e-16)
        G = pin.computeGeneralizedGravity(full, full.createData(), q)
        np.testing.assert_allclose(links.gravity(q[keep]), G[keep], rtol=1e-14, atol=1e-14)


def test_no_movable_joints_is_a_clear_refusal():
    with pytest.raises(InvalidModel, match="URDF 'hector' has no movable joints .*revolute, continuous or prismatic"):
        load_links("hector")


#: The names of `flexjoint info --list` that stay refused, and why (the words of the message).
REFUSED = {
    "hector": "no movable joints",
    "iris": "no movable joints",
    "icub": "lock=('neck_yaw',) makes M regular",  # a point-mass head on the neck's yaw axis
}


def test_every_listed_robot_loads_with_only_spring_data():
    """The floor of "any arm as it comes": every name offered loads with K, J, B alone (continuous
    joints, mimic grippers, CAD-rounded inertias, massless fingers and all), except those of
    :data:`REFUSED`, each with its reason."""
    import warnings

    from flexjoint.errors import ModelWarning

    refused = {}
    for name in available_robots():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelWarning)
            try:
                robot = flexjoint.load(name, stiffness=1000, motor_inertia=0.5, motor_damping=1)
            except (ValueError, FileNotFoundError) as exc:
                refused[name] = str(exc)
                continue
        model = getattr(robot.links, "model", None)  # the closed forms have none
        assert robot.n >= 1 and (model is None or model.nq == robot.n)
    assert sorted(refused) == sorted(REFUSED), refused
    for name, words in REFUSED.items():
        assert words in refused[name], (name, refused[name])
