"""Scenarios: the paper's Section 4 test sampled on a grid, its true plant, generalization, validation."""

from types import SimpleNamespace

import numpy as np
import pytest

from flexjoint.links import ClosedFormLinks
from flexjoint.robot import FlexibleJointRobot
from flexjoint.scenarios import Scenario, nominal_scenario, paper_scenario, sinusoid_reference
from flexjoint.signals import Constant, PaperBump

EPS = np.finfo(float).eps


def fake_robot(n=2, K=100.0, J=1.0, masses=(2.0, 3.0)):
    masses = np.asarray(masses, dtype=float)
    return SimpleNamespace(n=n, K=np.full(n, K), J=np.full(n, J),
                           links=SimpleNamespace(body_masses=masses, n_bodies=masses.size))


def bump(t):
    return np.exp(-np.sin(10 * t) ** 2) * np.cos(5 * t) ** 2


def test_paper_scenario_matches_the_papers_section_4():
    robot = fake_robot()
    sc = paper_scenario(robot)
    assert (sc.duration, sc.dt, sc.steps, sc.start) == (50.0, 1e-4, 500_000, "rest")
    np.testing.assert_array_equal(sc.torque_limits, [100.0, 100.0])
    t = np.array([0.0, 3.3, 10.0, 15.0, 19.9999, 20.0, 25.7, 29.9999, 30.0, 35.0, 40.0, 44.4, 49.9999, 50.0])
    s = sc.sample(t, robot)
    N = t.size
    assert s.reference_jets.shape == (5, N, 2) and s.d1_jets.shape == (3, N, 2) and s.d2.shape == (N, 2)
    assert s.stiffness.shape == (N, 2) and s.motor_inertia.shape == (N, 2) and s.mass_scale.shape == (N, 2)
    np.testing.assert_allclose(s.reference_jets[0, :, 0], np.sin(t), atol=1e-15)
    np.testing.assert_allclose(s.reference_jets[0, :, 1], 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t), atol=1e-15)
    np.testing.assert_allclose(s.reference_jets[4, :, 1], 0.5 * np.sin(t) + 0.5 * 1.5**4 * np.sin(1.5 * t), atol=1e-14)
    # 5 sin(0.5t + π/2): the rounded phase at 0.5t ≤ 25 costs ≤ 5·ulp(25) ≈ 2e-14
    np.testing.assert_allclose(s.stiffness, (100 + 5 * np.cos(0.5 * t))[:, None] * [1, 1], rtol=0, atol=5e-14)
    np.testing.assert_allclose(s.motor_inertia, (1 + 0.2 * np.sin(0.2 * t))[:, None] * [1, 1], atol=1e-15)
    # m_b + 0.2 sin(0.5t) kg as a factor on each body
    np.testing.assert_allclose(s.mass_scale * [2.0, 3.0], [2.0, 3.0] + 0.2 * np.sin(0.5 * t)[:, None], atol=1e-15)
    d = bump(t)
    want_d1 = np.where((t >= 10) & (t < 20), 2.0, 0.0) + np.where((t >= 20) & (t < 30), 2 * d, 0.0)
    want_d2 = np.where((t >= 30) & (t < 40), 7.0, 0.0) + np.where((t >= 40) & (t < 50), 7 * d, 0.0)
    np.testing.assert_allclose(s.d1_jets[0], want_d1[:, None] * [1, 1], atol=1e-15)
    np.testing.assert_allclose(s.d2, want_d2[:, None] * [1, 1], atol=1e-14)
    inside = (t >= 20) & (t < 30)
    np.testing.assert_allclose(s.d1_jets[:, inside, 0], 2 * PaperBump().jets(t[inside], 2))
    assert np.all(s.d1_jets[1:, ~inside] == 0.0)


def test_full_grid_sample_equals_pointwise_samples():
    """Sampling the whole 5 s grid at once (vectorized) gives the grid's shape and the same
    values as sampling its points one at a time (speed belongs in the benchmarks)."""
    robot = fake_robot()
    sc = paper_scenario(robot, duration=5.0)
    t = sc.time_grid()
    np.testing.assert_array_equal(t, np.arange(50_001) * 1e-4)
    s = sc.sample(t, robot)
    assert s.reference_jets.shape == (5, 50_001, 2) and s.t[-1] == 5.0
    for k in (0, 1, 12_345, 37_777, 50_000):
        one = sc.sample(t[k : k + 1], robot)
        for full, single in zip(s[1:], one[1:]):
            # numpy's vector and scalar sin may differ by an ulp
            np.testing.assert_allclose(full[..., k : k + 1, :] if full.ndim == 3 else full[k : k + 1],
                                       single, rtol=4 * EPS, atol=4 * EPS)


def test_generalization_to_n_joints():
    robot = fake_robot(n=3, K=500.0, J=0.5, masses=(4.0, 2.0, 1.0, 0.5))
    sc = paper_scenario(robot, amplitude=[0.5, 1.0, 0.2], disturbance_scale=[1.0, 2.0, 0.0])
    t = np.array([0.7, 15.0, 35.0])
    s = sc.sample(t, robot)
    np.testing.assert_allclose(s.reference_jets[0, :, 0], 0.5 * np.sin(t))
    np.testing.assert_allclose(s.reference_jets[0, :, 1], 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t))
    np.testing.assert_allclose(s.reference_jets[0, :, 2], 0.2 * np.sin(t))
    np.testing.assert_allclose(s.d1_jets[0, 1], [2.0, 4.0, 0.0])
    np.testing.assert_allclose(s.d2[2], [7.0, 14.0, 0.0])
    assert s.mass_scale.shape == (3, 4)
    with pytest.raises(ValueError, match="variation='relative'"):
        paper_scenario(fake_robot(n=2, masses=(2.0, 0.19)))
    rel = paper_scenario(fake_robot(n=2, masses=(2.0, 0.19)), variation="relative")
    t_rel = np.linspace(0, 20, 101)
    ms = rel.sample(t_rel, fake_robot(n=2, masses=(2.0, 0.19))).mass_scale
    np.testing.assert_allclose(ms, (1 + 0.08 * np.sin(0.5 * t_rel))[:, None] * [1, 1], rtol=4 * EPS)
    none = paper_scenario(robot, variation=None)
    np.testing.assert_array_equal(none.sample(t, robot).stiffness, np.full((3, 3), 500.0))


def test_nominal_scenario_has_no_disturbance_and_nominal_parameters():
    robot = fake_robot()
    sc = nominal_scenario(robot, duration=2.0)
    s = sc.sample(np.linspace(0, 2, 11), robot)
    assert np.all(s.d1_jets == 0) and np.all(s.d2 == 0)
    np.testing.assert_array_equal(s.stiffness, 100.0)
    np.testing.assert_array_equal(s.motor_inertia, 1.0)
    np.testing.assert_array_equal(s.mass_scale, 1.0)
    assert nominal_scenario(4).n == 4
    assert sinusoid_reference(2)(0.0).shape == (2,)


def test_true_plant_is_table1_with_the_parameters_at_t(two_link, rng):
    """The paper's variation written from its definition, not read back from the plant: at time t
    the true plant is the Table 1 arm (m = 2, 3 kg; l = 1 m; g = 9.8; K = 100, J = 1, B = 0.9)
    with K + 5 cos(0.5t), J + 0.2 sin(0.2t) and each mass + 0.2 sin(0.5t), built here in closed
    form with those masses, against the scenario's plant (Pinocchio, mass scale)."""
    sc = paper_scenario(two_link)
    plant = sc.true_plant(two_link)
    assert plant.stiffness is sc.stiffness and plant.mass_scale is sc.mass_scale
    assert plant.motor_inertia is sc.motor_inertia
    for t in (0.0, 1.3, 7.9, 33.3):
        K_t = np.full(2, 100.0 + 5.0 * np.cos(0.5 * t))
        J_t = np.full(2, 1.0 + 0.2 * np.sin(0.2 * t))
        masses_t = np.array([2.0, 3.0]) + 0.2 * np.sin(0.5 * t)
        K, J, B, s = plant.parameters(t)
        # K + 5 sin(0.5t + π/2): the rounded π/2 and 0.5t ≤ 17 cost ≤ 5·ulp(17) ≈ 2e-14
        np.testing.assert_allclose(K, K_t, rtol=0, atol=5e-14)
        np.testing.assert_allclose(J, J_t, rtol=4 * EPS)
        np.testing.assert_array_equal(B, [0.9, 0.9])
        np.testing.assert_allclose(s * [2.0, 3.0], masses_t, rtol=4 * EPS)
        truth = FlexibleJointRobot(
            ClosedFormLinks("two-link-physical", {"m1": masses_t[0], "m2": masses_t[1], "l1": 1.0, "l2": 1.0, "g": 9.8}),
            K_t, J_t, [0.9, 0.9],
        )
        for _ in range(3):
            x, tau = rng.uniform(-1, 1, 8), rng.uniform(-5, 5, 2)
            want = truth.state_derivative(t, x, tau)
            # Pinocchio ABA vs the closed form: a 2×2 solve with cond(M) ≤ ~30, terms ≤ ~300
            np.testing.assert_allclose(plant.state_derivative(t, x, tau), want, rtol=0,
                                       atol=1e-12 * np.abs(want).max())


def test_scenario_validation():
    ref = sinusoid_reference(2)
    with pytest.raises(ValueError, match="whole number of dt"):
        Scenario(ref, duration=1.00005, dt=1e-4)
    with pytest.raises(ValueError, match="start"):
        Scenario(ref, start="moving")
    with pytest.raises(ValueError, match="d1"):
        Scenario(ref, d1=Constant([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="torque_limit"):
        Scenario(ref, torque_limit=[1.0, -1.0])
    with pytest.raises(ValueError, match="dt"):
        Scenario(ref, dt=0.0)
    with pytest.raises(ValueError, match="reference"):
        Scenario(Constant(1.0))
    assert np.all(np.isinf(Scenario(ref, torque_limit=None).torque_limits))
    with pytest.raises(ValueError, match="bodies"):
        Scenario(ref, mass_scale=Constant([1.0, 1.0, 1.0])).sample([0.0], fake_robot())
    with pytest.raises(ValueError, match="n=3"):
        Scenario(ref).sample([0.0], fake_robot(n=3))


# ----------------------------------------------------------------------------------------------
# the one reading of a torque-limit setting; the arm scenario's amplitude


def test_torque_limit_of_reads_every_form():
    import flexjoint
    from flexjoint.errors import InvalidArgument
    from flexjoint.scenarios import effort_limits, torque_limit_of

    robot = flexjoint.load()  # the URDF two-link: effort limits on both joints
    eff = effort_limits(robot)
    assert np.all(np.isfinite(eff))
    np.testing.assert_array_equal(torque_limit_of(robot, "urdf"), eff)
    assert torque_limit_of(robot, None) is None
    assert torque_limit_of(robot, 0) is None and torque_limit_of(robot, [0, 0]) is None  # 0: unlimited
    assert torque_limit_of(robot, 50) == 50.0 and isinstance(torque_limit_of(robot, 50), float)
    assert torque_limit_of(robot, [100, 0]) == [100.0, np.inf]  # a 0 entry: that joint unlimited
    assert torque_limit_of(flexjoint.load("paper-printed"), "urdf") is None  # a closed form has no efforts
    with pytest.raises(InvalidArgument, match="urdf"):
        torque_limit_of(robot, "max")


def test_arm_scenario_amplitude_replaces_the_range_rule():
    import flexjoint
    from flexjoint.errors import InvalidArgument
    from flexjoint.scenarios import arm_scenario, joint_limits

    robot = flexjoint.load()
    lo, hi = joint_limits(robot)
    t = np.linspace(0.0, 6.0, 13)
    pattern = np.column_stack((np.sin(t), 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t)))
    for amplitude in (0.05, [0.05, -0.2]):
        sc = arm_scenario(robot, amplitude=amplitude, duration=1.0)
        want = 0.5 * (lo + hi) + np.broadcast_to(amplitude, (2,)) * pattern
        np.testing.assert_allclose(sc.reference(t), want, rtol=0, atol=4 * EPS * np.abs(want).max())
    default = arm_scenario(robot, duration=1.0).reference(t)
    np.testing.assert_allclose(default, 0.5 * (lo + hi) + np.minimum(0.1 * (hi - lo), 0.5) * pattern,
                               rtol=0, atol=4 * EPS * np.abs(default).max())
    for bad in ([0.1, 0.2, 0.3], np.nan):
        with pytest.raises(InvalidArgument, match="amplitude"):
            arm_scenario(robot, amplitude=bad)
