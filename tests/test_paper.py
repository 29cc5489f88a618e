"""The paper's Section 4 test, re-typed here from the paper and checked against what the code
builds: Table 1 in both plants, the scenario (true K(t), J(t), masses(t), d1, d2, the
references, τ limit, duration, sampling period) and the gains of both schemes.

The numbers below are typed from the paper (Table 1; Section 4; eqs. 6, 12–13, 22), not read
from :mod:`flexjoint.paper` or the modules that build the run, so a 1 % change of any of them in
the code (``links.TABLE1_LINK_PARAMS``, ``loading.TABLE1_SPRING_MOTOR``, the URDF, the literals
of ``scenarios.paper_scenario``, ``signals.PaperBump``, ``paper.GAINS``) fails here. Every
comparison is of the same few floating-point operations in another order: tolerances of a few
ε relative (``REL``), a 1 % change is 10¹³ times larger.
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest

import flexjoint
from flexjoint import paper, scenarios

#: Table 1.
M1, M2, L1, L2, G = 2.0, 3.0, 1.0, 1.0, 9.8
K, J, B = 100.0, 1.0, 0.9
#: A few ε of the values' size (the checks compare the same formulas evaluated in another order).
REL = 16 * np.finfo(float).eps
T = np.array([0.0, 3.7, 10.0, 12.5, 20.0, 24.9, 30.0, 33.3, 40.0, 47.1, 49.9])


def close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() <= REL * max(1.0, np.abs(b).max())


@pytest.mark.parametrize("name", ["paper-printed", "two-link", "two-link-closed-form"])
def test_table1_spring_motor_and_masses(name):
    robot = flexjoint.load(name)
    assert close(robot.K, [K, K]) and close(robot.J, [J, J]) and close(robot.B, [B, B])
    assert close(robot.links.body_masses, [M1, M2])


def test_table1_in_the_printed_plant():
    """M, C, G of the printed plant at one state, by hand from Section 4's formulas."""
    robot = flexjoint.load("paper-printed")
    q, v = np.array([0.4, -0.9]), np.array([1.3, -0.6])
    c, s = np.cos(q[0] - q[1]), np.sin(q[1] - q[0])
    assert close(robot.mass_matrix(q), [[(M1 + M2) * L1**2, M1 * L1 * L2 * c], [M1 * L1 * L2 * c, M2 * L2**2]])
    w = M2 * L1 * L2 * s
    assert close(robot.coriolis_matrix(q, v), [[0.0, -w * v[1]], [-w * v[0], 0.0]])
    assert close(robot.gravity(q), [-(M1 + M2) * L1**2, -M2 * L2 * G * np.sin(q[1])])


@pytest.mark.parametrize("name", ["two-link", "two-link-closed-form"])
def test_table1_in_the_physical_plant(name):
    """Tip point masses, relative angles from the horizontal, gravity in the arm's plane."""
    robot = flexjoint.load(name)
    q = np.array([0.4, -0.9])
    c2 = np.cos(q[1])
    M11 = M1 * L1**2 + M2 * (L1**2 + L2**2 + 2 * L1 * L2 * c2)
    M12 = M2 * (L2**2 + L1 * L2 * c2)
    assert close(robot.mass_matrix(q), [[M11, M12], [M12, M2 * L2**2]])
    g2 = M2 * G * L2 * np.cos(q[0] + q[1])
    assert close(robot.gravity(q), [(M1 + M2) * G * L1 * np.cos(q[0]) + g2, g2])


def _bump(t):
    return np.exp(-np.sin(10 * t) ** 2) * np.cos(5 * t) ** 2


def test_section4_scenario():
    """True parameters, disturbances, references, limit, duration and sampling period."""
    robot = flexjoint.load("paper-printed")
    sc = scenarios.paper_scenario(robot)
    assert sc.torque_limit == 100.0 and sc.duration == 50.0 and sc.dt == 1e-4
    plant = sc.true_plant(robot)
    for t in T:
        Kt, Jt, Bt, st = plant.parameters(t)
        assert close(Kt, [K + 5 * np.cos(0.5 * t)] * 2), t
        assert close(Jt, [J + 0.2 * np.sin(0.2 * t)] * 2), t
        assert close(Bt, [B, B])
        # every body's mass m_b + 0.2 sin(0.5t): a scale 1 + 0.2 sin(0.5t)/m_b
        assert close(np.asarray(st) * [M1, M2], [M1 + 0.2 * np.sin(0.5 * t), M2 + 0.2 * np.sin(0.5 * t)]), t
        d1 = 2.0 if 10 <= t < 20 else 2.0 * _bump(t) if 20 <= t < 30 else 0.0
        d2 = 7.0 if 30 <= t < 40 else 7.0 * _bump(t) if 40 <= t < 50 else 0.0
        assert close(sc.d1(t), [d1, d1]) and close(sc.d2(t), [d2, d2]), t
        assert close(sc.reference(t), [np.sin(t), 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t)]), t
    # the shapes' derivatives are the derivatives of these (two orders, the map needs them)
    jets = sc.reference.jets(T, 2)
    assert close(jets[2], -np.stack([np.sin(T), 0.5 * np.sin(T) + 1.125 * np.sin(1.5 * T)], axis=1))


def _binomial_poly(omega, order):
    """Coefficients c_i of s^i in (s + ω)^order, i = 0 … order − 1."""
    return np.array([comb(order, i) * omega ** (order - i) for i in range(order)])


@pytest.mark.parametrize("name, m", [("csmc", 5), ("adrc", 1)])
def test_section4_gains(name, m):
    """GPIO poles all at −ω_o = −40 (L from (s + 40)^(m+4), eq. 6), m = 5 for the proposed
    scheme and 1 (the ESO) for ADRC; H from (s + 9)^4; the CSMC gain λ = 2500 (eq. 13)."""
    law = paper.SCHEMES[name].controller(2)
    L, H = law.observer_gains.L, law.H.H
    assert law.observer_gains.m == m
    for j in range(2):
        assert close(L[:, j], _binomial_poly(40.0, m + 4))
        assert close(H[:, j], _binomial_poly(9.0, 4))
    if name == "csmc":
        assert close(law.lam, [2500.0, 2500.0])
