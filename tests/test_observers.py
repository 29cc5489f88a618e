"""GPIO (eq. 6) / ESO (eq. 23): discretization accuracy, exactness on the chain, ZOH vs Euler."""

import math

import mpmath
import numpy as np
import pytest
import scipy.linalg

from flexjoint.gains import ObserverGains
from flexjoint.observers import ESO, GPIO, continuous_matrices, discretize, gpio_step

EPS = np.finfo(float).eps
W_O = 40.0


def exact_augmented(L, m, dt):
    """[Ad | Bd] of the ZOH GPIO in 60-digit arithmetic (mpmath), rounded to float64."""
    N = m + 4
    F, G = continuous_matrices(L, m)
    M = np.zeros((N + 2, N + 2))
    M[:N, :N], M[:N, N:] = F, G
    with mpmath.workdps(60):
        E = mpmath.expm(mpmath.matrix(M.tolist()) * mpmath.mpf(dt))
        return np.array(E.tolist(), dtype=float)[:N]


def test_zoh_expm_conditioning_paper_gains():
    """L0 = 40⁹ ≈ 2.6e14, nine poles at −40, dt = 1e-4: compare with a 60-digit expm.

    Errors are measured in the basis z̃_k = z_k/ω_o^k (u scaled by ω_o^-4), where the matrix
    entries are O(1): that is the norm in which the observer's rounding acts.
    """
    m, dt = 5, 1e-4
    L = ObserverGains.from_bandwidth(m, W_O, 1).L[:, 0]
    exact = exact_augmented(L, m, dt)
    d = np.concatenate((W_O ** -np.arange(9.0), [W_O**-4.0, 1.0]))
    scaled_exact = d[:9, None] * exact / d[None, :]
    for scaled, bound in ((True, 4 * EPS), (False, 8 * EPS)):
        Ad, Bd = discretize(L, m, dt, "zoh", scaled=scaled)
        err = d[:9, None] * (np.hstack((Ad, Bd)) - exact) / d[None, :]
        assert np.abs(err).max() <= bound * np.abs(scaled_exact).max()
    # entry by entry, the scaled computation keeps every entry that is not itself at rounding
    # level of its row (|entry| > 1e-10 of the row max) to 1e-12 relative; the raw one does not
    Ad, Bd = discretize(L, m, dt, "zoh", scaled=True)
    Ad_raw, Bd_raw = discretize(L, m, dt, "zoh", scaled=False)
    big = np.abs(scaled_exact) > 1e-10 * np.abs(scaled_exact).max(axis=1, keepdims=True)
    rel = np.abs(np.hstack((Ad, Bd)) - exact)[big] / np.abs(exact)[big]
    rel_raw = np.abs(np.hstack((Ad_raw, Bd_raw)) - exact)[big] / np.abs(exact)[big]
    assert rel.max() <= 1e-12
    assert rel_raw.max() > 10 * rel.max()


def chain_run(discretization, dt, T, m=5, w=W_O):
    """Λ⁗ = u + ξ with ξ a polynomial of degree m−1 (ξ^(m) = 0), ZOH input, simulated exactly.

    The augmented chain x = (Λ_0..Λ_3, ξ_0..ξ_{m−1}) is ẋ = A_0 x + e_3 u with A_0 nilpotent, so
    its sampled solution is the finite series Φ = Σ A_0^k dt^k/k! (no approximation).
    """
    N = m + 4
    obs = GPIO(1, m, w, dt, discretization)
    Phi = sum(np.eye(N, k=k) * dt**k / math.factorial(k) for k in range(N))
    Gam = np.zeros(N)
    Gam[:4] = [dt ** (4 - i) / math.factorial(4 - i) for i in range(4)]
    coeffs = [5.0, 3.0, -2.0, 0.5, -0.1][:m]
    x = np.zeros(N)
    x[1], x[3] = 1.0, -1.0
    x[4:] = [math.factorial(j) * coeffs[j] for j in range(m)]
    z = obs.initial_state([0.0])
    steps = int(round(T / dt))
    X, E = np.empty((steps, N)), np.empty((steps, N))
    for k in range(steps):
        u = -x[4] + np.sin(k * dt)  # keeps Λ bounded (Λ⁗ ≈ sin t)
        z = obs.step(z, [u], [x[0]])
        x = Phi @ x + Gam * u
        X[k], E[k] = x, z[0] - x
    return X, E


def scaled_rel(X, E, w=W_O):
    d = w ** -np.arange(X.shape[1], dtype=float)
    return np.abs(E * d).max() / np.abs(X * d).max()


def test_matched_gpio_is_exact_on_the_chain():
    """The error obeys e_{k+1} = (Φ − K c) e_k: after the transient it sits at rounding level."""
    X, E = chain_run("matched", 1e-3, 3.0)
    tail = slice(-500, None)
    # 3000 steps of an (m+4)-state recursion with a nine-fold pole: a few hundred ulps
    assert scaled_rel(X[tail], E[tail]) <= 1e-12
    assert abs(E[0, 4]) > 1.0  # it did start from a wrong estimate


def test_zoh_gpio_residual_on_sampled_chain():
    """ZOH holds y over the sample; the plant's y is not held: the estimate lags ~dt/2 (Λ̂_0),
    and the lag is amplified by the gains in the higher states (ξ̂_0 bias ∝ dt²·L)."""
    res = {}
    for dt in (1e-3, 5e-4):
        X, E = chain_run("zoh", dt, 2.0)
        res[dt] = (E[-1], X[-1])
    (e1, x1), (e2, x2) = res[1e-3], res[5e-4]
    # Λ̂_0 − Λ_0 = −Λ̇ dt/2 (1 + c dt): the relative deviation from the half-sample lag is itself
    # first order (halves with dt; measured 0.059 → 0.030), so its ratio is 2 (1 + O(dt))
    dev1 = e1[0] / (-x1[1] * 1e-3 / 2) - 1.0
    dev2 = e2[0] / (-x2[1] * 5e-4 / 2) - 1.0
    assert abs(dev2) < 0.05 and 1.9 < dev1 / dev2 < 2.1
    # ξ̂_0 bias, second order in dt: ratio 4 (1 + O(dt)), the O(dt) part measured 0.2 %
    ratio = abs(e1[4] / e2[4])
    assert 3.9 < ratio < 4.1
    assert scaled_rel(x1[None], e1[None]) > 1e-6  # far from exact: not a rounding effect


def test_euler_vs_zoh_difference_is_first_order():
    diffs = []
    for dt in (1e-3, 5e-4):
        Xz, Ez = chain_run("zoh", dt, 1.0)
        Xe, Ee = chain_run("euler", dt, 1.0)
        diffs.append(scaled_rel(Xz, Ez - Ee))
    # first order: ratio 2 (1 + O(dt)), the O(dt) part measured 2.7 % at dt = 1e-3
    assert 1.9 < diffs[0] / diffs[1] < 2.2


def eso_eq23(L, dt):
    """ESO of eq. (23) written out directly: state (Λ̂0, Λ̂1, Λ̂2, Λ̂3, ξ̂0), inputs (ατ, Λ0)."""
    L0, L1, L2, L3, L4 = L
    A = np.array([
        [-L4, 1, 0, 0, 0],   # Λ̂0' = Λ̂1 − L4 (Λ̂0 − Λ0)
        [-L3, 0, 1, 0, 0],   # Λ̂1' = Λ̂2 − L3 (…)
        [-L2, 0, 0, 1, 0],   # Λ̂2' = Λ̂3 − L2 (…)
        [-L1, 0, 0, 0, 1],   # Λ̂3' = ξ̂0 + ατ − L1 (…)
        [-L0, 0, 0, 0, 0],   # ξ̂0' = −L0 (…)
    ], dtype=float)
    B = np.array([[0, L4], [0, L3], [0, L2], [1, L1], [0, L0]], dtype=float)
    M = np.zeros((7, 7))
    M[:5, :5], M[:5, 5:] = A, B
    E = scipy.linalg.expm(M * dt)
    return A, B, E[:5, :5], E[:5, 5:]


def test_gpio_m1_is_the_eso_of_eq23():
    """The m = 1 GPIO has eq. (23)'s matrices coefficient by coefficient, its ZOH matrices are
    expm of them, and ``step`` is the recursion ``z ← Ad z + Bd (u, y)``."""
    dt = 1e-4
    gains = ObserverGains.from_bandwidth(1, W_O, n=2)
    eso = ESO(2, gains, dt, "zoh")
    A, B, Ad, Bd = eso_eq23(gains.L[:, 0], dt)
    np.testing.assert_array_equal(eso.F[0], A)  # coefficient by coefficient
    np.testing.assert_array_equal(eso.G[1], B)
    # the raw expm of eq. (23)'s augmented matrix is accurate to a few ulps in the scaled basis
    # (see test_zoh_expm_conditioning_paper_gains; entrywise it is not, L0 = 40⁵ ≈ 1e8)
    d = np.concatenate((W_O ** -np.arange(5.0), [W_O**-4.0, 1.0]))
    exact = np.hstack((Ad, Bd))
    err = d[:5, None] * (np.hstack((eso.Ad[0], eso.Bd[0])) - exact) / d[None, :]
    assert np.abs(err).max() <= 8 * EPS * np.abs(d[:5, None] * exact / d[None, :]).max()
    rng = np.random.default_rng(0)
    z = eso.initial_state([0.1, -0.2])
    w = z[0].copy()
    sc = W_O ** -np.arange(5.0)
    for _ in range(200):  # step by step, against the recursion with the observer's own matrices
        u, y = rng.normal(size=2), rng.normal(size=2)
        z = eso.step(z, u, y)
        w = eso.Ad[0] @ w + eso.Bd[0] @ np.array([u[0], y[0]])
        # each step adds ≤ N = 5 ulps of dot-product rounding (summation order differs); Ad is
        # stable, so over 200 steps they add at most linearly: 200·5 ulps (measured ≤ 15)
        assert np.abs((z[0] - w) * sc).max() <= 200 * 5 * EPS * np.abs(w * sc).max()


# ----------------------------------------------------------------------------------------------
# every order m = 1…5, per-joint bandwidths, two sampling periods, against independent designs

ORDERS = (1, 2, 3, 4, 5)
PERIODS = (1e-4, 1e-3)
BANDWIDTHS = (30.0, 40.0, 55.0)  # one ω_o per joint, n = 3


def eq6_matrices(omega, m):
    """``ż = F z + G (u, y)`` of eq. (6) written from its definition: state k gets
    ``l_k (y − Λ̂_0)`` with ``l_k`` the coefficient of ``s^{N−1−k}`` in ``(s + ω_o)^N``, the
    chain shifts ``Λ̂_k' = Λ̂_{k+1}``, and ``u = α0τ`` enters ``Λ̂_3'``."""
    N = m + 4
    l = np.array([math.comb(N, k + 1) * omega ** (k + 1) for k in range(N)])
    F = np.eye(N, k=1)
    F[:, 0] = -l
    G = np.zeros((N, 2))
    G[3, 0] = 1.0
    G[:, 1] = l
    return F, G


def scaling(omega, N):
    """``z̃_k = z_k/ω^k``, ``ũ = u/ω⁴``, ``ỹ = y``: the basis where every entry of [Ad | Bd] is
    O(1) (raw entries span ω⁰ … ω^{m+4} ≈ 2.6e14), so errors are compared where rounding acts."""
    return np.concatenate((omega ** -np.arange(N, dtype=float), [omega**-4.0, 1.0]))


def column_errors(got, exact, d):
    """Per column of the scaled [Ad | Bd]: max |got − exact| / max |exact| (column-wise)."""
    N = got.shape[0]
    sc = d[:N, None] * exact / d[None, :]
    err = np.abs(d[:N, None] * (got - exact) / d[None, :])
    return err.max(axis=0) / np.abs(sc).max(axis=0)


def matched_by_coefficient_matching(omega, m, dt, dps=40):
    """[Ad | Bd] of the matched GPIO built another way, in ``dps``-digit arithmetic.

    ``Φ``, ``Γ`` from ``mpmath.expm`` of the augmented chain ``[[A_0, e_3], [0, 0]] dt``. The
    gain K is found by matching coefficients: with ``Φ = I + Ν`` (Ν strictly upper) and
    ``w = z − 1``, ``(zI − Φ)⁻¹ = Σ_j Ν^j / w^{j+1}``, so
    ``det(zI − Φ + K e_0ᵀ) = w^N + Σ_j (e_0ᵀ Ν^j K) w^{N−1−j}``; equal to the target
    ``(w + 1 − p)^N``, ``p = e^{−ω_o dt}``, iff ``e_0ᵀ Ν^j K = C(N, j+1) (1 − p)^{j+1}`` — a
    triangular system (``(Ν^j)_{0,k} = 0`` for k < j). No Ackermann formula, no scaling.
    """
    N = m + 4
    with mpmath.workdps(dps):
        M = mpmath.zeros(N + 1, N + 1)
        for k in range(N - 1):
            M[k, k + 1] = 1
        M[3, N] = 1
        E = mpmath.expm(M * mpmath.mpf(dt))
        Phi, Gamma = E[:N, :N], E[:N, N]
        nil = Phi - mpmath.eye(N)
        rows, P = mpmath.zeros(N, N), mpmath.eye(N)
        for j in range(N):
            for k in range(N):
                rows[j, k] = P[0, k]
            P = P * nil
        one_minus_p = -mpmath.expm1(-mpmath.mpf(omega) * mpmath.mpf(dt))
        K = mpmath.lu_solve(rows, mpmath.matrix([math.comb(N, j + 1) * one_minus_p ** (j + 1) for j in range(N)]))
        Ad = Phi.copy()
        for i in range(N):
            Ad[i, 0] -= K[i]
        # the oracle itself: its characteristic polynomial is (z − p)^N to the working precision
        if m in (1, 5):
            coeffs = charpoly_mp(Ad)
            p = mpmath.exp(-mpmath.mpf(omega) * mpmath.mpf(dt))
            assert max(abs(coeffs[k] - math.comb(N, k) * (-p) ** k) for k in range(N + 1)) < mpmath.mpf(10) ** (10 - dps)
        out = np.empty((N, N + 2))
        out[:, :N] = np.array(Ad.tolist(), dtype=float)
        out[:, N] = np.array(Gamma.tolist(), dtype=float)[:, 0]
        out[:, N + 1] = np.array(K.tolist(), dtype=float)[:, 0]
    return out


def charpoly_mp(A):
    """Faddeev–LeVerrier: ``det(zI − A) = Σ_k c_k z^{N−k}``, ``c_0 = 1`` (working precision)."""
    N = A.rows
    c, Mk = [mpmath.mpf(1)], mpmath.zeros(N, N)
    for k in range(1, N + 1):
        Mk = A * Mk + c[-1] * mpmath.eye(N)
        AM = A * Mk
        c.append(-sum(AM[i, i] for i in range(N)) / k)
    return c


@pytest.mark.parametrize("dt", PERIODS)
@pytest.mark.parametrize("m", ORDERS)
def test_matched_gpio_matches_an_independent_high_precision_design(m, dt):
    """Entry by entry, per joint (each with its own ω_o), against coefficient matching in mpmath.

    Bound per column of the scaled matrix: N·eps/(ω_o dt). The matched design works in the
    δ-form (Φ − I)/(ω_o dt), whose rounding is amplified by 1/(ω_o dt) (up to 333 here) on the
    way back to Φ, and accumulates over the N power/Horner steps (measured: ≤ 0.32 of it).
    """
    N = m + 4
    obs = GPIO(len(BANDWIDTHS), m, list(BANDWIDTHS), dt, "matched")
    for j, w in enumerate(BANDWIDTHS):
        exact = matched_by_coefficient_matching(w, m, dt)
        got = np.hstack((obs.Ad[j], obs.Bd[j]))
        assert np.all(column_errors(got, exact, scaling(w, N)) <= N * EPS / (w * dt)), (j, w)


@pytest.mark.parametrize("method", ["matched", "zoh"])
@pytest.mark.parametrize("dt", PERIODS)
@pytest.mark.parametrize("m", ORDERS)
def test_discrete_error_dynamics_have_the_mapped_continuous_poles(m, dt, method):
    """The continuous design puts all m+4 poles at −ω_o; sampled, they must sit at e^{−ω_o dt}.

    A pole of multiplicity m+4 is too ill-conditioned to check root by root (a rounding ε moves
    it by ε^{1/(m+4)}), so the characteristic polynomial is checked coefficient by coefficient in
    the δ-form of the scaled basis, ``x = (z − 1)/(ω_o dt)``: target ``(x − x_p)^N`` with
    ``x_p = expm1(−ω_o dt)/(ω_o dt) ≈ −1``, O(1) coefficients. Bound N·eps/(ω_o dt) of the
    largest coefficient: the δ-form divides the O(eps) rounding of Ad's entries by ω_o dt
    (measured: ≤ 352 eps against a bound ≥ 1800 eps for dt = 1e-4).
    """
    N = m + 4
    obs = GPIO(len(BANDWIDTHS), m, list(BANDWIDTHS), dt, method)
    for j, w in enumerate(BANDWIDTHS):
        d = w ** -np.arange(N, dtype=float)
        delta = (d[:, None] * obs.Ad[j] / d[None, :] - np.eye(N)) / (w * dt)
        want = np.poly(np.full(N, np.expm1(-w * dt) / (w * dt)))  # (x − x_p)^N, exact binomials
        got = np.poly(delta)  # eigenvalues of a backward-stable eig: coefficients of Ad + O(eps)
        assert np.abs(got - want).max() <= N * EPS / (w * dt) * np.abs(want).max(), (j, w)


@pytest.mark.parametrize("dt", PERIODS)
@pytest.mark.parametrize("m", ORDERS)
def test_zoh_gpio_is_the_exponential_of_the_augmented_matrix(m, dt):
    """``[[Ad, Bd], [0, I]] = expm([[F, G], [0, 0]] dt)``, F and G of eq. (6) written here, the
    exponential taken in 40-digit arithmetic. Bound 4 eps per scaled column: in the scaled
    basis the augmented matrix has O(ω_o dt) entries and expm is accurate to a few ulps
    (measured ≤ 2 eps)."""
    N = m + 4
    ws = BANDWIDTHS[::2]  # n = 2, ω_o = 30 and 55
    obs = GPIO(len(ws), m, list(ws), dt, "zoh")
    for j, w in enumerate(ws):
        F, G = eq6_matrices(w, m)
        np.testing.assert_allclose(obs.F[j], F, rtol=EPS)  # binomials: exact integers × ω^k
        np.testing.assert_allclose(obs.G[j], G, rtol=EPS)
        aug = np.zeros((N + 2, N + 2))
        aug[:N, :N], aug[:N, N:] = F, G
        with mpmath.workdps(40):
            exact = np.array(mpmath.expm(mpmath.matrix(aug.tolist()) * mpmath.mpf(dt)).tolist(), dtype=float)[:N]
        got = np.hstack((obs.Ad[j], obs.Bd[j]))
        assert np.all(column_errors(got, exact, scaling(w, N)) <= 4 * EPS), (j, w)


@pytest.mark.parametrize("dt", PERIODS)
@pytest.mark.parametrize("m", ORDERS)
def test_euler_gpio_is_identity_plus_dt_times_the_continuous_matrix(m, dt):
    """``Ad = I + dt F``, ``Bd = dt G``: one rounding per entry, so within eps of each entry."""
    N = m + 4
    obs = GPIO(len(BANDWIDTHS), m, list(BANDWIDTHS), dt, "euler")
    for j, w in enumerate(BANDWIDTHS):
        F, G = eq6_matrices(w, m)
        want_A, want_B = np.eye(N) + dt * F, dt * G
        assert np.all(np.abs(obs.Ad[j] - want_A) <= EPS * np.abs(want_A))
        assert np.all(np.abs(obs.Bd[j] - want_B) <= EPS * np.abs(want_B))


def test_numba_step_matches_python_step_and_shapes():
    obs = GPIO(3, 5, [30.0, 40.0, 50.0], 1e-4)
    assert obs.Ad.shape == (3, 9, 9) and obs.Bd.shape == (3, 9, 2) and obs.Ad.dtype == np.float64
    rng = np.random.default_rng(2)
    z = rng.normal(size=(3, 9))
    u, y = rng.normal(size=3), rng.normal(size=3)
    out = np.empty_like(z)
    gpio_step(obs.Ad, obs.Bd, z, u, y, out)
    np.testing.assert_allclose(out, obs.step(z, u, y), rtol=1e-13, atol=1e-13 * np.abs(out).max())
    est = obs.estimates(out)
    assert est.Lambda.shape == (4, 3) and est.xi.shape == (5, 3)


def test_constant_measurement_is_a_fixed_point():
    for method in ("zoh", "euler", "matched"):
        obs = GPIO(1, 5, W_O, 1e-4, method)
        z = obs.initial_state([0.7])
        z2 = obs.step(z, [0.0], [0.7])
        # rounding acts in the scaled basis: state k is exact to a few ulps of ω_o^k·|y|
        assert np.all(np.abs(z2 - z)[0] <= 20 * EPS * 0.7 * W_O ** np.arange(9.0))


def test_observer_validation():
    with pytest.raises(ValueError, match="discretization"):
        GPIO(2, 5, W_O, 1e-4, "tustin")
    with pytest.raises(ValueError, match="dt"):
        GPIO(2, 5, W_O, 0.0)
    with pytest.raises(ValueError, match="n=2, m=1"):
        GPIO(2, 5, ObserverGains.from_bandwidth(1, W_O, 2), 1e-4)
    with pytest.raises(ValueError, match="Lambda0"):
        GPIO(2, 5, W_O, 1e-4).initial_state(np.zeros(3))


def test_the_discretization_runs_blas_on_one_thread_and_gives_the_thread_count_back():
    """The GPIO's matrix exponential runs with BLAS on one thread (LAPACK would otherwise wake
    every OpenBLAS thread for an 11 × 11 solve, and they spin on the cores the loop needs after
    it) and hands the process its BLAS thread counts back unchanged; the numbers are
    ``scipy.linalg.expm``'s."""
    import scipy.linalg
    from threadpoolctl import threadpool_info

    from flexjoint import observers

    before = [(i["filepath"], i["num_threads"]) for i in threadpool_info()]
    M = np.random.default_rng(3).normal(size=(11, 11))
    inside = []
    original = scipy.linalg.expm

    def spy(a):
        inside.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        return original(a)

    scipy.linalg.expm = spy
    try:
        E = observers._expm(M)
    finally:
        scipy.linalg.expm = original
    assert inside and set(inside) == {1}
    np.testing.assert_array_equal(E, original(M))
    assert [(i["filepath"], i["num_threads"]) for i in threadpool_info()] == before


def test_numba_step_is_the_sums_in_their_order_for_every_order():
    # the default order (N = 9) has its own unrolled copy of the loops: the same numbers as the
    # generic one, bit for bit (the sums written out in Python in the same order)
    rng = np.random.default_rng(7)
    for m in (1, 3, 5, 6):
        obs = GPIO(2, m, [30.0, 40.0], 1e-4)
        N = obs.Ad.shape[1]
        z = rng.normal(size=(2, N))
        u, y = rng.normal(size=2), rng.normal(size=2)
        out = np.empty_like(z)
        gpio_step(obs.Ad, obs.Bd, z, u, y, out)
        want = np.empty_like(z)
        for j in range(2):
            for a in range(N):
                acc = obs.Bd[j, a, 0] * u[j] + obs.Bd[j, a, 1] * y[j]
                for b in range(N):
                    acc += obs.Ad[j, a, b] * z[j, b]
                want[j, a] = acc
        assert np.array_equal(out, want), m


@pytest.mark.parametrize("method", ["matched", "zoh", "euler"])
def test_discretize_is_computed_once_and_hands_out_copies(method):
    """A second call with the same coefficients, order and period is the cached result: the same
    bits as the computation itself, no second computation, and an array the caller may change
    without changing what the next caller gets."""
    from flexjoint import observers

    L = ObserverGains.from_bandwidth(5, 37.0, 1).L[:, 0]
    want = observers._discretize(L, 5, 1e-4, method, True)
    before = observers._discretized.cache_info()
    Ad, Bd = discretize(L, 5, 1e-4, method)
    Ad2, Bd2 = discretize(L.copy(), 5, 1e-4, method)
    after = observers._discretized.cache_info()
    assert after.hits - before.hits >= 1 and after.misses - before.misses <= 1
    for got in ((Ad, Bd), (Ad2, Bd2)):
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    Ad[0, 0] = 123.0
    Bd[:] = 0.0
    again = discretize(L, 5, 1e-4, method)
    assert np.array_equal(again[0], want[0]) and np.array_equal(again[1], want[1])
    assert again[0].flags.writeable and not np.shares_memory(again[0], Ad2)
