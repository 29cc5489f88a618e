"""The compiled closed loop (``flexjoint.simulate``): accuracy, control results, logging, CLI.

Plants: ``"paper-printed"`` (Section 4's M, C, G as printed, closed form) and the physical
two-link on Pinocchio (``flexjoint.load()``); say which one every number comes from. The paper's
gains throughout unless stated: CSMC = GPIO m = 5, ω_o = 40, ω_c = 9, λ = 2500; ADRC = ESO
(m = 1), ω_o = 40, ω_c = 9; τ ∈ [−100, 100] N·m; dt = 0.1 ms; start at rest.

Runtime: the first call compiles the loop (~20 s, then cached on disk); the runs here are short
(≤ 12 s simulated, ≈ 0.15–0.5 s wall per simulated second).
"""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexjoint
from flexjoint import controllers as ctl
from flexjoint import metrics as mt
from flexjoint import scenarios
from flexjoint.gains import ObserverGains
from flexjoint.signals import Constant, Sinusoids
from flexjoint.simulate import SimulationDiverged, SimulationResult, simulate

PAPER_TABLE2_PROPOSED_0_10 = np.array([0.0839, 0.1003])  # IAE q1, q2 on [0, 10) s


def _last_second(res: SimulationResult) -> np.ndarray:
    return mt.max_abs_error(res, last=1.0)


@pytest.fixture(scope="module")
def nominal_runs(printed, two_link):
    """4 s, nominal (true = nominal, no disturbance), from rest; CSMC and ADRC on both plants."""
    out = {}
    for name, robot in (("printed", printed), ("physical", two_link)):
        sc = scenarios.nominal_scenario(robot, duration=4.0)
        out[name, "csmc"] = simulate(robot, ctl.CSMC.from_bandwidth(2), sc, log_every=5)
        out[name, "adrc"] = simulate(robot, ctl.ADRC.from_bandwidth(2), sc, log_every=5)
    return out


# ----------------------------------------------------------------------------------------------
# closed-loop results


def test_printed_plant_csmc_holds_1e4_and_beats_adrc(nominal_runs):
    c, a = nominal_runs["printed", "csmc"], nominal_runs["printed", "adrc"]
    assert c.ok and a.ok
    assert c.estimates.shape[2] == 9 and a.estimates.shape[2] == 5  # GPIO m = 5, ESO m = 1
    ec, ea = _last_second(c), _last_second(a)
    # measured (printed plant, t ∈ [3, 4) s): CSMC [6.3e-6, 1.5e-5] rad, ADRC [1.8e-2, 9.3e-2] rad
    assert np.all(ec <= 1e-4)
    assert np.all(ea > 100 * ec)


def test_physical_two_link_errors(nominal_runs):
    c, a = nominal_runs["physical", "csmc"], nominal_runs["physical", "adrc"]
    assert c.ok and a.ok
    ec, ea = _last_second(c), _last_second(a)
    # measured (physical two-link on Pinocchio, t ∈ [3, 4) s): CSMC [6.6e-4, 1.49e-3] rad,
    # ADRC [4.4e-2, 1.58e-1] rad — ~100× the printed plant's: its 78 N·m of gravity is in ξ,
    # which the GPIO follows with a lag (ξ holds −α0Γ). The test separates the two laws by their
    # order of magnitude: bounds at 1.5× the measured errors, and ADRC ≥ 10× CSMC.
    np.testing.assert_array_less(ec, [1.0e-3, 2.2e-3])
    np.testing.assert_array_less(ea, [6.6e-2, 2.4e-1])
    assert np.all(ea > 10 * ec)


@pytest.fixture(scope="module")
def paper_run(printed):
    """The paper scenario (Section 4) on the printed plant, CSMC, 0–12 s (covers the d1 step at 10 s)."""
    return simulate(printed, ctl.CSMC.from_bandwidth(2), scenarios.paper_scenario(printed, duration=12.0),
                    log_every=10)


def test_paper_scenario_xi_hat_follows_true_xi(paper_run):
    res = paper_run
    assert res.ok and np.all(np.isfinite(res.xi))
    # the true ξ is large on this plant: max|ξ| ≈ 450 and 1260 rad/s⁴ on [1, 10) s
    quiet = mt.estimate_error(res, 1.0, 10.0)  # parameter variation only
    # measured: RMS/max|ξ| = [0.40 %, 0.48 %], max/max|ξ| = [3.8 %, 3.9 %]
    assert np.all(quiet["rms_rel"] < 0.01) and np.all(quiet["max_rel"] < 0.06)
    after = mt.estimate_error(res, 10.5, 12.0)  # 0.5 s after the d1 = 2 N·m step at t = 10 s
    # measured: RMS/max|ξ| = [0.93 %, 0.37 %], max/max|ξ| = [3.8 %, 1.8 %]
    assert np.all(after["rms_rel"] < 0.015) and np.all(after["max_rel"] < 0.06)
    # the step itself is not followed instantly (measured max/max|ξ| ≈ 1.5 on [10, 10.5))
    assert np.all(mt.estimate_error(res, 10.0, 10.5)["max_rel"] > 0.3)


def test_paper_scenario_iae_0_10_close_to_table2(paper_run):
    iae = np.array(mt.metrics(paper_run, windows=[(0.0, 10.0)])["windows"][0]["iae"])
    # measured (printed plant, from rest, log_every = 10): [0.0795, 0.0914] vs Table 2 [0.0839, 0.1003]
    np.testing.assert_allclose(iae, PAPER_TABLE2_PROPOSED_0_10, rtol=0.15)


def test_chattering_csmc_much_smaller_than_smc(printed):
    sc = scenarios.nominal_scenario(printed, duration=2.0)
    runs = {name: simulate(printed, cls.from_bandwidth(2), sc)
            for name, cls in (("csmc", ctl.CSMC), ("smc", ctl.SMC))}
    chat = {k: mt.chattering(r, 1.0, 2.0) for k, r in runs.items()}  # after the start transient
    # measured (printed, full-rate log, [1, 2) s): CSMC [98, 57], SMC [5170, 2290] N·m/s
    assert np.all(chat["csmc"] < chat["smc"] / 10)
    # … at the same tracking error (both ≈ 6.6e-3 rad on [1, 2) s): not by tracking worse
    e = {k: _last_second(r) for k, r in runs.items()}
    np.testing.assert_allclose(e["csmc"], e["smc"], rtol=0.2)
    # on a full-rate log the loop's own accumulation is the total variation of the logged torque
    r = runs["csmc"]
    tv = np.abs(np.diff(r.tau, axis=0)).sum(axis=0)
    np.testing.assert_allclose(r.torque_variation_end, tv, rtol=1e-12)  # summation order only
    np.testing.assert_allclose(mt.chattering(r), tv / 2.0, rtol=1e-12)


def test_chattering_index_does_not_depend_on_log_every(printed):
    """The variation is summed at every control period in the loop, not read from the log."""
    sc = scenarios.paper_scenario(printed, duration=1.2)
    c = ctl.CSMC.from_bandwidth(2)
    full = simulate(printed, c, sc, log_every=1, compute_xi=False)
    dec = simulate(printed, c, sc, log_every=10, compute_xi=False)
    windows = [(None, None), (0.0, 0.5), (0.5, 1.2), (0.2, 0.7)]  # edges on the 1 ms log grid
    for w in windows:
        a, b = mt.chattering(full, *w), mt.chattering(dec, *w)
        np.testing.assert_allclose(b, a, rtol=1e-12, err_msg=str(w))  # same sums, same numbers
    # the decimated log alone sees less (triangle inequality), what the old reading gave
    assert np.all(np.abs(np.diff(dec.tau, axis=0)).sum(axis=0) < dec.torque_variation_end)
    m = mt.metrics(dec)
    np.testing.assert_allclose(m["chattering_index"], mt.chattering(full), rtol=1e-12)


UR5_SPRING = {"stiffness": 1000.0, "motor_inertia": 1.0, "motor_damping": 1.0}
UR5_TAU_MAX = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])


def test_ur5_csmc_tracks_under_paper_disturbances():
    """UR5 (example-robot-data) with K = 1000 N·m/rad, J = 1 kg·m², B = 1 N·m·s/rad per joint.

    Its flexible modes reach 253 rad/s (wrist 3: link inertia 0.017 kg·m²), so the paper's
    ω_o = 40 cannot follow ξ (the loop diverges). Gains: GPIO m = 5, ω_o = 1000 rad/s (≈ 4× the
    fastest mode), ω_c = 15 rad/s, λ = 2500; τ_max = (150, 150, 150, 28, 28, 28) N·m (UR5's
    joint torque ratings). Scenario: paper_scenario, reference amplitude 0.3 rad, disturbance
    scale 1 (d1 = 2 N·m from t = 10 s), variation="relative", from rest, 12 s.
    """
    ur5 = flexjoint.load("ur5", **UR5_SPRING)
    sc = scenarios.paper_scenario(ur5, amplitude=0.3, disturbance_scale=1.0, variation="relative",
                                  torque_limit=UR5_TAU_MAX, duration=12.0)
    res = simulate(ur5, ctl.CSMC.from_bandwidth(6, omega_c=15.0, omega_o=1000.0), sc, log_every=10,
                   compute_xi=False)
    assert res.ok, res.status
    t, e = res.t, np.abs(res.error)
    quiet = e[(t >= 1.0) & (t < 10.0)].max(axis=0)
    step = e[(t >= 10.0) & (t < 10.5)].max(axis=0)
    after = e[t >= 11.0].max(axis=0)
    # measured max |e| [rad]: [1, 10) s  [1.2e-5, 1.3e-5, 1.8e-5, 1.0e-5, 1.1e-5, 4.1e-5];
    #   [10, 10.5) s (the d1 step, torques saturate) up to 0.06 (wrist 1);
    #   [11, 12) s  [1.3e-6, 9.8e-6, 1.4e-5, 4.4e-5, 3.3e-5, 3.1e-4]
    assert np.all(quiet < 1e-4)
    assert np.all(step < 0.15)
    assert np.all(after < 1e-3)
    assert np.all(np.abs(res.tau) <= UR5_TAU_MAX + 1e-12)


# ----------------------------------------------------------------------------------------------
# the simulator against an independent integration


class OpenLoopTorque(ctl.Controller):
    """A Python law (``LAW_PYTHON``): τ(t_k) = τ0 + τ1 sin(3 t_k), ignoring the measurement.

    It counts its ``update`` calls in the controller state (row 0), through the documented
    protocol ``state = update(...)`` (a returned copy).
    """

    def __init__(self, n):
        self.observer_gains = ObserverGains.from_bandwidth(1, 40.0, n)
        self.tau0 = np.linspace(5.0, -3.0, n)
        self.tau1 = np.full(n, 4.0)

    def compute(self, t, y, ref_jets, z, alpha0, state):
        return self.tau0 + self.tau1 * np.sin(3.0 * t)

    def update(self, t, y, ref_jets, z, alpha0, tau_command, tau_applied, state, dt):
        return state + 1.0


def _ivp_reference(plant, res, d1, d2, dt):
    """solve_ivp (DOP853, rtol 1e-10) of plant.state_derivative over each held-torque period."""
    n = res.n
    x = np.concatenate((res.q[0], res.dq[0], res.theta[0], res.dtheta[0]))
    out = [x]
    for k in range(res.t.size - 1):
        tk = res.t[k]
        sol = solve_ivp(lambda t, xx, k=k: plant.state_derivative(t, xx, res.tau[k], d1=d1, d2=d2),
                        (tk, tk + dt), x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)[:, : 4 * n]


def test_logged_state_equals_solve_ivp_of_true_plant(two_link):
    """Python-law path, time-varying true parameters and disturbances, Pinocchio plant (pin.aba
    in TruePlant.state_derivative vs the numba ABA in the loop). Tolerance from RK4's own error:
    Richardson, |x_h − x_{h/2}| ≈ 15/16 of x_h's global error."""
    robot = two_link
    dt = 0.01  # large on purpose: RK4's error (∝ dt⁴) must stand clearly above solve_ivp's
    ps = scenarios.paper_scenario(robot)
    d1 = Sinusoids(np.array([[3.0], [1.5]]), 2.0)
    d2 = Constant(np.array([0.5, -1.0]))
    sc = scenarios.Scenario(reference=scenarios.sinusoid_reference(2), d1=d1, d2=d2,
                            mass_scale=ps.mass_scale, stiffness=ps.stiffness, motor_inertia=ps.motor_inertia,
                            torque_limit=4.5, duration=1.0, dt=dt)
    plant = sc.true_plant(robot)
    runs = {s: simulate(robot, OpenLoopTorque(2), sc, substeps=s, compute_xi=False) for s in (1, 2)}
    r1, r2 = runs[1], runs[2]
    assert r1.ok and r1.t.size == 100
    np.testing.assert_array_equal(r1.tau, r2.tau)  # open loop: the same held torques
    assert np.any(r1.tau != r1.tau_cmd) and np.all(np.abs(r1.tau) <= 4.5)  # saturation applied
    np.testing.assert_array_equal(r1.tau_v[:, 0], np.arange(100.0))  # update's returned state kept
    X1 = np.column_stack((r1.q, r1.dq, r1.theta, r1.dtheta))
    X2 = np.column_stack((r2.q, r2.dq, r2.theta, r2.dtheta))
    ref = _ivp_reference(plant, r1, d1, d2, dt)
    err1 = np.abs(X1 - ref).max()
    err2 = np.abs(X2 - ref).max()
    richardson = np.abs(X1 - X2).max()
    assert richardson > 1e-8  # the RK4 error is visible, far above solve_ivp's ~1e-10
    assert err1 <= 1.2 * 16 / 15 * richardson
    assert err2 <= err1 / 8  # fourth order: halving h divides the error by ≈ 16


class PythonCSMC(ctl.Controller):
    """The built-in CSMC through the Python-law path (its update returns a new state array)."""

    def __init__(self, inner):
        self.inner = inner
        self.observer_gains = inner.observer_gains

    def compute(self, *a):
        return self.inner.compute(*a)

    def update(self, *a):
        return self.inner.update(*a)


def test_python_law_path_reproduces_the_compiled_law(printed):
    sc = scenarios.paper_scenario(printed, duration=0.3)
    # ADRC is continuous in its inputs: the two paths agree to rounding
    a = ctl.ADRC.from_bandwidth(2)
    fast = simulate(printed, a, sc, compute_xi=False)
    slow = simulate(printed, PythonCSMC(a), sc, compute_xi=False)
    for key in ("q", "dq", "theta", "dtheta", "tau", "tau_cmd", "estimates"):
        np.testing.assert_allclose(getattr(slow, key), getattr(fast, key), rtol=1e-9, atol=1e-12, err_msg=key)
    # CSMC: once τ_v has converged, S = −τ_v is rounding noise and sign(S) flips on the last bit,
    # so the paths drift apart by the τ_v chatter (λ dt = 0.25 rad/s⁴ a step), not more
    c = ctl.CSMC.from_bandwidth(2)
    fast = simulate(printed, c, sc, compute_xi=False)
    slow = simulate(printed, PythonCSMC(c), sc, compute_xi=False)
    assert np.abs(slow.tau_v - fast.tau_v).max() <= 50 * 2500 * 1e-4
    np.testing.assert_allclose(slow.q, fast.q, rtol=0, atol=1e-6)
    assert np.any(slow.tau_v != 0)  # the returned state was kept (Controller.update protocol)


# ----------------------------------------------------------------------------------------------
# divergence


def test_divergence_stops_with_time_signal_and_samples(two_link):
    sc = scenarios.nominal_scenario(two_link, duration=1.0)
    c = ctl.CSMC.from_bandwidth(2)
    full = simulate(two_link, c, sc, compute_xi=False)
    bound = 1.2
    X = np.column_stack((full.q, full.dq, full.theta, full.dtheta))
    k_bad = int(np.argmax(np.any(np.abs(X) > bound, axis=1)))  # first logged state beyond the bound
    assert k_bad > 0
    res = simulate(two_link, c, sc, state_bound=bound, chunk=997)
    assert not res.ok
    assert f"diverged at t = {k_bad * 1e-4:.4f} s" in res.status
    bad = np.flatnonzero(np.abs(X[k_bad]) > bound)
    label = ("q", "dq", "theta", "dtheta")[bad[0] // 2] + f"[joint{bad[0] % 2 + 1}]"
    assert label in res.status
    assert res.t.size == k_bad and res.meta["steps_done"] == k_bad
    np.testing.assert_array_equal(res.q, full.q[:k_bad])  # what was computed is kept, unchanged
    assert np.all(np.isfinite(res.xi))  # ξ of the kept samples is computed too
    # a run that stopped copies the rows it logged (a view would keep the log's unused tail
    # alive); the state's columns are contiguous whether the log was filled or not
    for a in (res.t, res.tau, res.tau_cmd, res.estimates, res.S, res.tau_v, res.torque_variation):
        assert a.base is None and a.shape[0] == k_bad
    for a in (res.q, res.dq, res.theta, res.dtheta, full.q, full.dq, full.theta, full.dtheta):
        assert a.flags.c_contiguous
    with pytest.raises(SimulationDiverged, match="diverged at t ="):
        simulate(two_link, c, sc, state_bound=bound, on_divergence="raise")


class PositiveFeedback(OpenLoopTorque):
    """Destabilizing: τ = +500 (q − q_r), no limit."""

    def compute(self, t, y, ref_jets, z, alpha0, state):
        return 500.0 * (y - ref_jets[0])


def test_a_destabilized_loop_blows_up_and_stops(printed):
    sc = scenarios.nominal_scenario(printed, duration=5.0, torque_limit=None, dt=1e-3)
    res = simulate(printed, PositiveFeedback(2), sc, compute_xi=False, tracking_bound=None)
    assert not res.ok and "diverged at t =" in res.status and "beyond |x| ≤ 1e+06" in res.status
    assert 0 < res.t.size < 5000
    assert np.all(np.isfinite(res.q)) and np.abs(res.q).max() > 1.0
    # with the default tracking bound the same run stops earlier, as tracking lost
    lost = simulate(printed, PositiveFeedback(2), sc, compute_xi=False)
    assert lost.status.startswith("tracking lost at t = ") and not lost.ok
    assert lost.t.size < res.t.size


@pytest.mark.parametrize("e0", [0.0, 0.05])
def test_tracking_bound_floor_and_initial_error(printed, e0):
    """A reference that holds still (peak excursion 0): the bound is the 0.1 rad floor, or
    10 × the initial error where that is larger (e0 = 0.05 on joint 1 → 0.5 rad); the printed
    G1 = −5 N·m pulls joint 1 away under the destabilizing law, and the run stops as tracking
    lost just past the bound it names."""
    import dataclasses

    sc = scenarios.nominal_scenario(printed, duration=5.0, torque_limit=5.0, dt=1e-3)
    q_r = np.array([0.3, -0.2])
    sc = dataclasses.replace(sc, reference=Constant(q_r))
    x0 = np.concatenate([q_r + [e0, 0.0], np.zeros(2), q_r + [e0, 0.0], np.zeros(2)])
    x0[4:6] += printed.gravity(x0[:2]) / printed.K  # the springs hold the link at rest
    res = simulate(printed, PositiveFeedback(2), sc, compute_xi=False, x0=x0)
    expect = [max(0.1, 10 * e0), 0.1]
    np.testing.assert_allclose(res.meta["tracking_bound"], expect, rtol=0, atol=1e-15)
    m = re.search(r"joint (joint[12]), \|e\| = ([0-9.e+-]+) rad \(bound ([0-9.e+-]+) rad\)", res.status)
    assert res.status.startswith("tracking lost") and m, res.status
    j = int(m[1][-1]) - 1
    # the status prints 3 significant digits
    assert float(m[3]) == pytest.approx(expect[j], rel=1e-3) and float(m[2]) >= expect[j] * (1 - 5e-3)
    # every kept sample is within the bound, and the last one is near it (the loop stopped at
    # the first sample past it: |e| grows by at most |ė| dt per sample)
    err = np.abs(res.error)
    assert np.all(err <= np.array(expect)) and err[-1, j] > 0.9 * expect[j]


def test_tracking_lost_under_saturation_with_a_finite_state(printed):
    """τ saturated at 5 N·m keeps the state finite while the error grows: "tracking lost", the
    joint, |e| and the bound named; the samples before are kept."""
    sc = scenarios.nominal_scenario(printed, duration=5.0, torque_limit=5.0, dt=1e-3)
    res = simulate(printed, PositiveFeedback(2), sc, compute_xi=False)
    m = re.fullmatch(r"tracking lost at t = ([0-9.]+) s: joint (joint[12]), \|e\| = ([0-9.e+-]+) rad "
                     r"\(bound ([0-9.e+-]+) rad\); kept the (\d+) samples logged before", res.status)
    assert m, res.status
    t_lost, joint, e, bound = float(m[1]), m[2], float(m[3]), float(m[4])
    assert not res.ok and np.all(np.isfinite(res.q))
    # the automatic bound: 10 × the reference's peak excursion (sin t: 1 rad on [0, 5] s, joint 2
    # 0.5 sin t + 0.5 sin 1.5t: its peak over the sampled grid), floor 0.1 rad
    j = int(joint[-1]) - 1
    tt = np.arange(5000) * 1e-3
    q_r = sc.reference(tt)
    assert bound == pytest.approx(10 * np.abs(q_r[:, j] - q_r[0, j]).max(), rel=1e-3)
    assert e > bound and res.meta["tracking_bound"][j] == pytest.approx(bound, rel=1e-3)
    assert res.t.size == int(m[5]) == round(t_lost / 1e-3)
    assert np.all(np.abs(res.error) <= np.array(res.meta["tracking_bound"]))  # kept samples within
    # an explicit bound, and None disables the check
    tight = simulate(printed, PositiveFeedback(2), sc, compute_xi=False, tracking_bound=0.5)
    assert tight.status.startswith("tracking lost") and tight.t.size < res.t.size
    free = simulate(printed, PositiveFeedback(2), sc, compute_xi=False, tracking_bound=None)
    assert free.t.size > res.t.size


# ----------------------------------------------------------------------------------------------
# logging, files


def test_log_every_and_chunking_keep_the_same_samples(printed):
    sc = scenarios.paper_scenario(printed, duration=0.8)
    c = ctl.CSMC.from_bandwidth(2)
    full = simulate(printed, c, sc, noise_std=1e-6, seed=3, chunk=1000)
    dec = simulate(printed, c, sc, noise_std=1e-6, seed=3, log_every=7, chunk=333)
    # one chunk: no helper thread sampling the next chunk's signals (and noise) ahead
    one = simulate(printed, c, sc, noise_std=1e-6, seed=3, chunk=8000)
    for key in ("q", "theta", "tau", "estimates"):
        np.testing.assert_array_equal(getattr(one, key), getattr(full, key), err_msg=key)
    assert dec.t.size == -(-8000 // 7)
    for key in ("t", "q", "dq", "theta", "dtheta", "tau", "tau_cmd", "estimates", "S", "tau_v", "ref"):
        np.testing.assert_array_equal(getattr(dec, key), getattr(full, key)[::7], err_msg=key)
    np.testing.assert_allclose(dec.xi, full.xi[::7], rtol=1e-12, atol=1e-9)
    # IAE from the decimated log agrees with the full-rate one within the rectangle bound ½ Δ L max|ė|
    de = np.abs(full.ref[:, 1] - full.dq).max(axis=0)
    a, b = np.array(mt.metrics(full)["iae"]), np.array(mt.metrics(dec)["iae"])
    L = 0.8
    assert np.all(np.abs(a - b) <= 0.5 * 7e-4 * L * de * 1.5)


def test_npz_round_trip(printed, tmp_path):
    res = simulate(printed, ctl.CSMC.from_bandwidth(2), scenarios.paper_scenario(printed, duration=0.2),
                   log_every=4)
    path = res.to_npz(tmp_path / "sub" / "r.npz")
    assert sorted(os.listdir(path.parent)) == ["r.npz"]  # no temp file left behind
    back = SimulationResult.from_npz(path)
    for key in SimulationResult._ARRAYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(res, key), err_msg=key)
    assert back.joint_names == res.joint_names and back.status == res.status
    assert back.meta == json.loads(json.dumps(res.meta, default=str))


def test_to_pandas(printed):
    pd = pytest.importorskip("pandas")  # optional, not a dependency
    res = simulate(printed, ctl.CSMC.from_bandwidth(2), scenarios.paper_scenario(printed, duration=0.2),
                   log_every=4)
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and df.shape[0] == res.t.size
    np.testing.assert_array_equal(df.index.to_numpy(), res.t)
    np.testing.assert_array_equal(df["e[joint1]"].to_numpy(), res.error[:, 0])


def test_duration_must_be_a_multiple_of_dt(printed):
    with pytest.raises(ValueError, match="multiple of dt"):
        simulate(printed, ctl.CSMC.from_bandwidth(2), scenarios.nominal_scenario(printed, duration=1.0),
                 duration=0.00015)


# ----------------------------------------------------------------------------------------------
# observer discretization


def test_observer_discretizations_in_closed_loop(printed):
    sc = scenarios.paper_scenario(printed, duration=3.0)
    c = ctl.CSMC.from_bandwidth(2)
    e, xi, l1 = {}, {}, {}
    for disc in ("zoh", "euler", "matched"):
        res = simulate(printed, c, sc, observer=c.make_observer(2, 1e-4, disc), log_every=5)
        assert res.ok and res.meta["observer"]["discretization"] == disc
        e[disc] = _last_second(res)
        xi[disc] = mt.estimate_error(res, 1.0, 3.0)["rms_rel"]
        l1[disc] = mt.estimate_error(res, 1.0, 3.0, "Lambda1")["rms_rel"]
    # measured (printed plant, paper scenario, [2, 3) s), max|e| [rad]:
    #   matched [1.4e-5, 4.1e-5] < euler [2.7e-5, 6.5e-5] ≪ zoh [2.8e-3, 3.5e-3]
    # ξ̂0 RMS/max|ξ| on [1, 3): matched [1.07, 1.01] % ≈ euler [1.07, 1.03] % < zoh [2.2, 1.2] %
    # Λ̂1 RMS/max|q̇|: matched [4.8e-6, 1.4e-5] < euler [4.3e-5, 5.5e-5] < zoh [5.8e-5, 6.3e-5]
    assert np.all(e["matched"] < e["euler"]) and np.all(e["euler"] < e["zoh"] / 10)
    assert np.all(np.maximum(xi["matched"], xi["euler"]) < xi["zoh"]) and np.all(xi["zoh"] < 0.03)
    assert np.all(l1["matched"] < l1["euler"]) and np.all(l1["euler"] < l1["zoh"])


# ----------------------------------------------------------------------------------------------
# model compensation (beyond the paper)


@pytest.fixture(scope="module")
def stiff_ur5():
    """UR5 with K = 1000 N·m/rad, J = 1 kg·m², B = 1 N·m·s/rad: elastic modes up to ≈ 250 rad/s."""
    return flexjoint.load("ur5", **UR5_SPRING)


def test_model_compensation_tracks_where_the_plain_law_is_lost(stiff_ur5):
    """Nominal scenario (amplitude 0.3 rad, exact model, no disturbance, no torque limit), CSMC
    m = 5, ω_c = 15, ω_o = 200 rad/s: below the fastest elastic mode, so the plain GPIO cannot
    follow ξ ∋ −α0Γ (terms ω_e² q̈); with Γ̂ removed it only has the estimation residual."""
    sc = scenarios.nominal_scenario(stiff_ur5, amplitude=0.3, duration=2.0, torque_limit=None)
    comp = simulate(stiff_ur5, ctl.CSMC.from_bandwidth(6, omega_c=15.0, omega_o=200.0,
                                                       compensation="model"), sc, log_every=10)
    plain = simulate(stiff_ur5, ctl.CSMC.from_bandwidth(6, omega_c=15.0, omega_o=200.0), sc,
                     log_every=10, compute_xi=False)
    assert comp.ok, comp.status
    assert not plain.ok and plain.status.startswith("tracking lost")
    assert np.all(_last_second(comp) < 1e-3)  # measured: max 3.8e-4 rad (wrist 3)
    assert comp.meta["compensation"] == "model"


def test_model_compensation_leaves_the_observer_almost_nothing_to_estimate(stiff_ur5):
    """Exact model, no disturbance: the GPIO estimates ξ + α0Γ̂ = α0(Γ̂ − Γ), which vanishes with
    the estimation errors of Λ̂1…Λ̂3; the plain law's ξ̂0 carries all of −α0Γ. ω_o = 500 rad/s,
    where both track (measured on [1, 2) s: max|ξ̂0| ≤ 1.6 rad/s⁴ against max|ξ| up to 3.3e4)."""
    sc = scenarios.nominal_scenario(stiff_ur5, amplitude=0.3, duration=2.0, torque_limit=None)
    runs = {comp: simulate(stiff_ur5, ctl.CSMC.from_bandwidth(6, omega_c=15.0, omega_o=500.0,
                                                              compensation=comp), sc, log_every=10)
            for comp in ("model", None)}
    for r in runs.values():
        assert r.ok, r.status
    m = runs["model"].t >= 1.0
    xi = np.abs(runs["model"].xi[m]).max(axis=0)
    assert np.all(np.abs(runs["model"].xi_hat[m]).max(axis=0) < 1e-3 * xi)
    # without compensation ξ̂0 follows the whole ξ (within 1 %)
    np.testing.assert_allclose(np.abs(runs[None].xi_hat[m]).max(axis=0),
                               np.abs(runs[None].xi[m]).max(axis=0), rtol=0.01)


# ----------------------------------------------------------------------------------------------
# argument validation and result files


@pytest.mark.parametrize("kw, argument", [
    ({"noise_std": -1e-3}, "noise_std"), ({"noise_std": float("nan")}, "noise_std"),
    ({"quantization": -1.0}, "quantization"), ({"quantization": float("inf")}, "quantization"),
    ({"log_every": 2.5}, "log_every"), ({"substeps": 2.5}, "substeps"), ({"log_every": 0}, "log_every"),
    ({"substeps": True}, "substeps"), ({"x0": np.zeros(7)}, "x0"), ({"x0": [np.nan] * 8}, "x0"),
    ({"duration": 1e8}, "duration"), ({"tracking_bound": -1.0}, "tracking_bound"),
    ({"tracking_bound": "loose"}, "tracking_bound"), ({"on_divergence": "ignore"}, "on_divergence"),
    ({"state_bound": 0.0}, "state_bound"), ({"chunk": 0}, "chunk"), ({"start": "moving"}, "start"),
])
def test_invalid_arguments_are_named(printed, kw, argument):
    from flexjoint.errors import InvalidArgument

    sc = scenarios.nominal_scenario(printed, duration=0.01)
    with pytest.raises(InvalidArgument, match=f"^{argument}: ") as info:
        simulate(printed, ctl.CSMC.from_bandwidth(2), sc, **kw)
    assert info.value.argument == argument
    if argument == "duration":
        assert "GB" in str(info.value) and "log_every" in str(info.value)  # says why and the fix


def test_wrong_kinds_of_robot_and_controller(printed):
    from flexjoint.errors import InvalidArgumentType

    sc = scenarios.nominal_scenario(printed, duration=0.01)
    with pytest.raises(InvalidArgumentType, match=r"robot: .*flexjoint\.load\('ur5'\)"):
        simulate("ur5", ctl.CSMC.from_bandwidth(2), sc)
    with pytest.raises(InvalidArgumentType, match=r"controller: is None.*CSMC\.from_bandwidth\(2\)"):
        simulate(printed, None, sc)
    with pytest.raises(InvalidArgumentType, match="scenario"):
        simulate(printed, ctl.CSMC.from_bandwidth(2), "paper")


@pytest.fixture(scope="module")
def small_npz(printed, tmp_path_factory):
    res = simulate(printed, ctl.CSMC.from_bandwidth(2), scenarios.nominal_scenario(printed, duration=0.02))
    return res, res.to_npz(tmp_path_factory.mktemp("npz") / "r.npz")


def test_npz_keeps_the_torque_variation(small_npz):
    res, path = small_npz
    back = SimulationResult.from_npz(path)
    np.testing.assert_array_equal(back.torque_variation, res.torque_variation)
    np.testing.assert_array_equal(back.torque_variation_end, res.torque_variation_end)
    np.testing.assert_array_equal(mt.chattering(back), mt.chattering(res))


def test_from_npz_bad_files_raise_result_file_error(small_npz, tmp_path):
    from flexjoint.errors import ResultFileError

    _, good = small_npz
    data = good.read_bytes()
    cases = {
        "empty.npz": b"",
        "truncated.npz": data[: len(data) // 2],
        "text.npz": b"not a zip file at all\n" * 10,
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    np.save(tmp_path / "single.npy", np.zeros(3))
    with np.load(good) as f:
        arrays = {k: f[k] for k in f.files}
    np.savez(tmp_path / "inconsistent.npz", **{**arrays, "tau": arrays["tau"][:-1]})
    np.savez(tmp_path / "objects.npz", **{**arrays, "meta": np.array([{"a": 1}], dtype=object)})
    np.savez(tmp_path / "badmeta.npz", **{**arrays, "meta": np.array("{not json")})
    for name in (*cases, "foreign.npz", "single.npy", "inconsistent.npz", "objects.npz",
                 "badmeta.npz", "missing.npz"):
        path = tmp_path / name
        with pytest.raises(ResultFileError) as info:
            SimulationResult.from_npz(path)
        msg = str(info.value)
        assert str(path) in msg, msg
        assert "pickled" not in msg and "BadZipFile" not in msg.replace("(BadZipFile)", ""), msg


_ALLOC_SCRIPT = r"""
import numpy as np
from numba.core.runtime import rtsys
import flexjoint
from flexjoint import controllers as ctl, scenarios
from flexjoint.simulate import drivers, loop, prepare, structures

robot = flexjoint.load()
sc = scenarios.paper_scenario(robot, duration=0.1)
opts = prepare._options(1, 1, 0.0, 0.0, 1e6, "auto", "stop", 1000, False, False)
run = prepare._prepare(robot, ctl.CSMC.from_bandwidth(2), sc, None, None, None, None, "rest", 0,
                       opts)
grid = drivers._grid(run, 1000)
# the body over no period first: it compiles (or loads) the body and starts numba's runtime,
# whose statistics are read below (nothing before it ran compiled code: the workspace is NumPy's)
loop._run_periods(run.model, run.state, run.log, grid, run.ws, np.int64(0), np.int64(0), np.int64(loop.PH_ALL))
counts = []
for periods in (1, 10, 1000):  # the loop itself, all phases, from period 0 of the chunk
    run.state.counters[structures.C_PERIOD] = 0
    run.state.counters[structures.C_ROW] = 0
    a0 = rtsys.get_allocation_stats().alloc
    status = loop._run_periods(run.model, run.state, run.log, grid, run.ws, np.int64(0),
                               np.int64(periods), np.int64(loop.PH_ALL))
    counts.append(rtsys.get_allocation_stats().alloc - a0)
    assert status == structures.ST_OK, status
print(*counts)
"""


@pytest.mark.slow  # a subprocess that compiles the loop again with allocation statistics on
def test_the_loop_allocates_nothing_per_period():
    """The loop's own period (:func:`flexjoint.simulate.loop._run_periods`, every phase: measure,
    CRBA + Cholesky of M0, CSMC command through α0⁻¹, saturation, variation, α0 τ, logging, CSMC
    update, GPIO sample, the plant's RK4, state check): the heap allocations of a call do not grow
    with the number of periods (NRT statistics; the constant is the boxing of the arguments)."""
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", _ALLOC_SCRIPT], capture_output=True, text=True,
                         env=env, timeout=900, check=True).stdout.split()
    one, ten, thousand = (int(v) for v in out[-3:])
    assert ten > 0  # the statistics are on: boxing the structures' arrays allocates per call
    assert thousand == ten and one <= ten  # no growth with the number of periods


def test_a_nan_command_is_a_divergence_not_a_saturated_torque(printed):
    """A law that returns NaN from t = 0.05 s: with a torque limit the NaN must not be clipped to
    −τ_max (which would look like a healthy saturated run), and the post-run ξ and the metrics
    must come back for the finite rows instead of raising."""
    base = ctl.CSMC.from_bandwidth(2)

    class NaNLaw(ctl.Controller):
        observer_gains = base.observer_gains

        def compute(self, t, y, ref_jets, z, alpha0, state, **kw):
            return np.full(2, np.nan) if t >= 0.05 else np.zeros(2)

    from flexjoint import metrics as mt

    for limit in (100.0, None):
        sc = scenarios.nominal_scenario(printed, duration=0.1, dt=1e-3, torque_limit=limit)
        res = simulate(printed, NaNLaw(), sc, progress=False)
        assert res.status.startswith("diverged at t = 0.05"), res.status
        assert np.isnan(res.tau[-1]).all() and np.isfinite(res.xi[:-1]).all()
        m = mt.metrics(res)
        assert m["ok"] is False and m["iae"] is not None


@pytest.mark.parametrize("kw", [{"log_every": 10}, {"log_every": 7, "chunk": 1234},
                                {"log_every": 1, "chunk": 999}, {"log_every": 3, "tracking_bound": 2e-5}])
def test_the_logged_reference_is_the_scenario_at_the_logged_times(printed, kw):
    """``res.ref`` is kept from the chunks' grids (the rows the loop read at the logged periods),
    not sampled again: it must be the scenario's jets at ``res.t`` bit for bit (signs of zero
    included), for any chunking and log interval and for a run that stops inside a chunk."""
    sc = scenarios.paper_scenario(printed, duration=1.0)
    res = simulate(printed, ctl.CSMC.from_bandwidth(2), sc, progress=False, compute_xi=False, **kw)
    if "tracking_bound" in kw:
        assert res.status.startswith("tracking lost") and 0 < res.t.size < 1000
    again = np.moveaxis(sc.sample(res.t, printed, plant=False).reference_jets, 0, 1)
    assert res.ref.shape == again.shape == (res.t.size, 5, 2)
    np.testing.assert_array_equal(res.ref, again)
    np.testing.assert_array_equal(np.signbit(res.ref), np.signbit(again))


@pytest.mark.parametrize("name", ["paper-printed", "two-link"])
def test_the_periods_written_out_steps_are_the_kernels(name):
    """The period writes its measurement, its factor and its dense α0⁻¹ product out (inlined
    helpers kept reference counts): one period of ``PH_BEGIN | PH_COMMAND`` must leave the
    Cholesky factor of M0(y) that ``_kernels.alpha0_factor_into`` computes and the command
    ``_kernels.alpha0_inv_mul_into`` gives for the law's v, bit for bit."""
    from flexjoint import _kernels as K
    from flexjoint.simulate import drivers, loop, prepare

    robot = flexjoint.load(name)
    sc = scenarios.paper_scenario(robot, duration=0.1)
    opts = prepare._options(1, 1, 0.0, 0.0, 1e6, "auto", "stop", 1000, False, False)
    run = prepare._prepare(robot, ctl.CSMC.from_bandwidth(2), sc, None, None, None, None, "rest", 0,
                           opts)
    grid = drivers._grid(run, 1000)
    body = loop.body_for(run.model)
    status = body(run.model, run.state, run.log, grid, run.ws, np.int64(0), np.int64(1),
                  np.int64(loop.PH_BEGIN | loop.PH_COMMAND))
    assert status == 0
    ws, m = run.ws, run.model
    np.testing.assert_array_equal(ws.y, run.state.x[:2] + grid.noise[0])
    L = np.empty_like(ws.chol)
    assert K.alpha0_factor_into(m.nominal, ws.y.copy(), ws.ones.copy(), K.aba_workspace(2), L)
    np.testing.assert_array_equal(ws.chol, L)
    cmd = np.empty(2)
    K.alpha0_inv_mul_into(L, m.K0, m.J0, ws.v.copy(), cmd)
    np.testing.assert_array_equal(ws.tau_cmd, cmd)


def test_the_phases_without_the_period_end_never_log_past_the_log():
    """A caller of the loop's phases that runs PH_APPLY but not PH_END keeps the period counter,
    so every period is a logged one: the rows stop at the log's end (the compiled code has no
    bounds checks; before the bound this wrote past it)."""
    from flexjoint.simulate import drivers, loop, prepare, structures

    robot = flexjoint.load("paper-printed")
    sc = scenarios.paper_scenario(robot, duration=0.01)
    opts = prepare._options(1, 10, 0.0, 0.0, np.inf, None, "stop", 100, False, False)
    run = prepare._prepare(robot, ctl.CSMC.from_bandwidth(2), sc, None, None, None, None, "rest", 0,
                           opts)
    rows = run.log.t.shape[0]
    grid = drivers._grid(run, 100)
    assert rows < 100  # the log holds every 10th of the 100 periods (and the end)
    body = loop.body_for(run.model)
    args = (run.model, run.state, run.log, grid, run.ws)
    body(*args, np.int64(0), np.int64(1), np.int64(loop.PH_BEGIN))
    status = body(*args, np.int64(0), np.int64(100),
                  np.int64(loop.PH_COMMAND | loop.PH_APPLY | loop.PH_UPDATE))
    assert status == structures.ST_OK
    assert run.state.counters[structures.C_PERIOD] == 0  # no PH_END: period 0 throughout
    assert run.state.counters[structures.C_ROW] == rows  # every row written once, none past
