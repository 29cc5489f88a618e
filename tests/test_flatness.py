"""The numeric flatness map against independent computations.

- orders 0 and 1 of the jet RNEA against ``pin.rnea`` and ``pin.computeRNEADerivatives``
  (d/dt ID = ∂ID/∂q q̇ + ∂ID/∂q̇ q̈ + M q⃛, exact);
- order 2 against 4th-order central differences of ``pin.rnea`` in time (error ∝ h⁴);
- the map's θ̇, θ̈ against finite differences of its own θ with time-varying K(t), J(t), s(t)
  (so the rate terms are in);
- round trip ``reverse(forward(jets)) = jets`` and ξ = −α0Γ for an exact model without
  disturbance;
- the plant driven open loop by ``forward(...).tau`` from the consistent initial state follows
  the flat trajectory (two-link and ur5).
"""

from __future__ import annotations

import threading

import numba
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import flexjoint
from flexjoint import _kernels as K
from flexjoint import flatness
from flexjoint.errors import InvalidArgument
from flexjoint.signals import Sinusoids

EPS = np.finfo(float).eps
ERD_SPRING = dict(stiffness=200.0, motor_inertia=0.5, motor_damping=1.0)


def _trajectory(n, seed=0, amp=0.6):
    """q(t) = q0 + Σ a sin(ω t + φ) with analytic derivatives to any order."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-1, 1, n)
    a = rng.uniform(0.2, 1.0, (n, 2)) * amp
    w = rng.uniform(0.5, 2.0, (n, 2))
    ph = rng.uniform(0, 2 * np.pi, (n, 2))
    sig = Sinusoids(a, w, ph, offset=q0)
    return sig


@pytest.fixture(scope="module")
def ur5():
    return flexjoint.load("ur5", **ERD_SPRING)


@pytest.fixture(scope="module")
def panda():
    return flexjoint.load("panda", lock=("panda_finger_joint1", "panda_finger_joint2"),
                          **ERD_SPRING)


@pytest.mark.parametrize("name", ["two-link", "ur5", "panda"])
def test_jets_orders_0_and_1_match_pinocchio(name, ur5, panda):
    robot = {"two-link": None, "ur5": ur5, "panda": panda}[name] or flexjoint.load()
    model = robot.links.model
    data = model.createData()
    km = robot.kernel_model
    n = robot.n
    sig = _trajectory(n, seed=1)
    sj = np.zeros((3, n))
    sj[0] = 1.0
    worst0 = worst1 = 0.0
    for t in np.linspace(0.0, 3.0, 7):
        qj = sig.jets(t, 4)
        ID = K.id_jets(km, qj, sj, True)
        tau = pin.rnea(model, data, qj[0], qj[1], qj[2])
        dq, dv, da = pin.computeRNEADerivatives(model, data, qj[0], qj[1], qj[2])
        da = np.triu(da) + np.triu(da, 1).T
        d_id = dq @ qj[1] + dv @ qj[2] + da @ qj[3]
        worst0 = max(worst0, np.abs(ID[0] - tau).max() / (1 + np.abs(tau).max()))
        worst1 = max(worst1, np.abs(ID[1] - d_id).max() / (1 + np.abs(d_id).max()))
    # both sides are exact: agreement to a few hundred ulps of the magnitudes
    assert worst0 < 1e-13
    assert worst1 < 1e-12


@pytest.mark.parametrize("name", ["two-link", "ur5", "panda"])
def test_jets_order_2_matches_finite_differences_of_rnea(name, ur5, panda):
    robot = {"two-link": None, "ur5": ur5, "panda": panda}[name] or flexjoint.load()
    model = robot.links.model
    data = model.createData()
    n = robot.n
    sig = _trajectory(n, seed=2)
    sj = np.zeros((3, n))
    sj[0] = 1.0

    def f(t):
        j = sig.jets(t, 2)
        return pin.rnea(model, data, j[0], j[1], j[2]).copy()

    for h in (4e-3, 2e-3):
        t0 = 0.7
        fs = [f(t0 + k * h) for k in (-2, -1, 0, 1, 2)]
        d2 = (-fs[0] + 16 * fs[1] - 30 * fs[2] + 16 * fs[3] - fs[4]) / (12 * h * h)
        ID = K.id_jets(robot.kernel_model, sig.jets(t0, 4), sj, True)
        err = np.abs(ID[2] - d2).max()
        scale = np.abs(ID[2]).max() + 1.0
        # truncation h⁴/90 |ID⁽⁶⁾| (|ID⁽⁶⁾| ≲ 10³·scale for ω ≤ 2 rad/s trajectories) plus
        # roundoff 16 eps |ID| / h²
        tol = 1e3 * scale * h**4 / 90 + 64 * np.finfo(float).eps * np.abs(fs[2]).max() / h**2
        assert err < tol, (h, err, tol)


def _time_varying_params(robot):
    n, nb = robot.n, robot.links.n_bodies
    Ks = Sinusoids(np.full((n, 1), 5.0), [0.5], [np.pi / 2], offset=robot.K)  # K + 5 cos 0.5t
    Js = Sinusoids(np.full((n, 1), 0.2), [0.2], offset=robot.J)  # J + 0.2 sin 0.2t
    ss = Sinusoids(np.full((nb, 1), 0.05), [0.5], offset=np.ones(nb))
    return Ks, Js, ss


def _params_at(robot, t, Ks, Js, ss):
    return flatness.FlatParameters(K=Ks.jets(t, 2), J=Js.jets(t, 2), B=robot.B, s=ss.jets(t, 2))


@pytest.mark.parametrize("name", ["two-link", "paper-printed", "ur5"])
def test_rate_terms_match_time_derivative_of_theta(name, ur5):
    """θ̇ and θ̈ of the map equal d/dt θ(t), d²/dt² θ(t) with K(t), J(t), s(t), d1(t) varying."""
    robot = ur5 if name == "ur5" else flexjoint.load(name)
    n = robot.n
    sig = _trajectory(n, seed=3)
    d1 = Sinusoids(np.full((n, 1), 2.0), [3.0], offset=np.ones(n))
    Ks, Js, ss = _time_varying_params(robot)

    def th(t):
        return flatness.forward(robot, sig.jets(t, 4), d1.jets(t, 2),
                                params=_params_at(robot, t, Ks, Js, ss))

    t0, h = 1.3, 2e-3

    def stencils(step):
        fs = [th(t0 + k * step).theta for k in (-2, -1, 0, 1, 2)]
        d1_fd = (fs[0] - 8 * fs[1] + 8 * fs[3] - fs[4]) / (12 * step)
        d2_fd = (-fs[0] + 16 * fs[1] - 30 * fs[2] + 16 * fs[3] - fs[4]) / (12 * step**2)
        return d1_fd, d2_fd, max(np.abs(f).max() for f in fs)

    d1_fd, d2_fd, big = stencils(h)
    d1_2h, d2_2h, _ = stencils(2 * h)
    r = th(t0)
    # Tolerances of the 5-point stencils themselves: truncation ∝ h⁴, so the error at h is
    # (D(2h) − D(h)) / 15 (Richardson; × 4 for safety), plus rounding: the map's θ carries
    # ≲ 64 ulps of |θ| (a few dozen operations), amplified by Σ|c|/12 = 1.5 / h and 64/12 / h².
    eps = np.finfo(float).eps
    tol1 = 4 * np.abs(d1_2h - d1_fd).max() / 15 + 64 * eps * big * 1.5 / h
    tol2 = 4 * np.abs(d2_2h - d2_fd).max() / 15 + 64 * eps * big * (64 / 12) / h**2
    assert tol1 < 1e-8 and tol2 < 1e-5  # the stencils resolve far below the old 1e-6 / 1e-4
    assert np.abs(r.dtheta - d1_fd).max() < tol1
    assert np.abs(r.ddtheta - d2_fd).max() < tol2
    # and the rates matter: freezing them changes θ̇ by far more than the tolerance
    frozen = flatness.FlatParameters(K=np.vstack([Ks(t0)[None], np.zeros((2, n))]),
                                     J=np.vstack([Js(t0)[None], np.zeros((2, n))]), B=robot.B,
                                     s=np.vstack([ss(t0)[None], np.zeros((2, robot.links.n_bodies))]))
    rf = flatness.forward(robot, sig.jets(t0, 4), d1.jets(t0, 2), params=frozen)
    assert np.abs(rf.dtheta - d1_fd).max() > 100 * tol1


@pytest.mark.parametrize("name", ["two-link", "paper-printed", "two-link-closed-form", "ur5"])
def test_round_trip_and_xi_is_minus_alpha_gamma(name, ur5):
    robot = ur5 if name == "ur5" else flexjoint.load(name)
    n = robot.n
    rng = np.random.default_rng(4)
    jets = rng.normal(size=(20, 5, n))
    d1 = rng.normal(size=(20, 3, n))
    d2 = rng.normal(size=(20, n))
    fw = flatness.forward(robot, jets, d1, d2)
    x = np.concatenate([jets[:, 0], jets[:, 1], fw.theta, fw.dtheta], axis=1)
    rv = flatness.reverse(robot, x, fw.tau, d1, d2)
    # q⁗ = M⁻¹(K(θ̈ − q̈) + … − b₂) cancels terms of the size of α0 τ: the error bound is
    # eps · cond(M) · (|α0 τ| + |jets|) per sample
    a = flatness.alpha(robot, jets[:, 0])
    a_tau = np.abs(np.einsum("kij,kj->ki", a, fw.tau)).max(axis=1)
    cond = np.array([np.linalg.cond(robot.mass_matrix(q)) for q in jets[:, 0]])
    tol = 100 * np.finfo(float).eps * cond * (a_tau + np.abs(jets).max(axis=(1, 2)))
    assert np.all(np.abs(rv.jets - jets).max(axis=(1, 2)) <= tol)
    # exact model, no disturbance: ξ = q⁗ − α0 τ = −α0 Γ
    fw0 = flatness.forward(robot, jets)
    x0 = np.concatenate([jets[:, 0], jets[:, 1], fw0.theta, fw0.dtheta], axis=1)
    rv0 = flatness.reverse(robot, x0, fw0.tau)
    expect = -np.einsum("kij,kj->ki", a, fw0.gamma)
    assert np.abs(rv0.xi - expect).max() <= 1e-9 * np.abs(expect).max()
    # τ = J K⁻¹ M q⁗ + Γ
    M = np.array([robot.mass_matrix(q) for q in jets[:, 0]])
    JK = robot.J / robot.K
    recon = JK * np.einsum("kij,kj->ki", M, jets[:, 4]) + fw0.gamma
    assert np.abs(recon - fw0.tau).max() < 1e-10 * (1 + np.abs(fw0.tau).max())
    # single-sample calls agree with the batch
    one = flatness.forward(robot, jets[3], d1[3], d2[3])
    assert np.allclose(one.tau, fw.tau[3], rtol=0, atol=1e-12 * (1 + np.abs(fw.tau).max()))


def test_reverse_with_time_varying_true_plant_round_trips():
    robot = flexjoint.load()
    n = robot.n
    Ks, Js, ss = _time_varying_params(robot)
    plant = flexjoint.TruePlant(robot, mass_scale=ss, stiffness=Ks, motor_inertia=Js)
    sig = _trajectory(n, seed=5)
    t = np.linspace(0, 4, 9)
    jets = np.moveaxis(sig.jets(t, 4), 0, 1)
    params = flatness.parameters_of(plant, t)
    fw = flatness.forward(robot, jets, params=params)
    x = np.concatenate([jets[:, 0], jets[:, 1], fw.theta, fw.dtheta], axis=1)
    rv = flatness.reverse(robot, x, fw.tau, plant=plant, t=t)
    # Bounds: rounding ε amplified by κ(M) on the size of what each solve returns. q and q̇ are
    # read from the state (exact); q⁗ = α(τ − Γ) is recovered from terms of size |α||τ|
    # (measured 4.1e-12 against ε κ |α||τ| = 8.3e-11, κ ≤ 43); q̈ = M⁻¹(K(θ − q) − Cq̇ − G) from
    # terms of size |M⁻¹||K(θ − q)| (measured 5e-15 against 8.2e-13); θ̈ = J⁻¹(τ − Bθ̇ − K(θ − q))
    # from |τ|/J (measured 1.6e-14 against 5.4e-13).
    kappa = max(np.linalg.cond(robot.mass_matrix(q)) for q in jets[:, 0])
    Kt, Jt = params.K[:, 0], params.J[:, 0]
    a_tau = max((np.abs(flatness.alpha(robot, q)) @ np.abs(u)).max() for q, u in zip(jets[:, 0], fw.tau))
    spring = max((np.abs(np.linalg.inv(robot.mass_matrix(q))) @ np.abs(k * (th - q))).max()
                 for q, th, k in zip(jets[:, 0], fw.theta, Kt))
    np.testing.assert_array_equal(rv.jets[:, :2], jets[:, :2])
    assert np.abs(rv.jets[:, 2:] - jets[:, 2:]).max() <= EPS * kappa * a_tau
    # q̈ from the reverse map equals the plant's own (Pinocchio ABA) acceleration
    for k in range(len(t)):
        xd = plant.state_derivative(t[k], x[k], fw.tau[k])
        assert np.abs(xd[n:2 * n] - rv.jets[k, 2]).max() <= EPS * kappa * spring
        assert np.abs(xd[3 * n:] - fw.ddtheta[k]).max() <= EPS * kappa * np.abs(fw.tau).max() / Jt.min()


def test_long_reverse_batches_split_over_threads_give_the_same_numbers(monkeypatch):
    """A batch past ``THREAD_MIN_BATCH`` rows per thread runs in row blocks on several threads;
    every row is independent, so the numbers equal the one-call batch bit for bit (time-varying
    plant: per-row parameter jets are split with the rows, the constant B is shared)."""
    robot = flexjoint.load()
    n = robot.n
    Ks, Js, ss = _time_varying_params(robot)
    plant = flexjoint.TruePlant(robot, mass_scale=ss, stiffness=Ks, motor_inertia=Js)
    N = 2 * flatness.THREAD_MIN_BATCH + 7
    rng = np.random.default_rng(8)
    x = rng.normal(size=(N, 4 * n))
    tau = rng.normal(size=(N, n))
    d1 = rng.normal(size=(N, 3, n))
    t = np.linspace(0.0, 5.0, N)
    compiled = flatness._reverse_batch
    calls = []  # (thread id, rows) of every call of the real compiled batch

    def spy(km, km0, xa, *rest):
        calls.append((threading.get_ident(), xa.shape[0]))
        return compiled(km, km0, xa, *rest)

    monkeypatch.setattr(flatness, "_reverse_batch", spy)
    split = flatness.reverse(robot, x, tau, d1, plant=plant, t=t)
    split_calls = list(calls)
    monkeypatch.setattr(flatness, "THREAD_MIN_BATCH", N + 1)  # one call on this thread
    calls.clear()
    whole = flatness.reverse(robot, x, tau, d1, plant=plant, t=t)
    np.testing.assert_array_equal(split.jets, whole.jets)
    np.testing.assert_array_equal(split.xi, whole.xi)
    assert calls == [(threading.get_ident(), N)]
    # the split did happen: min(threads, 2) blocks covering the N rows, each off the main thread
    expect = min(numba.get_num_threads(), 2)
    assert len(split_calls) == expect and sum(r for _, r in split_calls) == N
    if expect > 1:
        assert len({i for i, _ in split_calls}) == expect
        assert threading.get_ident() not in {i for i, _ in split_calls}


@pytest.mark.parametrize("name", ["two-link", "ur5"])
def test_open_loop_plant_follows_the_flat_trajectory(name, ur5):
    """Driving eq. (1) with τ(t) = forward(q_r(t)).tau from the consistent state tracks q_r."""
    robot = ur5 if name == "ur5" else flexjoint.load()
    n = robot.n
    a = np.full((n, 2), 0.3)
    a[:, 1] = 0.15
    ref = Sinusoids(a, np.tile([1.0, 1.5], (n, 1)), offset=np.linspace(-0.3, 0.3, n))
    T = 5.0

    def tau(t):
        return flatness.forward(robot, ref.jets(t, 4)).tau

    j0 = ref.jets(0.0, 4)
    f0 = flatness.forward(robot, j0)
    x0 = np.concatenate([j0[0], j0[1], f0.theta, f0.dtheta])
    sol = solve_ivp(lambda t, x: robot.state_derivative(t, x, tau(t)), (0.0, T), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    ts = np.linspace(0, T, 201)
    err = np.abs(sol.sol(ts)[:n].T - ref(ts)).max()
    assert err <= 1e-6, err


def test_bad_shapes_and_values_raise():
    robot = flexjoint.load()
    with pytest.raises(InvalidArgument, match="jets: must have shape"):
        flatness.forward(robot, np.zeros((4, 2)))
    with pytest.raises(InvalidArgument, match="jets: contains NaN or inf"):
        flatness.forward(robot, np.full((5, 2), np.nan))  # a plain array: the fast path's check
    with pytest.raises(InvalidArgument, match="jets: contains NaN or inf"):
        flatness.forward(robot, np.full((5, 2), np.inf).tolist())  # a list: the full path's
    with pytest.raises(InvalidArgument, match="d1_jets"):
        flatness.forward(robot, np.zeros((5, 2)), d1_jets=np.zeros((2, 2)))
    with pytest.raises(InvalidArgument, match="d2: contains NaN"):
        flatness.forward(robot, np.zeros((5, 2)), d2=np.array([0.0, np.nan]))
    with pytest.raises(InvalidArgument, match="jets: must be a float array"):
        flatness.forward(robot, "not an array")
    with pytest.raises(InvalidArgument, match="x: must have shape"):
        flatness.reverse(robot, np.zeros(6), np.zeros(2))
    with pytest.raises(InvalidArgument, match="tau"):
        flatness.reverse(robot, np.zeros(8), np.zeros(3))
    with pytest.raises(InvalidArgument, match="q: must have shape"):
        flatness.alpha(robot, np.zeros(3))
    bad = flatness.FlatParameters(K=np.zeros((3, 2)), J=np.ones((3, 2)), B=robot.B,
                                  s=np.ones((3, 2)))
    with pytest.raises(InvalidArgument, match="params.K: must be positive"):
        flatness.forward(robot, np.zeros((5, 2)), params=bad)


@pytest.mark.parametrize("name", ["two-link", "paper-printed"])
def test_single_call_fast_path_equals_the_validating_path(name):
    """The plain-array single call (buffers, no copies) gives the batch path's numbers exactly,
    with and without disturbances, and odd input (a list, Fortran order, float32) the same."""
    robot = flexjoint.load(name)
    rng = np.random.default_rng(7)
    jets = rng.normal(size=(5, 2))
    d1 = rng.normal(size=(3, 2))
    d2 = rng.normal(size=2)
    for args in ((), (d1,), (d1, d2)):
        single = flatness.forward(robot, jets, *args)
        batch = flatness.forward(robot, jets[None], *(a[None] for a in args))
        for key in ("theta", "dtheta", "ddtheta", "tau", "gamma"):
            np.testing.assert_array_equal(getattr(single, key), getattr(batch, key)[0])
    ref = flatness.forward(robot, jets)
    for odd in (jets.tolist(), np.asfortranarray(jets)):
        np.testing.assert_array_equal(flatness.forward(robot, odd).tau, ref.tau)


def test_fast_path_result_behaves_as_the_dataclass_it_is():
    """The fast path's result makes its fields on first access: each is a row of one (5, n)
    block, equal to the validating path's field; repr, dataclasses.asdict and pickle see every
    field, and an unknown attribute is still an AttributeError."""
    import dataclasses
    import pickle

    robot = flexjoint.load()
    jets = np.random.default_rng(3).normal(size=(5, 2))
    fast = flatness.forward(robot, jets)
    slow = flatness.forward(robot, jets.tolist())  # a list: the validating path
    assert isinstance(fast, flatness.ForwardResult)
    assert [f.name for f in dataclasses.fields(fast)] == ["theta", "dtheta", "ddtheta", "tau", "gamma"]
    for key, value in dataclasses.asdict(fast).items():
        np.testing.assert_array_equal(value, getattr(slow, key))
    assert repr(fast).startswith("ForwardResult(theta=array(")
    back = pickle.loads(pickle.dumps(flatness.forward(robot, jets)))  # before any field access
    np.testing.assert_array_equal(back.gamma, slow.gamma)
    with pytest.raises(AttributeError, match="no attribute 'torque'"):
        fast.torque  # noqa: B018 (the attribute access is what raises)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.tau = np.zeros(2)


@pytest.mark.filterwarnings("ignore:the matrix subclass:PendingDeprecationWarning")
def test_fast_path_hands_every_other_array_kind_to_the_validating_path():
    """The single-call fast path's compiled call accepts exactly one argument type; a read-only,
    Fortran-ordered, strided, float32, subclass or list input gets the validating path and the
    same numbers, and no new specialization is compiled for it."""
    robot = flexjoint.load()
    jets = np.random.default_rng(0).normal(size=(5, 2))
    ref = flatness.forward(robot, jets).tau
    readonly = jets.copy()
    readonly.setflags(write=False)
    odd = {"readonly": readonly, "fortran": np.asfortranarray(jets), "list": jets.tolist(),
           "strided": np.repeat(jets, 2, axis=1)[:, ::2], "matrix": np.matrix(jets)}
    for name, value in odd.items():
        np.testing.assert_array_equal(flatness.forward(robot, value).tau, ref, err_msg=name)
    single = jets.astype(np.float32)  # converted exactly to float64 by the validating path
    np.testing.assert_array_equal(flatness.forward(robot, single).tau,
                                  flatness.forward(robot, single.astype(np.float64)).tau)
    assert len(flatness._forward_nominal0.signatures) == 1


@pytest.mark.parametrize("name, scenario", [
    ("two-link", "paper"), ("paper-printed", "paper"), ("two-link-closed-form", "arm"),
    ("planar-chain-16", "arm"), ("spatial-chain-8", "arm"), ("panda", "arm")])
def test_rest_start_is_the_flatness_map_of_a_still_trajectory(name, scenario, panda):
    """``initial_state(…, "rest")`` (the link model's gravity: Pinocchio's C++ or the closed form,
    no compiled code) against the compiled flatness map of the still trajectory (q̇ = q̈ = … = 0,
    ḋ1 = 0) with the true masses and stiffness at t = 0, their rates included (the paper's
    scenario changes both); then against eq. (1) itself: at that state the links do not
    accelerate. Tolerances: the two maps sum the same O(n) products in different orders."""
    from flexjoint import scenarios
    from flexjoint.simulate import initial_state

    robot = panda if name == "panda" else flexjoint.load(name)
    n = robot.n
    sc = scenarios.paper_scenario(robot) if scenario == "paper" else scenarios.arm_scenario(robot)
    x = initial_state(robot, sc, "rest")
    s0 = sc.sample(np.array([0.0]), robot)
    p = flatness.parameters_of(sc.true_plant(robot), 0.0)
    jets = np.zeros((5, n))
    jets[0] = s0.reference_jets[0, 0]
    d1 = s0.d1_jets[:, 0].copy()
    d1[1:] = 0.0
    fw = flatness.forward(robot, jets, d1, s0.d2[0], params=p)
    scale = max(1.0, float(np.abs(x).max()))
    tol = 64 * n * np.finfo(float).eps * scale
    np.testing.assert_allclose(x[:n], jets[0], rtol=0, atol=0)
    np.testing.assert_allclose(x[n:2 * n], 0.0, rtol=0, atol=0)
    np.testing.assert_allclose(x[2 * n:3 * n], fw.theta, rtol=0, atol=tol)
    np.testing.assert_allclose(x[3 * n:], fw.dtheta, rtol=0, atol=tol)
    assert np.abs(p.s[1]).max() > 0 or scenario == "arm"  # the paper's masses move: θ̇ ≠ 0 from ṡ
    q, th = x[:n], x[2 * n:3 * n]
    spring = p.K[0] * (th - q) + s0.d1_jets[0, 0]
    qdd = robot.links.forward_dynamics(q, np.zeros(n), spring, mass_scale=p.s[0])
    G = robot.links.gravity(q, p.s[0])
    M = robot.links.mass_matrix(q, p.s[0])
    residual = 64 * n * np.finfo(float).eps * (np.abs(p.K[0] * th).max() + np.abs(p.K[0] * q).max()
                                                + np.abs(G).max())  # spring − G, rounded
    assert np.abs(qdd).max() <= np.linalg.norm(np.linalg.inv(M), 2) * residual, qdd
