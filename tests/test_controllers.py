"""Tracking laws: eq. (13) against an independent formula, S = −τ_v, anti-windup, BLSMC → SMC."""

import math

import numpy as np
import pytest

from flexjoint.controllers import (
    ADRC, BLSMC, CSMC, LAW_ADRC, LAW_BLSMC, LAW_CSMC, LAW_PYTHON, LAW_SMC, N_PARAMS, P_ANTI_WINDUP, P_C0,
    P_COMPENSATION, P_ETA, P_LAMBDA, P_PHI, SMC, Controller, chattering_index, law_command,
    law_state_update, law_update, law_virtual_input,
)
from flexjoint.errors import InvalidArgument
from flexjoint.gains import ControllerGains, ObserverGains

EPS = np.finfo(float).eps
ALPHA = np.array([[20.0, 3.0], [2.0, 30.0]])  # a coupled α, as M0⁻¹ K0 J0⁻¹ is


def random_inputs(rng, m=5):
    return (rng.normal(size=2), rng.normal(size=(5, 2)) * 3, rng.normal(size=(2, m + 4)), ALPHA)


def test_command_matches_eq13_written_independently():
    rng = np.random.default_rng(0)
    H = ControllerGains.from_bandwidth(9.0, 2).H
    ctrl = CSMC.from_bandwidth(2)
    for _ in range(20):
        y, ref, z, a0 = random_inputs(rng)
        state = rng.normal(size=(1, 2))
        tau_eq = ref[4] + sum(H[i] * (ref[i] - z[:, i]) for i in (1, 2, 3)) + H[0] * (ref[0] - y) - z[:, 4]
        want = np.linalg.solve(a0, tau_eq + state[0])
        np.testing.assert_allclose(ctrl.compute(0.0, y, ref, z, a0, state), want, rtol=1e-12)
        np.testing.assert_allclose(ADRC(ctrl.H, ctrl.observer_gains).compute(0.0, y, ref, z, a0, state),
                                   np.linalg.solve(a0, tau_eq), rtol=1e-12)


def test_sliding_variable_is_minus_tau_v_when_unsaturated():
    """Eq. (14): with the applied torque equal to the command, S = −τ_v up to solve rounding."""
    rng = np.random.default_rng(1)
    ctrl = CSMC.from_bandwidth(2)
    for _ in range(50):
        y, ref, z, a0 = random_inputs(rng)
        state = rng.normal(size=(1, 2)) * 10
        tau = ctrl.compute(0.0, y, ref, z, a0, state)
        S = ctrl.sliding_variable(y, ref, z, a0, tau)
        v = np.abs(a0 @ np.abs(tau)).max() + np.abs(state).max()
        assert np.all(np.abs(S + state[0]) <= 10 * np.linalg.cond(a0) * EPS * v)
        # saturated: S differs from −τ_v by exactly α0 (τ − τ_applied)
        tau_a = np.clip(tau, -0.1, 0.1)
        np.testing.assert_allclose(ctrl.sliding_variable(y, ref, z, a0, tau_a) + state[0], a0 @ (tau - tau_a),
                                   atol=1e-9 * v)


def test_csmc_update_rule_and_anti_windup():
    ctrl = CSMC.from_bandwidth(1, lam=2500.0)
    aw = CSMC.from_bandwidth(1, lam=2500.0, anti_windup="clamp")
    y, ref, z, a0 = np.zeros(1), np.zeros((5, 1)), np.zeros((1, 9)), np.eye(1) * 20
    ref[4] = 100.0  # τ_eq = 100 rad/s⁴ → τ = 5 N·m
    dt = 1e-4
    for c in (ctrl, aw):  # unsaturated: S = −τ_v; τ_v = 0.3 → τ_v − λ dt
        st = np.array([[0.3]])
        tau = c.compute(0, y, ref, z, a0, st)
        np.testing.assert_allclose(c.update(0, y, ref, z, a0, tau, tau, st, dt), [[0.3 - 2500 * dt]])
    st = np.zeros((1, 1))
    tau = ctrl.compute(0, y, ref, z, a0, st)
    tau_a = np.minimum(tau, 1.0)  # saturated from above: S = 100 − 20 > 0 pushes further up
    assert ctrl.update(0, y, ref, z, a0, tau, tau_a, st, dt)[0, 0] == pytest.approx(2500 * dt)
    assert aw.update(0, y, ref, z, a0, tau, tau_a, st, dt)[0, 0] == 0.0  # frozen
    st = np.array([[50.0]])  # saturated by a wound-up τ_v, S = τ_eq − α0 τ_a = 1 − 2 < 0: may unwind
    ref2 = ref.copy(); ref2[4] = 1.0
    tau = aw.compute(0, y, ref2, z, a0, st)
    assert aw.update(0, y, ref2, z, a0, tau, np.minimum(tau, 0.1), st, dt)[0, 0] == pytest.approx(50 - 2500 * dt)


def closed_loop(ctrl, tau_max=np.inf, T=2.0, dt=1e-3, alpha=ALPHA):
    """Plant: the chain Λ⁗ = α τ + ξ(t) per joint (ξ held over the sample), sampled exactly."""
    obs = ctrl.make_observer(2, dt)
    Phi = sum(np.eye(4, k=k) * dt**k / math.factorial(k) for k in range(4))
    Gam = np.array([dt**4 / 24, dt**3 / 6, dt**2 / 2, dt])
    x = np.zeros((4, 2))
    z = obs.initial_state(x[0])
    state = ctrl.reset(2)
    log = {"e": [], "tau": [], "tau_v": [], "S": []}
    for k in range(int(round(T / dt))):
        t = k * dt
        ref = np.array([[math.sin(t + p * math.pi / 2) for _ in range(2)] for p in range(5)])
        y = x[0].copy()
        tau = ctrl.compute(t, y, ref, z, alpha, state)
        tau_a = np.clip(tau, -tau_max, tau_max)
        if isinstance(ctrl, CSMC):
            log["S"].append(ctrl.sliding_variable(y, ref, z, alpha, tau_a))
            log["tau_v"].append(state[0].copy())
        state = ctrl.update(t, y, ref, z, alpha, tau, tau_a, state, dt)
        u = alpha @ tau_a
        z = obs.step(z, u, y)
        xi = np.array([5.0 * math.sin(2 * t), -3.0 + t])
        x = Phi @ x + np.outer(Gam, u + xi)
        log["e"].append(ref[0] - y)
        log["tau"].append(tau_a)
    return {k: np.array(v) for k, v in log.items()}


def test_csmc_tracks_and_s_equals_minus_tau_v_in_closed_loop():
    ctrl = CSMC.from_bandwidth(2)
    log = closed_loop(ctrl)
    assert np.abs(log["e"][-500:]).max() < 1e-3
    np.testing.assert_allclose(log["S"], -log["tau_v"], atol=1e-9)
    # τ_v reaches 0 and stays within one switching step of it (λ dt = 2.5)
    assert np.abs(log["tau_v"][-500:]).max() <= 2500 * 1e-3 + 1e-9


def test_anti_windup_changes_behaviour_only_under_saturation():
    free = closed_loop(CSMC.from_bandwidth(2))
    free_aw = closed_loop(CSMC.from_bandwidth(2, anti_windup="clamp"))
    np.testing.assert_array_equal(free["tau"], free_aw["tau"])  # never saturated: identical
    sat = closed_loop(CSMC.from_bandwidth(2), tau_max=2.0)
    sat_aw = closed_loop(CSMC.from_bandwidth(2, anti_windup="clamp"), tau_max=2.0)
    assert np.abs(free["tau"]).max() > 2.0  # the limit does bind
    assert np.abs(sat["tau_v"]).max() > 5 * np.abs(sat_aw["tau_v"]).max()  # windup vs clamp
    assert not np.array_equal(sat["tau"], sat_aw["tau"])


def test_blsmc_tends_to_smc():
    rng = np.random.default_rng(3)
    smc = SMC.from_bandwidth(2, eta=10.0)
    for _ in range(20):
        y, ref, z, a0 = random_inputs(rng)
        st = np.zeros((1, 2))
        tiny = BLSMC.from_bandwidth(2, eta=10.0, phi=1e-12)
        np.testing.assert_allclose(tiny.compute(0, y, ref, z, a0, st), smc.compute(0, y, ref, z, a0, st), rtol=1e-14)
    base = closed_loop(SMC.from_bandwidth(2), T=1.0)
    gaps = [np.abs(closed_loop(BLSMC.from_bandwidth(2, phi=phi), T=1.0)["e"] - base["e"]).max() for phi in (1.0, 0.1, 0.01)]
    assert gaps[0] > gaps[1] > gaps[2]
    # the boundary layer removes the chattering of the switching term
    t = np.arange(base["tau"].shape[0]) * 1e-3
    bl = closed_loop(BLSMC.from_bandwidth(2), T=1.0)
    assert np.all(chattering_index(t, bl["tau"]) < chattering_index(t, base["tau"]))


def test_params_layout_and_codes():
    c = CSMC.from_bandwidth(2, lam=[100.0, 200.0], anti_windup="clamp")
    p = c.params
    assert p.shape == (N_PARAMS, 2) and p.dtype == np.float64
    np.testing.assert_array_equal(p[:4], ControllerGains.from_bandwidth(9.0, 2).H)
    assert list(p[P_LAMBDA]) == [100.0, 200.0] and list(p[P_ANTI_WINDUP]) == [1.0, 1.0]
    b = BLSMC.from_bandwidth(2, omega_c=10.0, eta=3.0, phi=0.2)
    np.testing.assert_array_equal(b.params[P_C0:P_C0 + 3, 0], [1000.0, 300.0, 30.0])  # (s + 10)^3
    assert b.params[P_ETA, 0] == 3.0 and b.params[P_PHI, 1] == 0.2
    assert [k.law_code for k in (ADRC.from_bandwidth(2), c, SMC.from_bandwidth(2), b)] == [LAW_ADRC, LAW_CSMC, LAW_SMC, LAW_BLSMC]
    assert ADRC.from_bandwidth(2).observer_gains.m == 1 and c.observer_gains.m == 5
    assert c.make_observer(2, 1e-4).Ad.shape == (2, 9, 9)
    assert list(c.params[P_COMPENSATION]) == [0.0, 0.0]
    assert list(CSMC.from_bandwidth(2, compensation="model").params[P_COMPENSATION]) == [1.0, 1.0]


def test_user_controller_interface():
    class PD(Controller):
        def __init__(self):
            self.observer_gains = ObserverGains.from_bandwidth(1, 40.0, 2)

        def compute(self, t, y, ref_jets, z, alpha0, state):
            return 10 * (ref_jets[0] - y) - 2 * z[:, 1]

    pd = PD()
    assert pd.law_code == LAW_PYTHON and pd.params.shape == (N_PARAMS, 2)
    st = pd.reset(2)
    np.testing.assert_allclose(pd(0.0, np.zeros(2), np.ones((5, 2)), np.zeros((2, 5)), np.eye(2), st), [10, 10])
    assert pd.update(0, None, None, None, None, None, None, st, 1e-4) is st


def test_rejections():
    with pytest.raises(ValueError, match="H: joint 0"):
        CSMC(ControllerGains.from_coefficients([1.0, -1.0, 1.0, 1.0]), ObserverGains.from_bandwidth(5, 40.0, 1))
    with pytest.raises(ValueError, match="c: joint 1"):
        SMC(ControllerGains.from_bandwidth(9.0, 2), ObserverGains.from_bandwidth(5, 40.0, 2), c=[[6, 1], [11, -1], [6, 1]])
    with pytest.raises(ValueError, match="anti_windup"):
        CSMC.from_bandwidth(2, anti_windup="back-calculation")
    with pytest.raises(ValueError, match="lam"):
        CSMC.from_bandwidth(2, lam=0.0)
    with pytest.raises(ValueError, match="ref_jets"):
        CSMC.from_bandwidth(2).compute(0, np.zeros(2), np.zeros((4, 2)), np.zeros((2, 9)), np.eye(2), np.zeros((1, 2)))


def test_chattering_index():
    t = np.linspace(0.0, 2.0, 20001)
    tau = np.column_stack((3.0 * np.sin(2 * np.pi * 5 * t), np.ones_like(t)))
    np.testing.assert_allclose(chattering_index(t, tau), [4 * 3.0 * 5, 0.0], rtol=1e-6)
    with pytest.raises(ValueError, match="increasing"):
        chattering_index(t[::-1], tau)


def test_virtual_input_and_state_update_are_the_matrix_form_without_allocation():
    """The allocation-free kernels the loop calls equal the matrix-form API: α0 τ = v, and the
    update from u = α0 τ_a equals law_update (same arithmetic, bit for bit)."""
    rng = np.random.default_rng(5)
    for cls in (CSMC, ADRC, SMC, BLSMC):
        c = cls.from_bandwidth(2)
        for _ in range(10):
            y, ref, z, a0 = random_inputs(rng)
            st = rng.normal(size=(1, 2))
            v = np.empty(2)
            law_virtual_input(c.law_code, c.params, y, ref, z, st, v)
            tau = law_command(c.law_code, c.params, y, ref, z, a0, st)
            # solve rounding: cond(α0) · eps relative to |v|
            np.testing.assert_allclose(a0 @ tau, v, rtol=0, atol=10 * np.linalg.cond(a0) * EPS * np.abs(v).max())
            tau_a = np.clip(tau, -0.05, 0.05)
            s1, s2 = st.copy(), st.copy()
            law_update(c.law_code, c.params, 1e-4, y, ref, z, a0, tau, tau_a, s1)
            law_state_update(c.law_code, c.params, 1e-4, y, ref, z, a0 @ tau_a, tau, tau_a, s2)
            np.testing.assert_array_equal(s1, s2)


def test_model_compensation_in_the_python_api():
    """τ = α0⁻¹(τ_eq + τ_v) + Γ̂; S and the update use u = α0(τ_a − Γ̂)."""
    rng = np.random.default_rng(7)
    plain, comp = CSMC.from_bandwidth(2), CSMC.from_bandwidth(2, compensation="model")
    assert comp.compensation == "model" and plain.compensation is None
    assert ADRC.from_bandwidth(2, compensation="model").compensation == "model"
    y, ref, z, a0 = random_inputs(rng)
    st = rng.normal(size=(1, 2))
    g = np.array([3.0, -1.5])
    np.testing.assert_allclose(comp.compute(0, y, ref, z, a0, st, gamma_hat=g),
                               plain.compute(0, y, ref, z, a0, st) + g, rtol=1e-14)
    tau = comp.compute(0, y, ref, z, a0, st, gamma_hat=g)
    np.testing.assert_allclose(comp.sliding_variable(y, ref, z, a0, tau, gamma_hat=g),
                               plain.sliding_variable(y, ref, z, a0, tau - g), rtol=1e-12)
    np.testing.assert_array_equal(comp.update(0, y, ref, z, a0, tau, tau, st, 1e-4, gamma_hat=g),
                                  plain.update(0, y, ref, z, a0, tau - g, tau - g, st, 1e-4))
    with pytest.raises(InvalidArgument, match="gamma_hat"):
        comp.compute(0, y, ref, z, a0, st)
    with pytest.raises(InvalidArgument, match="gamma_hat"):
        comp.compute(0, y, ref, z, a0, st, gamma_hat=np.zeros(3))
    for bad in ("full", "Model", 1):
        with pytest.raises(InvalidArgument, match="compensation"):
            CSMC.from_bandwidth(2, compensation=bad)
        with pytest.raises(InvalidArgument, match="compensation"):
            ADRC.from_bandwidth(2, compensation=bad)
    assert "compensation='model'" in repr(comp)


def test_disturbance_lead_takes_xi_hat_ahead_by_that_fraction_of_the_period():
    """``disturbance_lead = a``: eq. (13)'s ξ̂_0 becomes ξ̂_0 + a·dt·ξ̂_1 (the GPIO's ξ̇ estimate,
    state 5), in the command and in S alike; 0 is the paper's law bit for bit; the kernels read
    the lead in seconds (``params_at``), the controller keeps it in periods."""
    from flexjoint.controllers import P_XI_LEAD, params_at

    rng = np.random.default_rng(4)
    H = ControllerGains.from_bandwidth(9.0, 2).H
    dt = 2e-4
    plain = CSMC.from_bandwidth(2)
    led = CSMC.from_bandwidth(2, disturbance_lead=0.5)
    assert plain.params[P_XI_LEAD].tolist() == [0.0, 0.0]
    assert led.params[P_XI_LEAD].tolist() == [0.5, 0.5]
    np.testing.assert_array_equal(params_at(led.params, dt)[P_XI_LEAD], [1e-4, 1e-4])
    for _ in range(10):
        y, ref, z, a0 = random_inputs(rng)
        state = rng.normal(size=(1, 2))
        xi = z[:, 4] + 0.5 * dt * z[:, 5]
        tau_eq = ref[4] + sum(H[i] * (ref[i] - z[:, i]) for i in (1, 2, 3)) + H[0] * (ref[0] - y) - xi
        np.testing.assert_allclose(led.compute(0.0, y, ref, z, a0, state, dt=dt),
                                   np.linalg.solve(a0, tau_eq + state[0]), rtol=1e-12)
        tau = rng.normal(size=2)
        np.testing.assert_allclose(led.sliding_variable(y, ref, z, a0, tau, dt=dt), tau_eq - a0 @ tau,
                                   rtol=1e-12, atol=1e-12)
        assert np.array_equal(plain.compute(0.0, y, ref, z, a0, state),
                              CSMC.from_bandwidth(2, disturbance_lead=0.0).compute(0.0, y, ref, z, a0, state))
    assert "disturbance_lead=0.5" in repr(led)


def test_disturbance_lead_is_refused_where_it_cannot_work():
    """One line each, naming the argument: a negative or non-finite lead, a lead on the ESO (no ξ̇
    estimate), a command asked without the period the lead is a fraction of."""
    for bad in (-0.5, math.inf, "half"):
        with pytest.raises(InvalidArgument, match="disturbance_lead"):
            CSMC.from_bandwidth(2, disturbance_lead=bad)
    with pytest.raises(InvalidArgument, match="m ≥ 2"):
        ADRC.from_bandwidth(2, disturbance_lead=0.5)  # m = 1: the ESO
    ADRC.from_bandwidth(2, m=2, disturbance_lead=0.5)  # a GPIO of order 2 has ξ̇
    led = CSMC.from_bandwidth(2, disturbance_lead=0.5)
    y, ref, z, a0 = random_inputs(np.random.default_rng(5))
    with pytest.raises(InvalidArgument, match="dt"):
        led.compute(0.0, y, ref, z, a0, np.zeros((1, 2)))


def test_the_gravity_start_is_the_nominal_rest_value_and_its_first_command_holds_the_arm():
    """``observer_start="gravity"``: ξ̂_0 starts at −M_0⁻¹(K_0/J_0 ∘ G_0) at y0 (Pinocchio's CRBA
    and gravity, computed here on their own); on a reference at rest at y0 the law's first
    command is then the gravity torque G_0(y0) itself. ``"zero"`` is the paper's start, and with
    model compensation (Γ̂ holds gravity) the gravity start is zero too."""
    import pinocchio as pin

    import flexjoint

    robot = flexjoint.load("two-link")
    model = robot.links.model
    data = model.createData()
    y0 = np.array([0.4, -0.9])
    M = pin.crba(model, data, y0)
    M = np.triu(M) + np.triu(M, 1).T
    G = pin.computeGeneralizedGravity(model, data, y0)
    plain = CSMC.from_bandwidth(2)
    held = CSMC.from_bandwidth(2, observer_start="gravity")
    obs = held.make_observer(2, 1e-4)
    z0 = held.initial_observer_state(obs, robot, y0)
    np.testing.assert_allclose(z0[:, 4], -np.linalg.solve(M, robot.K / robot.J * G), rtol=1e-12)
    assert np.array_equal(np.delete(z0, 4, axis=1), np.delete(obs.initial_state(y0), 4, axis=1))
    assert np.array_equal(plain.initial_observer_state(obs, robot, y0), obs.initial_state(y0))
    comp = CSMC.from_bandwidth(2, observer_start="gravity", compensation="model")
    assert np.array_equal(comp.initial_observer_state(obs, robot, y0), obs.initial_state(y0))
    ref = np.zeros((5, 2))
    ref[0] = y0  # at rest at y0
    alpha0 = np.linalg.solve(M, np.diag(robot.K / robot.J))
    tau = held.compute(0.0, y0, ref, z0, alpha0, np.zeros((1, 2)))
    np.testing.assert_allclose(tau, G, rtol=1e-12)
    with pytest.raises(InvalidArgument, match="observer_start"):
        CSMC.from_bandwidth(2, observer_start="rest")
