"""The flexible-joint robot: load(), the spring–motor layer of eq. (1), energy, TruePlant, the CLI."""

from __future__ import annotations

import numpy as np
import pytest

import flexjoint
from flexjoint.cli import main as cli_main
from flexjoint.robot import BUILTIN_ROBOTS, TWO_LINK_URDF, TruePlant, available_robots, load_links


def rk4(f, x0: np.ndarray, t0: float, dt: float, steps: int, tau: np.ndarray, every: int = 0):
    """Fixed-step classical RK4 of ẋ = f(t, x, τ); returns the final state (and checkpoints)."""
    x, t = np.array(x0, dtype=float), t0
    marks = [x.copy()]
    for k in range(steps):
        k1 = f(t, x, tau)
        k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1, tau)
        k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2, tau)
        k4 = f(t + dt, x + dt * k3, tau)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += dt
        if every and (k + 1) % every == 0:
            marks.append(x.copy())
    return x, marks


def energy_parts(robot, x):
    """(link kinetic, motor kinetic, spring, gravity) energy [J]."""
    q, v, th, w = np.split(x, 4)
    e = th - q
    return (
        0.5 * v @ robot.mass_matrix(q) @ v,
        0.5 * w @ (robot.J * w),
        0.5 * e @ (robot.K * e),
        robot.links.potential_energy(q),
    )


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
# eq. (1)
# ---------------------------------------------------------------------------------------------


def test_state_derivative_is_eq1(two_link, rng):
    for _ in range(10):
        q, v, th, w = rng.uniform(-2, 2, (4, 2))
        tau, d1, d2 = rng.uniform(-50, 50, (3, 2))
        x = np.concatenate([q, v, th, w])
        xd = two_link.state_derivative(0.0, x, tau, d1, d2)
        K, J, B = two_link.K, two_link.J, two_link.B
        M, C, G = two_link.mass_matrix(q), two_link.coriolis_matrix(q, v), two_link.gravity(q)
        np.testing.assert_allclose(xd[:2], v, rtol=0, atol=0)
        np.testing.assert_allclose(M @ xd[2:4] + C @ v + G, K * (th - q) + d1, atol=1e-10)
        np.testing.assert_allclose(xd[4:6], w, rtol=0, atol=0)
        np.testing.assert_allclose(J * xd[6:] + B * w + K * (th - q), tau + d2, atol=1e-12)
        # d1, d2 = None is zero; d1, d2 may be functions of t
        np.testing.assert_array_equal(
            two_link.state_derivative(1.5, x, tau), two_link.state_derivative(1.5, x, tau, np.zeros(2), np.zeros(2))
        )
        np.testing.assert_array_equal(
            two_link.state_derivative(1.5, x, tau, lambda t: t * d1, d2),
            two_link.state_derivative(1.5, x, tau, 1.5 * d1, d2),
        )


ARMS = [
    ("two-link", {}),
    ("paper-printed", {}),
    ("two-link-closed-form", {}),
    ("ur5", {"lock": ()}),
    ("ur10", {"lock": ()}),
    ("panda", {"lock": ("panda_finger_joint1", "panda_finger_joint2")}),
    ("z1", {"lock": ()}),
    ("xarm7", {"lock": ()}),
]


@pytest.mark.parametrize("name, extra", ARMS, ids=[a[0] for a in ARMS])
def test_arms_load_hold_static_equilibrium_and_simulate(name, extra, erd_spring, rng):
    """Each arm loads; at θ = q + K⁻¹ G(q), q̇ = θ̇ = 0, τ = G(q) it is at rest (ẋ = 0); and 50 ms of
    RK4 from a perturbed state stays finite and moves."""
    kw = {} if name in BUILTIN_ROBOTS else dict(erd_spring, **extra)
    robot = flexjoint.load(name, **kw)
    n = robot.n
    q = rng.uniform(-1.0, 1.0, n)
    G = robot.gravity(q)
    x_eq = np.concatenate([q, np.zeros(n), q + G / robot.K, np.zeros(n)])
    xd = robot.state_derivative(0.0, x_eq, G)
    np.testing.assert_allclose(xd, 0.0, atol=1e-9 * (1.0 + np.abs(G).max()))
    x0 = x_eq + np.concatenate([np.zeros(n), rng.uniform(-0.5, 0.5, n), np.zeros(2 * n)])
    x1, _ = rk4(robot.state_derivative, x0, 0.0, 1e-4, 500, G)
    assert np.isfinite(x1).all()
    assert np.abs(x1 - x0).max() > 1e-3


def _energy_drift(robot, x0, seconds=10.0, dt=1e-4):
    """max |E(t) − E(0)| / E_ref along RK4, with E_ref = T_link + T_motor + V_spring + |V_gravity| at t = 0."""
    steps = int(round(seconds / dt))
    tau = np.zeros(robot.n)
    e0 = energy_parts(robot, x0)
    e_ref = e0[0] + e0[1] + e0[2] + abs(e0[3])
    E0 = sum(e0)
    _, marks = rk4(robot.state_derivative, x0, 0.0, dt, steps, tau, every=steps // 20)
    drift = max(abs(sum(energy_parts(robot, x)) - E0) for x in marks)
    assert robot.total_energy(x0) == pytest.approx(E0, rel=1e-14)
    return drift / e_ref, e0


def test_energy_is_conserved_two_link():
    """B = 0, τ = 0, d = 0, constant parameters: the two-link's total energy drifts < 1e-8 (relative)
    over 10 s of RK4 at 0.1 ms (RK4 loses (ωh)⁶/72 per step; here ω ≈ 20 rad/s, so ≈ 1e-16 per step)."""
    robot = flexjoint.load(motor_damping=0.0)
    x0 = np.array([0.3, -0.5, 0.5, -1.0, 0.4, -0.45, 0.0, 2.0])
    rel, e0 = _energy_drift(robot, x0)
    assert min(e0[0], e0[1], e0[2]) > 0.1  # every energy store is exercised
    assert rel < 1e-8, rel


def test_energy_is_conserved_ur5():
    """Same on ur5. K = 100 N·m/rad (not 1000): the stiffest mode, sqrt(K / λmin(M)) ≈ 80 rad/s with
    λmin(M) ≈ 0.016 kg·m², keeps RK4's (ωh)⁶/72 per-step loss at ~4e-15, ~4e-10 over 1e5 steps."""
    robot = flexjoint.load("ur5", stiffness=100.0, motor_inertia=0.5, motor_damping=0.0)
    rng = np.random.default_rng(7)
    q = rng.uniform(-1.5, 1.5, 6)
    x0 = np.concatenate([q, rng.uniform(-1, 1, 6), q + rng.uniform(-0.05, 0.05, 6), rng.uniform(-1, 1, 6)])
    rel, e0 = _energy_drift(robot, x0)
    assert min(e0[0], e0[1], e0[2]) > 0.01
    assert rel < 1e-8, rel


def test_energy_check_detects_damping():
    """The energy check can fail: with B = 0.9 (Table 1) the energy falls by far more than 1e-8."""
    robot = flexjoint.load()
    x0 = np.array([0.3, -0.5, 0.5, -1.0, 0.4, -0.45, 0.0, 2.0])
    x1, _ = rk4(robot.state_derivative, x0, 0.0, 1e-4, 1000, np.zeros(2))
    assert robot.total_energy(x0) - robot.total_energy(x1) > 1e-3


# ---------------------------------------------------------------------------------------------
# TruePlant
# ---------------------------------------------------------------------------------------------


def test_true_plant_nominal_is_the_robot(two_link, rng):
    plant = TruePlant(two_link)
    x = rng.uniform(-1, 1, 8)
    tau = rng.uniform(-5, 5, 2)
    np.testing.assert_array_equal(plant.state_derivative(0.7, x, tau), two_link.state_derivative(0.7, x, tau))
    K, J, B, s = plant.parameters(3.0)
    np.testing.assert_array_equal(K, two_link.K)
    np.testing.assert_array_equal(s, [1.0, 1.0])


def test_true_plant_uses_the_parameters_at_t(two_link, rng):
    """The paper's variation: K + 5 cos(0.5 t), J + 0.2 sin(0.2 t), each mass + 0.2 sin(0.5 t)."""
    m = two_link.links.body_masses
    plant = TruePlant(
        two_link,
        mass_scale=lambda t: (m + 0.2 * np.sin(0.5 * t)) / m,
        stiffness=lambda t: two_link.K + 5.0 * np.cos(0.5 * t),
        motor_inertia=lambda t: two_link.J + 0.2 * np.sin(0.2 * t),
    )
    for t in (0.0, 1.3, 7.9):
        K, J, B, s = plant.parameters(t)
        np.testing.assert_allclose(K, 100.0 + 5.0 * np.cos(0.5 * t))
        np.testing.assert_allclose(J, 1.0 + 0.2 * np.sin(0.2 * t))
        np.testing.assert_array_equal(B, two_link.B)
        x = rng.uniform(-1, 1, 8)
        tau = rng.uniform(-5, 5, 2)
        reference = flexjoint.FlexibleJointRobot(two_link.links, K, J, B)
        q, v, th, w = np.split(x, 4)
        expected = reference.state_derivative(t, x, tau)
        expected[2:4] = two_link.forward_dynamics(q, v, K * (th - q), mass_scale=s)
        np.testing.assert_allclose(plant.state_derivative(t, x, tau), expected, rtol=1e-13, atol=1e-12)
    # the nominal robot is untouched
    np.testing.assert_array_equal(two_link.links.model.inertias[2].mass, 3.0)


def test_true_plant_closed_form_matches_pinocchio(two_link, two_link_cf, rng):
    spec = dict(mass_scale=lambda t: 1.0 + 0.1 * np.sin(t) * np.ones(2), stiffness=lambda t: 100.0 + t)
    a, b = TruePlant(two_link, **spec), TruePlant(two_link_cf, **spec)
    x, tau = rng.uniform(-1, 1, 8), rng.uniform(-5, 5, 2)
    np.testing.assert_allclose(a.state_derivative(2.0, x, tau), b.state_derivative(2.0, x, tau), atol=1e-11)


# ---------------------------------------------------------------------------------------------
# kernel model, CLI
# ---------------------------------------------------------------------------------------------


def test_kernel_model_is_lazy_and_cached():
    robot = flexjoint.load()
    assert robot._kernel_model is None  # nothing compiled at load time
    pytest.importorskip("flexjoint._kernels")
    km = robot.kernel_model
    assert robot.kernel_model is km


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
    assert cli_main(["info", "kinova"]) == 1
    assert "lock" in capsys.readouterr().err
