r"""Measurement noise and quantization of the closed loop against their definitions.

The loop measures ``y_k = Q(q(t_k) + n_k)`` with ``n_k ~ N(0, σ²)`` i.i.d. per sample and joint
(seeded) and ``Q(x) = Δ·round(x/Δ)`` (noise first, then quantization, as the simulator documents).
The measurement is what a user law receives as ``y``; a recording law with zero torque reads it
from inside :func:`flexjoint.simulate.simulate`. With zero torque the plant's trajectory does not
depend on ``y`` (α0(y) only multiplies τ = 0), so runs that differ only in noise or quantization
share the same ``q(t_k)``, which is logged, and ``y − q`` is exactly what was added.

Statistical bounds are 5-sigma (false-failure probability ≈ 6e-7 per bound) from the sample size:
the sample mean of N draws has standard deviation σ/√N; ``(N−1)s²/σ²`` is χ²(N−1); a sample
correlation of independent sequences has standard deviation 1/√N.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

import flexjoint
from flexjoint.controllers import Controller
from flexjoint.gains import ObserverGains
from flexjoint.scenarios import nominal_scenario
from flexjoint.simulate import simulate

DT, DURATION = 1e-3, 5.0  # 5000 samples per joint, 10 000 in all
SIGMA = 1e-3  # rad
STEP = 1e-3  # rad
FIVE_SIGMA = scipy.stats.norm.sf(5.0)  # one-sided tail of a 5-sigma bound


class Recorder(Controller):
    """A user law that applies no torque and records every measurement it is given."""

    def __init__(self, n: int) -> None:
        self.observer_gains = ObserverGains.from_bandwidth(1, 40.0, n)
        self.measured: list[np.ndarray] = []

    def compute(self, t, y, ref_jets, z, alpha0, state):
        self.measured.append(np.array(y, dtype=float))
        return np.zeros(y.shape[0])


@pytest.fixture(scope="module")
def robot():
    return flexjoint.load("paper-printed")


def measure(robot, **options) -> tuple[np.ndarray, np.ndarray]:
    """(y, q), both (T, n): what the loop measured and the true link position at those samples."""
    law = Recorder(robot.n)
    sc = nominal_scenario(robot, duration=DURATION, dt=DT, torque_limit=None)
    res = simulate(robot, law, sc, progress=False, compute_xi=False, tracking_bound=None,
                   **options)  # zero torque: the arm falls; tracking is not what this measures
    assert res.ok, res.status
    y = np.array(law.measured)
    assert y.shape == res.q.shape == (round(DURATION / DT), robot.n)
    return y, res.q


def five_sigma_variance_interval(N: int, sigma: float) -> tuple[float, float]:
    """Bounds on the sample variance s² of N Gaussian draws: (N−1)s²/σ² ~ χ²(N−1)."""
    chi2 = scipy.stats.chi2(N - 1)
    return sigma**2 * chi2.isf(1 - FIVE_SIGMA) / (N - 1), sigma**2 * chi2.isf(FIVE_SIGMA) / (N - 1)


def test_without_noise_or_quantization_the_measurement_is_the_position(robot):
    y, q = measure(robot)
    np.testing.assert_array_equal(y, q)
    assert np.ptp(q) > 0.1  # the arm swings: the test does not pass on a constant


def test_noise_has_zero_mean_the_requested_std_and_is_white(robot):
    y, q = measure(robot, noise_std=SIGMA, seed=7)
    n = y - q  # rounding of q + n is ≤ eps·|q| ≈ 1e-16, negligible against σ = 1e-3
    T, joints = n.shape
    N = n.size
    assert abs(n.mean()) <= 5 * SIGMA / np.sqrt(N)
    for j in range(joints):
        assert abs(n[:, j].mean()) <= 5 * SIGMA / np.sqrt(T)
    lo, hi = five_sigma_variance_interval(N, SIGMA)
    assert lo <= n.var(ddof=1) <= hi
    for j in range(joints):
        lo_j, hi_j = five_sigma_variance_interval(T, SIGMA)
        assert lo_j <= n[:, j].var(ddof=1) <= hi_j
    # independent across samples (lag-1 correlation) and across joints
    for j in range(joints):
        assert abs(np.corrcoef(n[1:, j], n[:-1, j])[0, 1]) <= 5 / np.sqrt(T - 1)
    assert abs(np.corrcoef(n[:, 0], n[:, 1])[0, 1]) <= 5 / np.sqrt(T)
    # Gaussian: the fraction beyond 2σ is binomial with p = 2·Φ(−2) ≈ 0.0455
    p = 2 * scipy.stats.norm.sf(2.0)
    frac = np.mean(np.abs(n) > 2 * SIGMA)
    assert abs(frac - p) <= 5 * np.sqrt(p * (1 - p) / N)


def test_noise_is_reproducible_by_seed_and_differs_between_seeds(robot):
    y1, q = measure(robot, noise_std=SIGMA, seed=3)
    y2, _ = measure(robot, noise_std=SIGMA, seed=3)
    y3, _ = measure(robot, noise_std=SIGMA, seed=4)
    np.testing.assert_array_equal(y1, y2)
    n1, n3 = (y1 - q).ravel(), (y3 - q).ravel()
    assert np.all(n1 != n3)  # continuous draws: equal values would mean a shared stream
    assert abs(np.corrcoef(n1, n3)[0, 1]) <= 5 / np.sqrt(n1.size)  # and not correlated either


def test_quantization_rounds_to_the_nearest_multiple_of_the_step(robot):
    y, q = measure(robot, quantization=STEP)
    k = np.round(y / STEP)
    # y = Δ·k, one rounding in the product: y/Δ is k to within a couple of ulps of k
    assert np.all(np.abs(y / STEP - k) <= 4 * np.finfo(float).eps * np.maximum(np.abs(k), 1.0))
    # nearest level: |y − q| ≤ Δ/2 (plus the ulps of the product)
    assert np.all(np.abs(y - q) <= STEP / 2 * (1 + 1e-12))
    np.testing.assert_allclose(k, np.round(q / STEP), rtol=0, atol=0)
    assert np.unique(k).size > 100  # the arm sweeps many levels


def test_noise_is_added_before_quantization(robot):
    """With the same seed, the noise drawn is the same whether or not the loop quantizes; the
    quantized run must measure ``Q(q + n)``: on the grid of levels (so quantization came last),
    and the level nearest ``q + n``. Quantizing first, ``Q(q) + n``, would be off the grid."""
    y_noisy, q = measure(robot, noise_std=SIGMA, seed=11)
    y, q2 = measure(robot, noise_std=SIGMA, quantization=STEP, seed=11)
    np.testing.assert_array_equal(q, q2)  # zero torque: the same trajectory
    k = np.round(y / STEP)
    assert np.all(np.abs(y / STEP - k) <= 4 * np.finfo(float).eps * np.maximum(np.abs(k), 1.0))
    np.testing.assert_array_equal(k, np.round(y_noisy / STEP))
    assert np.all(np.abs(y - y_noisy) <= STEP / 2 * (1 + 1e-12))
    # with σ = Δ the rounding error is uniform and independent of the noise (Widrow: the
    # characteristic function of N(0, σ²) at 2π/Δ is e^{−2π²} ≈ 3e-9), so
    # var(y − q) = σ² + Δ²/12; the 5-sigma bound uses the sample's own fourth moment
    e = (y - q).ravel()
    want = SIGMA**2 + STEP**2 / 12
    se = np.sqrt((np.mean((e - e.mean()) ** 4) - e.var() ** 2) / e.size)
    assert abs(e.var(ddof=1) - want) <= 5 * se
