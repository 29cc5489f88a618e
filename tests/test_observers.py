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
    assert abs(e2[0] / (-x2[1] * 5e-4 / 2) - 1.0) < 0.1  # Λ̂_0 − Λ_0 ≈ −Λ̇ dt/2
    ratio = abs(e1[4] / e2[4])  # ξ̂_0 bias, second order in dt
    assert 3.5 < ratio < 4.5
    assert scaled_rel(x1[None], e1[None]) > 1e-6  # far from exact: not a rounding effect


def test_euler_vs_zoh_difference_is_first_order():
    diffs = []
    for dt in (1e-3, 5e-4):
        Xz, Ez = chain_run("zoh", dt, 1.0)
        Xe, Ee = chain_run("euler", dt, 1.0)
        diffs.append(scaled_rel(Xz, Ez - Ee))
    assert 1.7 < diffs[0] / diffs[1] < 2.3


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
    dt = 1e-4
    gains = ObserverGains.from_bandwidth(1, W_O, n=2)
    eso = ESO(2, gains, dt, "zoh")
    A, B, Ad, Bd = eso_eq23(gains.L[:, 0], dt)
    np.testing.assert_array_equal(eso.F[0], A)  # coefficient by coefficient
    np.testing.assert_array_equal(eso.G[1], B)
    np.testing.assert_allclose(eso.Ad[0], Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(eso.Bd[0], Bd, rtol=1e-10, atol=1e-15 * np.abs(Bd).max())
    rng = np.random.default_rng(0)
    z = eso.initial_state([0.1, -0.2])
    w = z[0].copy()
    for _ in range(200):  # step by step
        u, y = rng.normal(size=2), rng.normal(size=2)
        z = eso.step(z, u, y)
        w = Ad @ w + Bd @ np.array([u[0], y[0]])
        assert np.allclose(z[0], w, rtol=1e-9, atol=1e-9 * np.abs(w).max())


def test_gpio_poles_and_matched_char_poly():
    """All three discretizations place the poles near e^{−ω_o dt}; matched ≡ zoh poles."""
    dt = 1e-3
    L = ObserverGains.from_bandwidth(5, W_O, 1).L[:, 0]
    d = W_O ** -np.arange(9.0)
    polys = {}
    for method in ("zoh", "matched"):
        Ad, _ = discretize(L, 5, dt, method)
        polys[method] = np.poly(d[:, None] * Ad / d[None, :])
    want = np.poly(np.full(9, np.exp(-W_O * dt)))
    for p in polys.values():
        np.testing.assert_allclose(p, want, atol=1e-10 * np.abs(want).max())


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
