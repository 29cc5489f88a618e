"""Scenarios: the paper's Section 4 test (DESIGN.md §3) sampled on a grid, generalization, validation."""

from types import SimpleNamespace

import numpy as np
import pytest

from flexjoint.scenarios import Scenario, nominal_scenario, paper_scenario, sinusoid_reference
from flexjoint.signals import Constant, PaperBump


def fake_robot(n=2, K=100.0, J=1.0, masses=(2.0, 3.0)):
    masses = np.asarray(masses, dtype=float)
    return SimpleNamespace(n=n, K=np.full(n, K), J=np.full(n, J),
                           links=SimpleNamespace(body_masses=masses, n_bodies=masses.size))


def bump(t):
    return np.exp(-np.sin(10 * t) ** 2) * np.cos(5 * t) ** 2


def test_paper_scenario_matches_design_section_3():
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
    np.testing.assert_allclose(s.stiffness, (100 + 5 * np.cos(0.5 * t))[:, None] * [1, 1], atol=1e-12)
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


def test_full_grid_is_vectorized_and_fast_enough():
    robot = fake_robot()
    sc = paper_scenario(robot, duration=5.0)
    s = sc.sample(sc.time_grid(), robot)
    assert s.reference_jets.shape == (5, 50_001, 2) and s.t[-1] == pytest.approx(5.0)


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
    ms = rel.sample(np.linspace(0, 20, 101), fake_robot(n=2, masses=(2.0, 0.19))).mass_scale
    assert ms.min() == pytest.approx(0.92, abs=1e-3) and ms.max() == pytest.approx(1.08, abs=1e-3)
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


def test_true_plant_carries_the_parameter_signals(two_link_cf):
    sc = paper_scenario(two_link_cf)
    plant = sc.true_plant(two_link_cf)
    assert plant.stiffness is sc.stiffness and plant.mass_scale is sc.mass_scale
    assert plant.motor_inertia is sc.motor_inertia
    s = sc.sample(np.array([0.0, 1.0]), two_link_cf)
    np.testing.assert_allclose(s.mass_scale[1] * two_link_cf.links.body_masses,
                               two_link_cf.links.body_masses + 0.2 * np.sin(0.5))


def test_scenario_validation():
    ref = sinusoid_reference(2)
    with pytest.raises(ValueError, match="integer multiple"):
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
