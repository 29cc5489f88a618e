"""MuJoCo as a second engine: the MJCF of a flexible-joint arm (flexjoint.mujoco.to_mjcf), the state
mapping, the MuJoCo plant against an independent NumPy RK4 of ``robot.state_derivative``, the
scenario's held values, and ``flexjoint export``."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import flexjoint  # noqa: E402
from flexjoint import chains, scenarios  # noqa: E402
from flexjoint.cli import main as cli_main  # noqa: E402
from flexjoint.errors import InvalidArgument, InvalidArgumentType, InvalidModel  # noqa: E402
from flexjoint.mujoco import MuJoCoPlant, StateMap, mjcf, mjcf_names, to_mjcf, write_mjcf  # noqa: E402
from flexjoint.plant import Plant  # noqa: E402
from urdf_fixtures import TREE_3DOF_URDF, spatial_3dof_urdf  # noqa: E402

DT = 1e-4
SPRING = {"stiffness": 500.0, "motor_inertia": 0.3, "motor_damping": 0.5}


@pytest.fixture(scope="module")
def spatial3(tmp_path_factory):
    """Revolute about z, revolute about an unaligned axis, prismatic along an unaligned axis;
    rotated joint origins, off-centre CoMs, full inertias (tests/urdf_fixtures.py)."""
    return flexjoint.load(spatial_3dof_urdf(tmp_path_factory.mktemp("urdf")), **SPRING)


@pytest.fixture(scope="module")
def tree3(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "tree_3dof.urdf"
    path.write_text(TREE_3DOF_URDF)
    return flexjoint.load(path, **SPRING)


#: A tree of two branches from the base: a carriage on a prismatic joint (a body MuJoCo treats
#: as "simple": its M entry is the constant dof_M0) and an arm on a revolute joint.
SLIDER_URDF = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0.3 0 0" rpy="0 0 0"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="100" velocity="1"/>
  </joint>
  <joint name="swing" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="1"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "slider.urdf"
    path.write_text(SLIDER_URDF)
    return flexjoint.load(path, stiffness=100.0, motor_inertia=0.5, motor_damping=0.2)


def _compiled(robot, **kw):
    return mujoco.MjModel.from_xml_string(to_mjcf(robot, **kw))


def _full_m(model, data) -> np.ndarray:
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


# ---------------------------------------------------------------------------------------------
# the MJCF
# ---------------------------------------------------------------------------------------------


def test_minval_is_mujocos():
    assert mjcf.MINVAL == mujoco.mjMINVAL


@pytest.mark.parametrize("name", ["two_link", "spatial3", "tree3"])
def test_mjcf_elements(name, request):
    """Rotors, springs, motors, damping, limits and options as the layout says."""
    robot = request.getfixturevalue(name)
    m = _compiled(robot, dt=2e-4, substeps=4)
    names = mjcf_names(robot)
    smap = StateMap.from_model(m, names)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 2e-4 / 4
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    np.testing.assert_array_equal(m.opt.gravity, robot.links.model.gravity.linear)
    assert not m.jnt_limited.any() and not m.tendon_limited.any()
    np.testing.assert_array_equal(m.dof_damping[smap.rotor_dof], robot.B)
    assert not m.dof_damping[smap.link_dof].any() and not m.dof_armature.any()
    assert not m.dof_frictionloss.any() and not m.jnt_stiffness.any()
    np.testing.assert_array_equal(m.dof_M0[smap.rotor_dof], robot.J)  # J about / along the rotor axis
    np.testing.assert_array_equal(m.tendon_stiffness, robot.K)
    assert not m.tendon_lengthspring.any() and not m.tendon_damping.any()
    assert m.nu == robot.n and not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    rotor_joint_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in names.rotor_joints]
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], rotor_joint_ids)
    link_joint_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in names.link_joints]
    # a prismatic joint's rotor slides (the link joints' types are checked by M(q) below)
    np.testing.assert_array_equal(m.jnt_type[rotor_joint_ids], m.jnt_type[link_joint_ids])


@pytest.mark.parametrize("name", ["two_link", "ur5", "spatial3", "tree3"])
def test_link_side_equals_pinocchio(name, request, rng):
    """MuJoCo's M(q) and bias forces of the link bodies equal Pinocchio's CRBA and RNEA at random
    states (an independent check of placements, axes and inertias), and the rotor block is J."""
    robot = request.getfixturevalue(name)
    m = _compiled(robot)
    d = mujoco.MjData(m)
    smap = StateMap.from_model(m, mjcf_names(robot))
    L = np.ix_(smap.link_dof, smap.link_dof)
    for _ in range(3):
        x = rng.uniform(-1.0, 1.0, 4 * robot.n)
        d.qpos[:], d.qvel[:] = smap.to_mujoco(x)
        mujoco.mj_forward(m, d)
        q, v = x[:robot.n], x[robot.n:2 * robot.n]
        M_pin = robot.mass_matrix(q)
        M_mj = _full_m(m, d)
        # rounding of the placements' quaternions and the principal axes: ~eps relative to ‖M‖,
        # plus MuJoCo's floor of 1e-15 kg·m² on each principal moment (point masses)
        tol = 64 * np.finfo(float).eps * np.abs(M_pin).max() + 3 * robot.n * mjcf.MINVAL
        np.testing.assert_allclose(M_mj[L], M_pin, rtol=0, atol=tol)
        np.testing.assert_allclose(np.diag(M_mj)[smap.rotor_dof], robot.J, rtol=0, atol=tol)
        bias = robot.inverse_dynamics(q, v, np.zeros(robot.n))
        scale = np.abs(bias).max() + np.abs(robot.gravity(q)).max()
        np.testing.assert_allclose(d.qfrc_bias[smap.link_dof], bias, rtol=0, atol=64 * np.finfo(float).eps * scale)


def test_spring_and_damping_forces(ur5, rng):
    """The tendon puts +K(θ − q) on the link and −K(θ − q) on the rotor; the rotor's damping −Bθ̇."""
    m = _compiled(ur5)
    d = mujoco.MjData(m)
    smap = StateMap.from_model(m, mjcf_names(ur5))
    n = ur5.n
    x = rng.uniform(-1.0, 1.0, 4 * n)
    d.qpos[:], d.qvel[:] = smap.to_mujoco(x)
    mujoco.mj_forward(m, d)
    spring = ur5.K * (x[2 * n:3 * n] - x[:n])
    tol = 8 * np.finfo(float).eps * np.abs(spring).max()
    np.testing.assert_allclose(d.qfrc_passive[smap.link_dof], spring, rtol=0, atol=tol)
    np.testing.assert_allclose(d.qfrc_passive[smap.rotor_dof], -spring - ur5.B * x[3 * n:], rtol=0, atol=tol)


def test_visual_geoms_do_not_change_the_dynamics(two_link, rng):
    with_geoms, bare = _compiled(two_link, visual=True), _compiled(two_link, visual=False)
    assert with_geoms.ngeom > 0 and bare.ngeom == 0
    assert not with_geoms.geom_contype.any() and not with_geoms.geom_conaffinity.any()
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_M0"):
        np.testing.assert_array_equal(getattr(with_geoms, field), getattr(bare, field))
    runs = []
    for m in (with_geoms, bare):
        d = mujoco.MjData(m)
        d.qpos[:] = [0.3, -0.2, 0.5, 0.1]
        d.ctrl[:] = [20.0, -5.0]
        for _ in range(200):
            mujoco.mj_step(m, d)
        runs.append(d.qpos.copy())
    np.testing.assert_array_equal(*runs)


def test_mjcf_refuses_what_has_no_bodies(printed, two_link_cf):
    with pytest.raises(InvalidArgument, match="paper-printed.*not the dynamics of any rigid bodies.*two-link"):
        to_mjcf(printed)
    with pytest.raises(InvalidArgument, match="closed-form.*'two-link'"):
        to_mjcf(two_link_cf)
    with pytest.raises(InvalidArgumentType, match="robot: expected a flexjoint.FlexibleJointRobot"):
        to_mjcf("two-link")
    with pytest.raises(InvalidArgument, match="substeps"):
        to_mjcf(flexjoint.load(), substeps=0)
    with pytest.raises(InvalidArgument, match="dt"):
        to_mjcf(flexjoint.load(), dt=float("nan"))


def test_write_mjcf(tmp_path, two_link):
    path = write_mjcf(two_link, tmp_path / "arm.xml", dt=1e-3)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.opt.timestep == 1e-3 and m.nq == 4


# ---------------------------------------------------------------------------------------------
# the state mapping
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["two_link", "tree3", "panda"])
def test_state_map_round_trip_and_by_name(name, request, rng):
    robot = request.getfixturevalue(name)
    m = _compiled(robot)
    names = mjcf_names(robot)
    smap = StateMap.from_model(m, names)
    x = rng.normal(size=4 * robot.n)
    qpos, qvel = smap.to_mujoco(x)
    np.testing.assert_array_equal(smap.from_mujoco(qpos, qvel), x)
    n = robot.n
    for j, (link, rotor) in enumerate(zip(names.link_joints, names.rotor_joints)):
        lid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, link)
        rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, rotor)
        assert qpos[m.jnt_qposadr[lid]] == x[j] and qvel[m.jnt_dofadr[lid]] == x[n + j]
        assert qpos[m.jnt_qposadr[rid]] == x[2 * n + j] and qvel[m.jnt_dofadr[rid]] == x[3 * n + j]
    with pytest.raises(InvalidArgument, match=r"x: .*shape \(%d,\)" % (4 * n)):
        smap.to_mujoco(x[:-1])
    with pytest.raises(InvalidArgument, match="qpos"):
        smap.from_mujoco(qpos[:-1], qvel)


# ---------------------------------------------------------------------------------------------
# the plant against an independent RK4 of flexjoint's eq. (1)
# ---------------------------------------------------------------------------------------------


def _held_torques(robot, q0, t):
    """A torque held per period that varies in time: the static torque at q0 plus sinusoids of
    20 % of each joint's gravity load (5 % of the largest where a joint carries none)."""
    G = robot.gravity(q0)
    amp = 0.2 * np.maximum(np.abs(G), 0.05 * np.abs(G).max() + 1e-3)
    return G + amp * np.sin(np.outer(t, 2.0 + np.arange(robot.n)))


def _rest_state(robot, q0):
    """At rest at q0 with the springs holding gravity (the static flatness map θ = q + K⁻¹G)."""
    n = robot.n
    return np.concatenate([q0, np.zeros(n), q0 + robot.gravity(q0) / robot.K, np.zeros(n)])


def _rk4(f, x0, t0, taus, dt, substeps=1):
    """The oracle: classical RK4 of ẋ = f(t, x, τ, t_s) in NumPy, τ held per period, stage times
    t_s + (0, h/2, h/2, h); returns the link positions after each period (with the start)."""
    h, n = dt / substeps, len(x0) // 4
    x, out = np.array(x0, dtype=float), [np.array(x0[:n], dtype=float)]
    for k, tau in enumerate(taus):
        for s in range(substeps):
            ts = t0 + (dt / (2 * substeps)) * (2.0 * (k * substeps + s))  # the plant's step times
            k1 = f(ts, x, tau, ts)
            k2 = f(ts + h / 2, x + h / 2 * k1, tau, ts)
            k3 = f(ts + h / 2, x + h / 2 * k2, tau, ts)
            k4 = f(ts + h, x + h * k3, tau, ts)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x[:n].copy())
    return np.array(out), x


def _mujoco_run(plant, x0, t0, taus):
    plant.reset(x0, t0)
    return np.array([x0[:plant.n]] + [plant.step(tau) for tau in taus]), plant.state


#: The floor's arms over 2 s; the unaligned-axes fixture and the simple-body tree over 0.5 s.
#: ur5 and panda (≈ 2.5 s each) in the slow suite; the default one keeps a revolute, a prismatic
#: and a spatial chain.
ARMS = [("two_link", 2.0), pytest.param("ur5", 2.0, marks=pytest.mark.slow),
        pytest.param("panda", 2.0, marks=pytest.mark.slow), ("prismatic_chain", 2.0), ("spatial3", 0.5),
        ("slider", 0.5)]


@pytest.fixture(scope="module")
def prismatic_chain():
    """A generated 4-joint spatial chain whose joints 2 and 4 are prismatic (flexjoint.chains)."""
    return chains.load_chain(4, "spatial", prismatic_every=2, seed=3)


@pytest.mark.parametrize("name, duration", ARMS,
                         ids=["two_link", "ur5", "panda", "prismatic_chain", "spatial3", "slider"])
def test_open_loop_equals_flexjoints_plant(name, duration, request):
    """2 s at dt = 1e-4 (RK4) under a held, time-varying torque with gravity: MuJoCo and the
    NumPy RK4 of robot.state_derivative agree to ≤ 1e-10 rad (measured 1e-15 … 4e-14 rad: the
    same scheme on the same equations, differing only in rounding, grown by the dynamics)."""
    robot = request.getfixturevalue(name)
    q0 = scenarios.nominal_configuration(robot)
    x0 = _rest_state(robot, q0)
    taus = _held_torques(robot, q0, DT * np.arange(round(duration / DT)))
    q_mj, x_mj = _mujoco_run(MuJoCoPlant(robot, dt=DT), x0, 0.0, taus)
    q_fj, x_fj = _rk4(lambda t, x, tau, ts: robot.state_derivative(t, x, tau), x0, 0.0, taus, DT)
    # the arm moves (≥ 0.027 rad or m on every arm, spatial3's 0.5 s the least), eight orders above
    # the tolerance: the comparison is not of a resting arm
    assert np.abs(q_fj - q0).max() > 1e-2
    assert np.abs(q_mj - q_fj).max() <= 1e-10
    assert np.abs(x_mj - x_fj).max() <= 1e-8 * max(1.0, np.abs(x_fj).max())  # θ, velocities too


def test_plant_substeps_equal_the_oracles(spatial3):
    q0 = scenarios.nominal_configuration(spatial3)
    x0 = _rest_state(spatial3, q0)
    taus = _held_torques(spatial3, q0, 1e-3 * np.arange(200))
    q_mj, _ = _mujoco_run(MuJoCoPlant(spatial3, dt=1e-3, substeps=4), x0, 0.0, taus)
    q_fj, _ = _rk4(lambda t, x, tau, ts: spatial3.state_derivative(t, x, tau), x0, 0.0, taus, 1e-3, 4)
    assert np.abs(q_mj - q_fj).max() <= 1e-12


# ---------------------------------------------------------------------------------------------
# the scenario: d1, d2, K(t), J(t), mass scales held per MuJoCo step
# ---------------------------------------------------------------------------------------------


def _scenario_rhs(robot, sc, mode, t0, steps, h):
    """ẋ of eq. (1) under the scenario, written out here (ABA for the link side, the motor side by
    hand): ``"stage"`` evaluates every signal at the RK4 stage time (as flexjoint's RK4 does),
    ``"held"`` at the step's start t_s, ``"delayed"`` at the stage time − h/2. The signals are
    sampled once on the half-step grid t0 + i h/2 (vectorized) and looked up by index."""
    i = np.arange(2 * steps + 1) - (1 if mode == "delayed" else 0)
    S = sc.sample(t0 + (h / 2) * i, robot, reference=False, d1_order=0)
    n = robot.n

    def f(t, x, tau, ts):
        g = round((ts - t0) / (h / 2)) + (0 if mode == "held" else round((t - ts) / (h / 2)))
        q, v, th, w = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
        spring = S.stiffness[g] * (th - q)
        qdd = robot.forward_dynamics(q, v, spring + S.d1_jets[0, g], mass_scale=S.mass_scale[g])
        wd = (tau + S.d2[g] - robot.B * w - spring) / S.motor_inertia[g]
        return np.concatenate([v, qdd, w, wd])
    return f


def _scenario_runs(robot, sc, t0, duration, modes, substeps=1):
    """max |q_MuJoCo − q_oracle| [rad] over the run, per oracle mode."""
    q0 = np.zeros(robot.n)
    x0 = _rest_state(robot, q0)
    steps = round(duration / DT)
    taus = _held_torques(robot, q0, t0 + DT * np.arange(steps))
    q_mj, _ = _mujoco_run(MuJoCoPlant(robot, sc, substeps=substeps), x0, t0, taus)
    h = DT / substeps
    return {mode: np.abs(q_mj - _rk4(_scenario_rhs(robot, sc, mode, t0, steps * substeps, h), x0, t0,
                                     taus, DT, substeps)[0]).max() for mode in modes}


def test_scenario_values_are_held_per_step_exactly(two_link):
    """The paper's scenario across the step of d1 at t = 20 s, with its K(t), J(t), mass variation:
    MuJoCo equals the oracle that holds every signal at the step's start (measured 5e-16 rad)."""
    sc = scenarios.paper_scenario(two_link)
    assert _scenario_runs(two_link, sc, 19.8, 0.4, ["held"])["held"] <= 1e-12


@pytest.mark.parametrize("t0", [20.5, pytest.param(40.5, marks=pytest.mark.slow)], ids=["d1-bump", "d2-bump"])
def test_scenario_difference_is_the_half_step_hold(two_link, t0):
    """Against flexjoint's stage-time evaluation the held values differ by O(h), and the
    difference is what the analysis says.

    Holding a signal p over [t_s, t_s + h) instead of evaluating it at RK4's stage times changes
    a step's increment by −(h²/2) ∂f/∂p ṗ + O(h³): to first order it is p evaluated at t − h/2.
    So (1) the oracle that evaluates every signal at (stage time − h/2) reproduces MuJoCo up to
    the next order, a relative h·ω with ω ≤ 40 rad/s the fastest rate in the paper's signals
    (d(t) = exp(−sin²(10t))cos²(5t) carries harmonics of 20 and 40 rad/s), and (2) halving h
    halves the difference: D(h)/D(h/2) = 2(1 + O(h ω)). Measured at 20.5 s: D = 1.3e-5 rad,
    remainder 1.3e-9 rad; at 40.5 s: 2.6e-5 and 1.4e-9; D(h)/D(h/2) = 2.0000(5).
    The windows lie inside the bumps (no steps of d1, d2 in them: a step is an O(h) impulse of
    its own, which the t − h/2 picture does not describe)."""
    sc = scenarios.paper_scenario(two_link)
    omega = 40.0
    runs = _scenario_runs(two_link, sc, t0, 0.5, ["stage", "delayed"])
    D, R = runs["stage"], runs["delayed"]
    assert D > 1e-7  # the effect is there, far above rounding
    assert R <= DT * omega * D + 1e-12
    D2 = _scenario_runs(two_link, sc, t0, 0.5, ["stage"], substeps=2)["stage"]
    assert abs(D / D2 - 2.0) <= 2 * DT * omega


def test_scenario_model_updates_match_mujocos_own_derivation(slider):
    """After a step under mass scales and J(t), the fields the plant rewrites by hand (dof_M0 of
    MuJoCo's "simple" bodies, body_subtreemass) equal what MuJoCo's mj_setConst derives from the
    new masses."""
    sc = dataclasses.replace(scenarios.paper_scenario(slider, variation="relative"), d1=None, d2=None)
    plant = MuJoCoPlant(slider, sc)
    plant.reset(_rest_state(slider, np.zeros(2)), 3.0)
    plant.step(np.zeros(2))
    m = plant.model
    assert not np.allclose(m.body_mass[plant._ids["links"]], plant._mass0)  # the masses did change
    ref = m.__copy__()
    mujoco.mj_setConst(ref, mujoco.MjData(ref))
    simple = m.body_simple[m.dof_bodyid] != 0  # rotors, and here the carriage: M0 is their M entry
    assert simple[plant.state_map.link_dof].any()
    np.testing.assert_allclose(m.dof_M0[simple], ref.dof_M0[simple], rtol=1e-14, atol=0)
    np.testing.assert_allclose(m.body_subtreemass, ref.body_subtreemass, rtol=1e-14, atol=0)


# ---------------------------------------------------------------------------------------------
# the protocol and bad input
# ---------------------------------------------------------------------------------------------


def test_plant_protocol(two_link):
    plant = MuJoCoPlant(two_link, scenarios.paper_scenario(two_link, duration=1.0))
    assert isinstance(plant, Plant) and plant.dt == 1e-4 and plant.n == 2
    np.testing.assert_array_equal(plant.state, np.zeros(8))  # a new plant rests at x = 0, t = 0
    x0 = np.array([0.1, 0.2, 0.0, 0.0, 0.3, 0.4, 0.0, 0.0])
    np.testing.assert_array_equal(plant.reset(x0, 2.0), [0.1, 0.2])
    assert plant.t == 2.0
    for _ in range(3):
        q = plant.step([1.0, 2.0])
    assert plant.t == 2.0 + 3 * 1e-4 and q.shape == (2,)
    np.testing.assert_array_equal(plant.state[:2], q)
    assert "MuJoCoPlant('two-link'" in repr(plant)


def test_plant_divergence_is_nan_until_reset(two_link):
    plant = MuJoCoPlant(two_link)
    plant.reset(np.zeros(8))
    q = [plant.step([1e14, -1e14]) for _ in range(20)][-1]
    assert np.isnan(q).all() and np.isnan(plant.state).all()
    plant.reset(np.zeros(8))
    assert np.isfinite(plant.step([1.0, 1.0])).all()


def test_plant_bad_input(two_link, ur5, printed):
    with pytest.raises(InvalidArgument, match="paper-printed"):
        MuJoCoPlant(printed)
    with pytest.raises(InvalidArgument, match="scenario: is for 6 joints"):
        MuJoCoPlant(two_link, scenarios.paper_scenario(ur5, variation="relative"))
    with pytest.raises(InvalidArgumentType, match="scenario"):
        MuJoCoPlant(two_link, "paper")
    with pytest.raises(InvalidArgument, match="dt: 0.001 differs from the scenario's control period"):
        MuJoCoPlant(two_link, scenarios.paper_scenario(two_link), dt=1e-3)
    assert MuJoCoPlant(two_link, scenarios.paper_scenario(two_link, dt=1e-3)).dt == 1e-3
    for bad in (0, -1.0, float("inf"), "x"):
        with pytest.raises(InvalidArgument, match="dt"):
            MuJoCoPlant(two_link, dt=bad)
    for bad in (0, 1.5, True):
        with pytest.raises(InvalidArgument, match="substeps"):
            MuJoCoPlant(two_link, substeps=bad)
    plant = MuJoCoPlant(two_link)
    with pytest.raises(InvalidArgument, match=r"x0: .*shape \(8,\)"):
        plant.reset(np.zeros(7))
    with pytest.raises(InvalidArgument, match="x0"):
        plant.reset(np.full(8, np.nan))
    with pytest.raises(InvalidArgument, match="t0"):
        plant.reset(np.zeros(8), float("nan"))
    with pytest.raises(InvalidArgument, match=r"tau: expected a finite torque of shape \(2,\)"):
        plant.step([1.0, np.nan])
    with pytest.raises(InvalidArgument, match="tau"):
        plant.step([1.0])


def test_a_model_mujoco_refuses_is_an_invalid_model():
    from flexjoint.mujoco.plant import compile_model
    with pytest.raises(InvalidModel, match="'arm': MuJoCo refuses its model"):
        compile_model("<mujoco><worldbody><body><joint/></body></worldbody></mujoco>", "arm")


# ---------------------------------------------------------------------------------------------
# flexjoint export
# ---------------------------------------------------------------------------------------------


def test_cli_export(tmp_path, capsys, two_link):
    out = tmp_path / "sub" / "two_link.xml"
    assert cli_main(["export", "--mjcf", str(out), "--substeps", "2"]) == 0
    assert "compiled by MuJoCo" in capsys.readouterr().out
    assert out.read_text() == to_mjcf(two_link, substeps=2)
    assert mujoco.MjModel.from_xml_path(str(out)).opt.timestep == 0.5e-4
    args = ["export", "ur5", "--stiffness", "1000", "--motor-inertia", "1", "--motor-damping", "1",
            "--no-visual", "--mjcf", str(tmp_path / "ur5.mjcf")]
    assert cli_main(args) == 0
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "ur5.mjcf")).ngeom == 0


@pytest.mark.parametrize("argv, message", [
    (["export", "paper-printed", "--mjcf", "{d}/a.xml"], "ROBOT: 'paper-printed' cannot be written as MuJoCo bodies"),
    (["export", "two-link-closed-form", "--mjcf", "{d}/a.xml"], "ROBOT: 'two-link-closed-form' is a closed-form"),
    (["export", "ur5", "--mjcf", "{d}/a.xml"], "--stiffness"),
    (["export", "--mjcf", "{d}/a.png"], "--mjcf .*expected a file name ending in .xml or .mjcf"),
    (["export", "--mjcf", "{d}"], "--mjcf .*is a folder"),
    (["export", "--mjcf", "{d}/a.xml", "--dt", "0"], "--dt"),
    (["export"], "--mjcf"),
])
def test_cli_export_bad_input(tmp_path, capsys, argv, message):
    argv = [a.format(d=tmp_path) for a in argv]
    assert cli_main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("flexjoint export: error: ") and "Traceback" not in err
    assert re.search(message, err), err
    assert not (tmp_path / "a.xml").exists()
