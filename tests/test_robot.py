"""The flexible-joint robot: the spring–motor layer of eq. (1), energy, TruePlant."""

from __future__ import annotations

import numpy as np
import pytest

import flexjoint
from flexjoint.loading import BUILTIN_ROBOTS
from flexjoint.robot import TruePlant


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
            two_link.state_derivative(1.5, x, tau, lambda t, d1=d1: t * d1, d2),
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


@pytest.mark.slow  # 7 s: a long adaptive integration
def test_energy_is_conserved_two_link():
    """B = 0, τ = 0, d = 0, constant parameters: the two-link's total energy drifts < 1e-8 (relative)
    over 10 s of RK4 at 0.1 ms (RK4 loses (ωh)⁶/72 per step; here ω ≈ 20 rad/s, so ≈ 1e-16 per step)."""
    robot = flexjoint.load(motor_damping=0.0)
    x0 = np.array([0.3, -0.5, 0.5, -1.0, 0.4, -0.45, 0.0, 2.0])
    rel, e0 = _energy_drift(robot, x0)
    assert min(e0[0], e0[1], e0[2]) > 0.1  # every energy store is exercised
    assert rel < 1e-8, rel


@pytest.mark.slow  # 10 s of ur5 at 0.1 ms through the Python RHS: ≈ 10 s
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
