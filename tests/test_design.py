"""flexjoint.design: elastic modes against closed forms, the sampled loop's input-gain margin
against an eigenvalue computation written here, the sampling check, the CLI; the arm scenario."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import flexjoint
from flexjoint import chains, cli, design, flatness, scenarios

ONE_JOINT = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="base"/>
  <link name="body">
    <inertial><origin xyz="{com}"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
  </link>
  <joint name="j1" type="{jtype}">
    <parent link="base"/><child link="body"/><axis xyz="{axis}"/>
    <limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="10"/>
  </joint>
</robot>
"""


def one_joint(tmp_path, jtype="revolute", mass=2.0, izz=0.7, lo=-1.0, hi=2.0, effort=40.0, com="0 0 0",
              axis="0 0 1", iyy=0.1, **spring):
    path = tmp_path / f"{jtype}.urdf"
    path.write_text(ONE_JOINT.format(name=jtype, mass=mass, izz=izz, jtype=jtype, lo=lo, hi=hi, effort=effort,
                                     com=com, axis=axis, iyy=iyy,
                                     ixx=max(izz, iyy)))  # ixx = max(izz, iyy) keeps the triangle inequality
    return flexjoint.load(str(path), **spring)


def test_one_joint_modes_match_closed_form(tmp_path):
    K, J, I = 350.0, 0.4, 0.7
    robot = one_joint(tmp_path, izz=I, stiffness=K, motor_inertia=J, motor_damping=0.1)
    modes = design.elastic_modes(robot, samples=8)
    want = math.sqrt(K * (1 / I + 1 / J))  # the only mode; M = izz, independent of q
    # generalized symmetric eigenproblem of a 2×2: relative error a few ulps of its condition (~10)
    assert modes.at_q.shape == (1,)
    assert modes.at_q[0] == pytest.approx(want, rel=1e-12)
    assert modes.lowest == pytest.approx(want, rel=1e-12) and modes.highest == pytest.approx(want, rel=1e-12)
    assert modes.q[0] == pytest.approx(0.5)  # the middle of [-1, 2]


def test_gravity_rate_of_a_pendulum(tmp_path):
    """A pendulum about y with its centre of mass at x = l: G(q) ∝ m g l cos q, so
    ω_g = √(m g l |sin q| / (I_yy + m l²)); the modes ignore gravity and stay √(K(1/M + 1/J))."""
    m, l, Iyy, K, J, g = 2.0, 0.4, 0.05, 500.0, 0.3, 9.81
    robot = one_joint(tmp_path, mass=m, com=f"{l} 0 0", axis="0 1 0", iyy=Iyy, stiffness=K, motor_inertia=J,
                      motor_damping=0.1)
    Mq = Iyy + m * l**2
    for q in (0.5, -0.9):
        modes = design.elastic_modes(robot, [q], samples=0)
        # central differences, h = 1e-6: relative error ~ h² + ε/h ≈ 1e-10
        assert modes.gravity_highest == pytest.approx(math.sqrt(m * g * l * abs(math.sin(q)) / Mq), rel=1e-6)
        assert modes.at_q[0] == pytest.approx(math.sqrt(K * (1 / Mq + 1 / J)), rel=1e-12)


def test_prismatic_joint_counts_with_its_mass(tmp_path):
    K, J, m = 2.0e4, 3.0, 5.0  # N/m, kg (motor's reflected mass), kg
    robot = one_joint(tmp_path, jtype="prismatic", mass=m, lo=-0.2, hi=0.3, stiffness=K, motor_inertia=J,
                      motor_damping=1.0)
    modes = design.elastic_modes(robot, samples=4)
    assert modes.at_q[0] == pytest.approx(math.sqrt(K * (1 / m + 1 / J)), rel=1e-12)
    lo, hi = scenarios.joint_limits(robot)
    np.testing.assert_allclose([lo[0], hi[0]], [-0.2, 0.3])


def two_link_mass(q, m1=2.0, m2=3.0, l1=1.0, l2=1.0):
    """Point masses at the tips, relative angles: the closed-form M(q) of the physical two-link."""
    c2 = math.cos(q[1])
    return np.array([[(m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c2, m2 * l2**2 + m2 * l1 * l2 * c2],
                     [m2 * l2**2 + m2 * l1 * l2 * c2, m2 * l2**2]])


def test_two_link_modes_are_the_eigenvalues_of_the_closed_form_linearization():
    robot = flexjoint.load("two-link")
    K = np.diag(robot.K)
    for q in ([0.3, -0.8], [1.0, 2.0], [0.0, 0.0]):
        M = two_link_mass(q)
        Mb = scipy.linalg.block_diag(M, np.diag(robot.J))
        Kb = np.block([[K, -K], [-K, K]])
        A = np.block([[np.zeros((4, 4)), np.eye(4)], [-np.linalg.solve(Mb, Kb), np.zeros((4, 4))]])
        w = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2]  # ±iω pairs → ω (two zeros, two modes)
        got = design.elastic_modes(robot, q, samples=0).at_q
        # non-symmetric eigvals of an 8×8 with entries O(100): ~1e-12 relative is rounding level
        np.testing.assert_allclose(got, w[2:], rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# margins, written independently: the loop in error coordinates of the observer


def binomial(order, w):
    return np.poly(np.full(order, -w))[1:][::-1]  # ascending, no leading 1


def continuous_loop(m, wo, wc, r):
    """Plant x = (q, q̇, q̈, q⃛), x⃛' = r u; observer ζ (m+4) with innovation gains l from
    (s + wo)^{m+4}; u = −H0 q − H1 ζ1 − H2 ζ2 − H3 ζ3 − ζ4 (eq. 13 regulating, τ_v = 0)."""
    N = m + 4
    c = binomial(N, wo)  # c[i] multiplies s^i
    l = c[::-1]  # innovation into state k: coefficient of s^{N-1-k}
    H = binomial(4, wc)
    ku = np.zeros(4 + N)
    ku[0] = -H[0]
    ku[4 + 1:4 + 4] = -H[1:4]
    ku[4 + 4] = -1.0
    A = np.zeros((4 + N, 4 + N))
    for i in range(3):
        A[i, i + 1] = 1.0
    A[3] += r * ku
    for k in range(N - 1):
        A[4 + k, 4 + k + 1] = 1.0
    A[4:, 0] += l  # + l (y − ζ0)
    A[4:, 4] -= l
    A[4 + 3] += ku  # the observer's chain input is u
    return A


def edges(stable_fn, lo_guess, hi_guess):
    f = lambda r: 1.0 if stable_fn(r) else -1.0  # noqa: E731
    return (scipy.optimize.bisect(lambda r: f(r), lo_guess, 1.0, xtol=1e-9),
            scipy.optimize.bisect(lambda r: f(r), 1.0, hi_guess, xtol=1e-9))


@pytest.mark.parametrize("m", [5, 1])
def test_margin_at_the_papers_gains_matches_an_independent_eigenvalue_computation(m):
    wo, wc = 40.0, 9.0
    ref = edges(lambda r: np.linalg.eigvals(continuous_loop(m, wo, wc, r)).real.max() < 0, 0.3, 3.0)
    # the library's grid + 20 bisections resolve an edge to 0.005·2⁻²⁰ ≈ 5e-9
    np.testing.assert_allclose(design.input_gain_margin(m, wo, wc), ref, atol=1e-6)
    # the sampled loop tends to the continuous one as ω_o·dt → 0 (edge shifts O(ω_o dt) = 4e-5 here)
    np.testing.assert_allclose(design.sampled_margin(m, wo, wc, 1e-6), ref, atol=1e-3)
    # at the paper's dt the sampled edges differ from the continuous ones by less than 1 %
    lo, hi = design.sampled_margin(m, wo, wc, 1e-4)
    assert abs(lo - ref[0]) < 0.01 and abs(hi - ref[1]) < 0.01
    if m == 5:
        assert ref[0] == pytest.approx(0.870, abs=2e-3) and ref[1] == pytest.approx(1.234, abs=2e-3)


def test_sampled_margin_edges_are_where_the_discrete_loop_loses_stability():
    """Discrete loop rebuilt here from the GPIO the simulator runs (its Ad, Bd)."""
    from flexjoint.observers import GPIO

    m, wo, wc, dt = 5, 1000.0, 50.0, 2e-4  # ω_o dt = 0.2: the sampled edges move away from the continuous
    g = GPIO(1, m, wo, dt)
    Ad, Bd = g.Ad[0], g.Bd[0]
    H = binomial(4, wc)
    Phi = scipy.linalg.expm(np.eye(4, k=1) * dt)
    Gam = np.array([dt**4 / 24, dt**3 / 6, dt**2 / 2, dt])

    def rho(r):
        N = m + 4
        ku = np.concatenate(([-H[0], 0, 0, 0], [0, -H[1], -H[2], -H[3], -1.0], np.zeros(N - 5)))
        A = np.zeros((4 + N, 4 + N))
        A[:4, :4] = Phi
        A[:4] += r * np.outer(Gam, ku)
        A[4:, 4:] = Ad
        A[4:, 0] += Bd[:, 1]
        A[4:] += np.outer(Bd[:, 0], ku)
        s = wo ** -np.concatenate((np.arange(4.0), np.arange(float(N))))  # scaling keeps eigvals, O(1) entries
        return np.abs(np.linalg.eigvals(s[:, None] * A / s[None, :])).max()

    lo, hi = design.sampled_margin(m, wo, wc, dt)
    assert rho(lo + 1e-3) < 1 < rho(lo - 1e-3) and rho(hi - 1e-3) < 1 < rho(hi + 1e-3)
    clo, chi = design.input_gain_margin(m, wo, wc)
    assert hi < chi - 0.01  # sampling costs margin at ω_o dt = 0.2


# ----------------------------------------------------------------------------------------------
# the design


@pytest.fixture(scope="module")
def stiff_two_link():
    return flexjoint.load("two-link", stiffness=4.0e4, motor_inertia=0.05)


def test_design_respects_dt(stiff_two_link):
    coarse = design.design(stiff_two_link, dt=1e-3, samples=8)
    w = coarse.modes.highest
    assert coarse.omega_o >= 3 * w  # R1
    assert not coarse.dt_ok and coarse.omega_o * 1e-3 > 0.2
    ds = coarse.dt_suggested
    assert ds < 1e-3 and coarse.omega_o * ds <= 0.2 and w * ds <= 0.5
    fine = design.design(stiff_two_link, dt=ds, samples=8)
    assert fine.dt_ok and fine.dt_suggested is None and fine.omega_o * ds <= 0.2
    assert fine.margin[0] < fine.r_range[0] and fine.margin[1] > fine.r_range[1] and fine.margin_ok
    assert "use dt" in " ".join(coarse.notes)


def test_design_controller_and_explicit_gains():
    robot = flexjoint.load("two-link")
    d = design.design(robot, omega_o=40.0, omega_c=9.0, lam=2500.0, samples=4)
    assert d.rules == {"omega_c": "given", "omega_o": "given", "lam": "given",
                       "disturbance_lead": "R6: half a control period", "observer_start": "R7: the nominal rest value"}
    np.testing.assert_allclose(d.margin, design.sampled_margin(5, 40.0, 9.0, 1e-4))
    assert not d.margin_ok  # the arm scenario's ±10 % reaches r ≈ 0.80 < 0.87
    c = d.controller()
    assert type(c).__name__ == "CSMC" and c.observer_gains.m == 5
    np.testing.assert_allclose(c.observer_gains.L[:, 0], binomial(9, 40.0))
    np.testing.assert_allclose(c.lam, 2500.0)
    a = design.design(robot, scheme="adrc", samples=4)
    assert a.order == 1 and a.lam is None and type(a.controller()).__name__ == "ADRC"
    json.dumps(d.to_dict())  # JSON-safe
    with pytest.raises(ValueError, match="scheme"):
        design.design(robot, scheme="pid")


# ----------------------------------------------------------------------------------------------
# model compensation: the residual stiffness, its error loop, the compensated design


def test_residual_stiffness_is_the_squared_mode_shifted_by_gravity(tmp_path):
    """One joint: W = α0 (J + M) + M⁻¹ ∂G/∂q = K(1/M + 1/J) + G'(q)/M. About z (gravity along z)
    G' = 0 and W is the squared closed-form mode; the pendulum about y shifts it by
    ±m g l sin q / M (the sign flips with q)."""
    K, J = 500.0, 0.3
    flat = one_joint(tmp_path, izz=0.7, stiffness=K, motor_inertia=J, motor_damping=0.1)
    lo, hi = design.residual_stiffness(flat, [0.3])
    assert lo == pytest.approx(K * (1 / 0.7 + 1 / J), rel=1e-12) and hi == pytest.approx(lo, rel=1e-12)
    m, l, Iyy, g = 2.0, 0.4, 0.05, 9.81
    pend = one_joint(tmp_path, mass=m, com=f"{l} 0 0", axis="0 1 0", iyy=Iyy, stiffness=K, motor_inertia=J,
                     motor_damping=0.1)
    Mq = Iyy + m * l**2
    shifts = []
    for q in (0.5, -0.5):
        mu, _ = design.residual_stiffness(pend, [q])
        shifts.append(mu - K * (1 / Mq + 1 / J))
        # ∂G/∂q by central differences, h = 1e-6: error ~ h² + ε/h ≈ 1e-10 relative to m g l
        assert abs(shifts[-1]) == pytest.approx(m * g * l * math.sin(0.5) / Mq, rel=1e-6)
    assert shifts[0] * shifts[1] < 0
    modes = design.elastic_modes(pend, [0.5], samples=8)
    assert modes.residual_stiffness[0] <= K * (1 / Mq + 1 / J) - abs(shifts[0]) * (1 - 1e-6) or \
        modes.residual_stiffness[1] >= K * (1 / Mq + 1 / J) + abs(shifts[0]) * (1 - 1e-6)


@pytest.mark.parametrize("m", [1, 3, 5])
def test_compensated_edges_are_where_the_closed_form_error_polynomial_crosses(m):
    """With ξ = μ(Λ̂_2 − Λ̈) the GPIO's error obeys, from z_0 = y − e_0, z_{k+1} = s z_k − l_k e_0:
    e_2 = (s² + l_0 s + l_1) e_0 and e_0 = s^m ξ / (s + ω_o)^N, so its characteristic polynomial
    is (s + ω_o)^N + μ s^m (s² + N ω_o s + C(N, 2) ω_o²), N = m + 4, without ω_c (separation).
    Its roots at μ = edge·(1 ∓ 1e-6) lie on either side of the imaginary axis: the roots there
    are simple and move by ~1e-7 while root finding errs by ~1e-12."""
    N = m + 4
    a, b = design.compensated_stiffness_interval(m)
    assert a < 0 < b

    def growth(mu, wo=1.0):
        p = np.poly1d(np.poly(np.full(N, -wo)))
        q = np.poly1d([1.0, N * wo, math.comb(N, 2) * wo**2]) * np.poly1d([1.0] + [0.0] * m)
        return (p + mu * q).roots.real.max()

    for edge in (a, b):
        assert growth(edge * (1 - 1e-6)) < 0 < growth(edge * (1 + 1e-6))
    # the full loop (plant, GPIO, law) is as slow as the error polynomial whatever ω_c is, as long
    # as the law's own −ω_c (four) are faster; the slowest roots are simple: rel 1e-6
    for wo, wc in ((50.0, 30.0), (400.0, 1000.0)):
        A = design._compensated_closed_loop(m, wo, wc, 0.5 * b * wo**2)
        g_full = np.linalg.eigvals(design._scaled(A, wo, m)).real.max()
        assert g_full == pytest.approx(growth(0.5 * b * wo**2, wo), rel=1e-6)


@pytest.fixture(scope="module")
def ur5():
    from flexjoint import bench

    return flexjoint.load("ur5", **bench.ARM_SPRING)  # the scaling benchmark's spring data


def test_model_compensation_lowers_the_observer_bandwidth_and_tracks_on_ur5(ur5):
    """ur5, K = 1000, J = 0.5, B = 1 on every joint, the arm scenario's reference with no
    variation and no disturbance (so R3 asks only 5 ω_c and the mode rules set ω_o), 1.5 s.

    At the compensated design's ω_o (R1m: twice the error loop's stability edge) this machine
    measured max |e| over the last 0.5 s = 1.2e-6 rad; at the edge itself 2.4e-5 rad (the error
    loop undamped), and at 0.7 × the edge 0.4 rad and growing. The run is deterministic (fixed
    step, no noise), so the bound need not cover scatter: 1e-5 rad sits between the designed
    loop (8× below) and the loop at its edge (2.4× above), i.e. the test fails when the rule's
    margin is lost. Below the edge the error must pass 1e-2 rad (the arm target): the edge is real.
    """
    from flexjoint import controllers, simulate

    sc = scenarios.arm_scenario(ur5, variation=0.0, d1_fraction=0.0, d2_fraction=0.0, duration=1.5, dt=1e-4)
    plain = design.design(ur5, scenario=sc)
    comp = design.design(ur5, scenario=sc, compensation="model")
    a, b = design.compensated_stiffness_interval(5)
    edge = math.sqrt(comp.modes.residual_stiffness[1] / b)
    assert comp.omega_o == pytest.approx(2 * edge, rel=1e-12) and "R1m" in comp.rules["omega_o"]
    assert comp.omega_o < 0.6 * plain.omega_o  # 2 · 0.84 · ω_e,max against R1's 3 ω_e,max
    assert comp.omega_c == plain.omega_c and comp.dt_ok

    def last_error(wo):
        c = controllers.CSMC.from_bandwidth(ur5.n, omega_c=comp.omega_c, omega_o=wo, m=5, lam=comp.lam,
                                            compensation="model")
        res = simulate.simulate(ur5, c, sc, compute_xi=False, progress=False, log_every=10)
        return np.abs(res.error[res.t >= 1.0 - 1e-9]).max() if res.ok else math.inf

    assert last_error(comp.omega_o) <= 1e-5
    assert last_error(0.7 * edge) > 1e-2


def test_cli_design_json_keys(capsys):
    code = cli.main(["design", "two-link", "--samples", "4", "--json"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("robot", "n", "elastic_modes_rad_s", "omega_o", "omega_c", "lam", "order", "dt", "margin"):
        assert key in d, key
    assert d["robot"] == "two-link" and d["n"] == 2 and d["order"] == 5 and d["dt"] == 1e-4
    lo, hi = d["elastic_modes_rad_s"]
    assert 0 < lo <= hi and len(d["margin"]) == 2 and d["margin"][0] < 1 < d["margin"][1]
    assert cli.main(["design", "two-link", "--samples", "2", "--omega-o", "40"]) == 0
    assert "ω_o = 40 rad/s" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------------
# the arm scenario


def test_arm_scenario_jets_are_exact_and_limits_come_from_the_urdf(tmp_path):
    robot = flexjoint.load("two-link")
    sc = scenarios.arm_scenario(robot)
    root = ET.parse(str(_two_link_urdf())).getroot()
    lims = [j.find("limit") for j in root.iter("joint") if j.get("type") in ("revolute", "prismatic")]
    effort = np.array([float(x.get("effort")) for x in lims])
    lower = np.array([float(x.get("lower")) for x in lims])
    upper = np.array([float(x.get("upper")) for x in lims])
    np.testing.assert_array_equal(sc.torque_limits, effort)
    t = np.linspace(0.0, 10.0, 41)
    q = sc.reference(t)
    a = np.minimum(0.1 * (upper - lower), 0.5)
    assert np.all(np.abs(q - 0.5 * (lower + upper)) <= a + 1e-12) and np.all(q > lower) and np.all(q < upper)
    # central differences of order k−1 give order k: error h²/6·|x^(k+2)| ≤ h²/6·a·1.5^(k+2)
    h = 1e-4
    jets = sc.reference.jets(t, 4)
    for k in range(1, 5):
        fd = (sc.reference.jets(t + h, k - 1)[k - 1] - sc.reference.jets(t - h, k - 1)[k - 1]) / (2 * h)
        np.testing.assert_allclose(fd, jets[k], atol=h**2 / 6 * 1.5 ** (k + 2) + 1e-9)
    # parameter variation: the paper's time shapes, ±10 % relative
    s = sc.sample(t, robot)
    np.testing.assert_allclose(s.stiffness, robot.K * (1 + 0.1 * np.cos(0.5 * t))[:, None], rtol=1e-14)
    np.testing.assert_allclose(s.motor_inertia, robot.J * (1 + 0.1 * np.sin(0.2 * t))[:, None], rtol=1e-14)
    np.testing.assert_allclose(s.mass_scale, (1 + 0.1 * np.sin(0.5 * t))[:, None] * np.ones(2), rtol=1e-14)
    # d1/d2 scaled to each joint's load along the reference
    g = scenarios.load_scale(robot, sc.reference, np.linspace(0, 4 * np.pi, 64))
    mid = sc.sample([2.5, 6.5], robot)
    np.testing.assert_allclose(mid.d1_jets[0, 0], 0.025 * g)
    np.testing.assert_allclose(mid.d2[1], 0.09 * g)
    # a URDF without effort limits → unlimited; given effort → that
    r1 = one_joint(tmp_path, effort=0.0, stiffness=100.0, motor_inertia=1.0, motor_damping=0.1)
    assert scenarios.arm_scenario(r1).torque_limit is None


def test_load_scale_is_the_spring_torque_of_the_flatness_map():
    """The load along the reference (RNEA: M q̈ + C q̇ + G) against K(θ_r − q_r) from the flatness
    map's θ_r (eq. 3), a second computation of the same torque."""
    robot = flexjoint.load("ur5", stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)
    sc = scenarios.arm_scenario(robot)
    t = np.linspace(0.0, 4 * np.pi, 64)
    jets = np.ascontiguousarray(np.moveaxis(sc.reference.jets(t, 4), 0, 1))
    spring = np.abs(robot.K * (flatness.forward(robot, jets).theta - jets[:, 0])).max(axis=0)
    got = scenarios.load_scale(robot, sc.reference, t)
    # both are sums of O(|τ|) terms in float64: agreement to a few ulps of the largest load
    np.testing.assert_allclose(got, spring, rtol=0, atol=64 * np.finfo(float).eps * spring.max())
    assert np.all(got > 0)


def _planar_pair(tmp_path, effort):
    """Two 0.3 m, 1 kg rods in a vertical plane: q = 0 (the middle of ±π/2) is the stretched,
    horizontal arm, where gravity is largest (≈ 5.9 N·m on joint 1)."""
    path = chains.write_urdf(tmp_path / f"pair_{effort:g}.urdf", 2, "planar", joint_limit=np.pi / 2,
                             effort=effort, stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)
    return flexjoint.load(path)


def _gravity_share(robot, sc):
    q = sc.reference(np.linspace(0.0, 4 * np.pi, 257))
    G = np.abs(np.array([robot.gravity(qk) for qk in q]))
    return float((G / sc.torque_limits).max())


def test_arm_configuration_stays_in_the_middle_when_the_motors_carry_it(tmp_path):
    robot = _planar_pair(tmp_path, effort=100.0)
    sc = scenarios.arm_scenario(robot)
    np.testing.assert_array_equal(sc.reference(0.0), scenarios.nominal_configuration(robot))
    assert _gravity_share(robot, sc) <= scenarios.GRAVITY_EFFORT_TRIGGER


def test_arm_configuration_moves_off_a_middle_the_motors_cannot_hold(tmp_path):
    robot = _planar_pair(tmp_path, effort=6.5)  # the horizontal arm needs ≈ 5.9 N·m: 91 % of 6.5
    mid = scenarios.nominal_configuration(robot)
    at_mid = scenarios.arm_scenario(robot)
    a = np.minimum(0.1 * np.pi, 0.5)
    # the reference at the middle, as the scenario would have drawn it, asks too much
    G_mid = np.abs(np.array([robot.gravity(mid + a * np.array([np.sin(t), 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t)]))
                             for t in np.linspace(0, 4 * np.pi, 257)]))
    assert (G_mid / 6.5).max() > scenarios.GRAVITY_EFFORT_TRIGGER
    q0 = at_mid.reference(0.0)
    assert not np.allclose(q0, mid)
    # what it promises: gravity within the share along the whole reference, the reference inside the limits
    assert _gravity_share(robot, at_mid) <= scenarios.GRAVITY_EFFORT_SHARE * 1.01  # the 32-sample check, resampled
    lo, hi = scenarios.joint_limits(robot)
    q = at_mid.reference(np.linspace(0.0, 10.0, 2001))
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    # the smallest move: a tenth of the way back toward the middle breaks the share
    back = mid + 0.9 * (q0 - mid)
    G_back = np.abs(np.array([robot.gravity(back + a * np.array([np.sin(t), 0.5 * np.sin(t) + 0.5 * np.sin(1.5 * t)]))
                              for t in np.linspace(0, 4 * np.pi, 32)]))
    assert (G_back / 6.5).max() > scenarios.GRAVITY_EFFORT_SHARE


def _two_link_urdf():
    from importlib import resources

    return resources.files("flexjoint") / "models" / "two_link_fj.urdf"


# ----------------------------------------------------------------------------------------------
# the simulate defaults


def _simulate(argv):
    """What ``flexjoint simulate ARGV`` runs: its case (:func:`case_from_args`) and that case's
    build (:func:`flexjoint.experiments.build`), the one builder every entry point uses."""
    import argparse

    from flexjoint.commands import simulate as cmd
    from flexjoint.experiments import build

    parser = argparse.ArgumentParser(prog="flexjoint")
    cmd.add_parser(parser.add_subparsers(dest="command"))
    case = cmd.case_from_args(parser.parse_args(["simulate", *argv]))
    return build(case), case


def test_simulate_defaults_design_and_arm_scenario_off_the_papers_arm(tmp_path):
    robot = one_joint(tmp_path, stiffness=350.0, motor_inertia=0.4, motor_damping=0.1)
    spring = ["--stiffness", "350", "--motor-inertia", "0.4", "--motor-damping", "0.1"]
    setup, case = _simulate(["--robot", str(tmp_path / "revolute.urdf"), *spring])
    sc, settings, ctl = setup.scenario, setup.settings, setup.controller
    assert case.gains == "design" and case.scenario == "arm" and sc.name == "arm" and sc.duration == 10.0
    assert settings["gains"] == "design" and settings["scenario"] == "arm"
    want = design.design(robot, dt=1e-4, scenario=sc)
    assert settings["omega_o"] == pytest.approx(want.omega_o) and settings["design"]["omega_c"] == pytest.approx(want.omega_c)
    np.testing.assert_allclose(ctl.observer_gains.L[:, 0], binomial(9, want.omega_o), rtol=1e-12)
    np.testing.assert_array_equal(sc.torque_limits, [40.0])  # the URDF's effort
    # --gains paper forces the paper's gains anywhere
    setup, _ = _simulate(["--robot", str(tmp_path / "revolute.urdf"), *spring, "--gains", "paper"])
    settings = setup.settings
    assert (settings["omega_o"], settings["omega_c"], settings["lam"]) == (40.0, 9.0, 2500.0)


@pytest.mark.parametrize("name", ["two-link", "paper-printed"])
def test_simulate_keeps_the_papers_gains_and_scenario_on_the_papers_arm(name):
    setup, case = _simulate(["--robot", name])
    sc, settings, ctl = setup.scenario, setup.settings, setup.controller
    assert case.gains == "paper" and sc.name == "paper" and settings["design"] is None
    assert (settings["omega_o"], settings["omega_c"], settings["lam"]) == (40.0, 9.0, 2500.0)
    np.testing.assert_allclose(ctl.observer_gains.L[:, 0], binomial(9, 40.0), rtol=1e-12)
    np.testing.assert_array_equal(sc.torque_limits, [100.0, 100.0])
    assert sc.duration == 50.0


def test_design_with_dt_runs_at_the_designs_own_period(stiff_two_link):
    """dt unset: 1e-4 s where it carries the gains, else the design again at its dt_suggested (same
    gains, checks at the period the run uses); a dt given is kept as given."""
    at_base = design.design(stiff_two_link, dt=design.BASE_DT, samples=8)
    assert not at_base.dt_ok
    own = design.design_with_dt(stiff_two_link, samples=8)
    assert own.dt == at_base.dt_suggested < design.BASE_DT and own.dt_ok
    assert (own.omega_o, own.omega_c, own.lam) == (at_base.omega_o, at_base.omega_c, at_base.lam)
    assert design.BASE_DT / own.dt == pytest.approx(round(design.BASE_DT / own.dt), rel=1e-12)  # divides 0.1 ms
    given = design.design_with_dt(stiff_two_link, dt=design.BASE_DT, samples=8)
    assert given.dt == design.BASE_DT and not given.dt_ok
    soft = design.design_with_dt(flexjoint.load("two-link"), samples=8)
    assert soft.dt == design.BASE_DT and soft.dt_ok


def _spread_chain_4(tmp_path):
    """The family's 4-link planar arm with the springs of its earlier rule,
    ``K_i = max(ω_s² c_i / 2, κ G_max,i)``: the joints' own modes spread from ω_s on the tip to the
    gravity-stiffened shoulder, and ξ is large and fast (the case R6 was measured on)."""
    p = chains.family_parameters(4, "planar")
    c = np.asarray(p["motor_inertia"])
    K = np.maximum(chains.FAMILY_MODE**2 * c / 2, chains.FAMILY_GRAVITY_MARGIN * chains.family_gravity_bound(4))
    p.update(stiffness=K.tolist(), motor_damping=(0.1 * np.sqrt(K * c)).tolist(),
             effort=np.maximum(chains.FAMILY_EFFORT * K, 0.02 * chains.FAMILY_EFFORT * K.max()).tolist(),
             name="spread-chain-4")
    path = tmp_path / "spread-chain-4.urdf"
    path.write_text(chains.generate_urdf(4, "planar", **p))
    return flexjoint.load(str(path))


def test_r6_the_lead_cancels_the_hold_lag_and_the_error_is_linear_in_the_lead_around_half(tmp_path):
    """R6 on a 4-link planar chain whose modes spread (:func:`_spread_chain_4`; nominal reference,
    3 s, dt = 1e-4 s, the design's gains): the plain law's error is the zero-order hold's
    half-period lag in cancelling ξ, so the error over the last second is ∝ |a − 1/2| for a lead
    of a periods, and nearly vanishes at 1/2. Measured (ω_c = 20.6 rad/s, R2's start clause):
    4.57e-4, 2.29e-4, 6.8e-6, 2.26e-4, 4.55e-4 rad for a = 0, ¼, ½, ¾, 1."""
    from flexjoint import controllers as ctl
    from flexjoint.simulate import simulate

    robot = _spread_chain_4(tmp_path)
    d = design.design(robot)
    assert d.dt_ok and d.disturbance_lead == 0.5 and d.observer_start == "gravity"
    sc = scenarios.arm_scenario(robot, variation=0.0, d1_fraction=0.0, d2_fraction=0.0, duration=3.0, dt=d.dt)
    err = {}
    for a in (0.0, 0.25, 0.5, 0.75, 1.0):
        c = ctl.CSMC.from_bandwidth(robot.n, omega_c=d.omega_c, omega_o=d.omega_o, m=d.order, lam=d.lam,
                                    disturbance_lead=a, observer_start="gravity")
        res = simulate(robot, c, sc, compute_xi=False, progress=False, log_every=10)
        assert res.status == "ok"
        last = res.t >= res.t[-1] - 1.0
        err[a] = float(np.abs(res.ref[last, 0] - res.q[last]).max())
    assert err[0.5] < err[0.0] / 30
    for a in (0.0, 0.25, 0.75, 1.0):  # the V: the lag's first-order term is (a − 1/2) dt ξ̇
        assert err[a] == pytest.approx(abs(a - 0.5) / 0.5 * err[0.0], rel=0.05), err


def test_r6_r7_are_the_designs_defaults_and_reach_the_law():
    """The design's law takes ξ̂ half a period ahead (R6, not with the ESO) and starts the GPIO at
    the nominal rest value (R7); both can be given, both are in the design's record."""
    robot = flexjoint.load("two-link")
    d = design.design(robot)
    c = d.controller()
    assert (c.disturbance_lead, c.observer_start) == (0.5, "gravity")
    assert d.to_dict()["disturbance_lead"] == 0.5 and d.to_dict()["observer_start"] == "gravity"
    assert d.rules["disturbance_lead"].startswith("R6") and d.rules["observer_start"].startswith("R7")
    e = design.design(robot, scheme="adrc")
    assert e.order == 1 and e.disturbance_lead == 0.0 and e.controller().disturbance_lead == 0.0
    g = design.design(robot, disturbance_lead=0.0, observer_start="zero")
    assert (g.controller().disturbance_lead, g.controller().observer_start) == (0.0, "zero")
    for kwargs, name in (({"disturbance_lead": -1.0}, "disturbance_lead"),
                         ({"disturbance_lead": "half"}, "disturbance_lead"),
                         ({"scheme": "adrc", "disturbance_lead": 0.5}, "disturbance_lead"),
                         ({"observer_start": "rest"}, "observer_start")):
        with pytest.raises(flexjoint.errors.InvalidArgument, match=name):
            design.design(robot, **kwargs)


@pytest.mark.parametrize("name", ["two-link", "ur5"])
def test_the_start_transient_is_what_the_closed_loop_asks_for_at_its_start(name):
    """:func:`design.start_torque_ratio` (the ideal error transient of ``(s + ω_c)⁴`` from the
    start at rest, through the exact flatness map) against the closed loop itself, torque
    unlimited, over the same ``16/ω_c`` s: the design's own law asks for the same peak. The two
    differ by the observer's estimation error and the hold (measured: within 0.3 %); 2 %.
    The two-link's ω_c is R2's reference term (its start asks for 3.9× its limits and saturates);
    ur5's is the start clause (exactly half the limits)."""
    from flexjoint.simulate import simulate

    robot = flexjoint.load(name) if name == "two-link" else \
        flexjoint.load(name, stiffness=1000.0, motor_inertia=0.5, motor_damping=1.0)
    d = design.design(robot)
    sc = scenarios.arm_scenario(robot, dt=d.dt)
    want = design.start_torque_ratio(robot, sc, d.omega_c)
    assert want == pytest.approx(d.start_torque_ratio, rel=1e-12)
    free = scenarios.Scenario(reference=sc.reference, torque_limit=None, dt=d.dt,
                              duration=round(16.0 / d.omega_c / d.dt) * d.dt)
    res = simulate(robot, d.controller(), free, compute_xi=False, progress=False, log_every=1)
    assert res.status == "ok"
    got = float((np.abs(res.tau) / sc.torque_limits).max())
    assert got == pytest.approx(want, rel=0.02)
    if name == "ur5":
        assert "start:" in d.rules["omega_c"] and want == pytest.approx(0.5, abs=1e-3)
    else:
        assert want > 1.0 and any("start from rest" in note for note in d.notes)


def test_r2_start_clause_is_the_largest_bandwidth_within_the_share():
    """Where the clause binds (ur5), ω_c is the edge: the start asks for at most the share there
    and for more 0.5 % above (bisection to 0.1 %); where it does not (z1, whose start is light),
    ω_c is 0.7 ω_e,min and the ratio there is below the share; without limits, or starting on the
    reference, there is no transient to bound."""
    rules = design.DesignRules()
    spring = {"stiffness": 1000.0, "motor_inertia": 0.5, "motor_damping": 1.0}
    ur5 = flexjoint.load("ur5", **spring)
    d = design.design(ur5)
    sc = scenarios.arm_scenario(ur5)
    assert design.start_torque_ratio(ur5, sc, d.omega_c) <= rules.start_torque_share
    assert design.start_torque_ratio(ur5, sc, d.omega_c * 1.005) > rules.start_torque_share
    assert d.omega_c < rules.lowest_mode_fraction * d.modes.lowest
    z1 = flexjoint.load("z1", **spring)
    dz = design.design(z1)
    assert dz.omega_c == pytest.approx(rules.lowest_mode_fraction * dz.modes.lowest, rel=1e-12)
    assert dz.start_torque_ratio < rules.start_torque_share and "min(" not in dz.rules["omega_c"]
    assert math.isnan(design.start_torque_ratio(ur5, scenarios.arm_scenario(ur5, torque_limit=None), 30.0))
    assert math.isnan(design.start_torque_ratio(ur5, scenarios.arm_scenario(ur5, start="reference"), 30.0))


def test_r2_keeps_r3_within_twice_r1():
    """R2's slack clause: on ``spatial-chain-32`` 0.7 ω_e,min would make R3 ask for ≈ 5 times R1's
    ω_o; the design's ω_c is the one at which R3 asks for exactly twice R1, so ω_o = 2·R1."""
    rules = design.DesignRules()
    robot = flexjoint.load("spatial-chain-32")
    d = design.design(robot)
    r1 = rules.observer_mode_ratio * max(d.modes.highest, d.modes.gravity_highest)
    assert d.omega_c < rules.lowest_mode_fraction * d.modes.lowest
    assert d.omega_o == pytest.approx(rules.r1_slack * r1, rel=1e-12)
    assert "2·R1/" in d.rules["omega_c"] and "R3" in d.rules["omega_o"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["planar-chain-16", "spatial-chain-32"])
def test_a_long_chain_tracks_the_arm_scenario_from_the_defaults(name):
    """A long chain of the family (one mode per joint) under the arm scenario (±10 % K, J,
    masses; d1 and d2 steps sized on each joint's load; URDF limits), 10 s at the design's own
    dt: no loss at the d1 steps and the error over the last second inside 1e-2 rad (measured
    3.1e-6 and 2.9e-6 rad). With the earlier family (the joints' own modes spread 18×)
    ``planar-chain-16`` lost tracking at t = 4.03 s, the d1 step to its bump; ``spatial-chain-32``
    without R2's slack clause (ω_o 5.2 times R1's) at 4.006 s."""
    from flexjoint.simulate import simulate

    robot = flexjoint.load(name)
    d = design.design_with_dt(robot)
    res = simulate(robot, d.controller(), scenarios.arm_scenario(robot, dt=d.dt), compute_xi=False,
                   progress=False, log_every=20)
    assert res.status == "ok", res.status
    last = res.t >= res.t[-1] - 1.0
    assert np.abs(res.error[last]).max() < 1e-2


@pytest.mark.parametrize("kwargs, arg", [({"omega_c": 0.0}, "omega_c"), ({"omega_c": math.inf}, "omega_c"),
                                         ({"omega_c": 10.0, "points": 1}, "points"),
                                         ({"omega_c": 10.0, "points": True}, "points")])
def test_start_torque_ratio_names_a_bad_argument(kwargs, arg):
    robot = flexjoint.load("two-link")
    with pytest.raises(flexjoint.errors.InvalidArgument, match=arg):
        design.start_torque_ratio(robot, scenarios.arm_scenario(robot), **kwargs)
