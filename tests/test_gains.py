"""Gain design: the paper's coefficients, Hurwitz checks (Routh vs roots), per-joint layout."""

import numpy as np
import pytest

from flexjoint.gains import ControllerGains, ObserverGains, binomial, hurwitz_check


def test_paper_coefficients():
    wo, wc = 40.0, 9.0
    L = ObserverGains.from_bandwidth(5, wo, n=2).L
    paper_L = [wo**9, 9 * wo**8, 36 * wo**7, 84 * wo**6, 126 * wo**5, 126 * wo**4, 84 * wo**3, 36 * wo**2, 9 * wo]
    assert L.shape == (9, 2)
    np.testing.assert_array_equal(L, np.array([paper_L, paper_L]).T)
    H = ControllerGains.from_bandwidth(wc, n=2).H
    np.testing.assert_array_equal(H[:, 0], [wc**4, 4 * wc**3, 6 * wc**2, 4 * wc])
    eso = ObserverGains.from_bandwidth(1, wo, n=2).L
    np.testing.assert_array_equal(eso[:, 1], [wo**5, 5 * wo**4, 10 * wo**3, 10 * wo**2, 5 * wo])


def test_binomial_per_joint_and_polynomial_identity():
    c = binomial(4, [9.0, 10.0])
    assert c.shape == (4, 2)
    for k, w in enumerate([9.0, 10.0]):  # (s + ω)^4 expanded independently
        # integer ω: every coefficient is an integer < 2⁵³, so both computations are exact
        np.testing.assert_array_equal(np.polynomial.polynomial.polypow([w, 1.0], 4)[:-1], c[:, k])
    assert binomial(3, 2.0).shape == (3,)
    with pytest.raises(ValueError, match="bandwidth"):
        binomial(3, -1.0)
    with pytest.raises(ValueError, match="order"):
        binomial(0, 1.0)


def test_hurwitz_check_agrees_with_roots_on_random_polynomials():
    rng = np.random.default_rng(1)
    agree = 0
    for _ in range(300):
        deg = rng.integers(2, 7)
        c = rng.uniform(-0.5, 3.0, size=deg) * 10.0 ** rng.uniform(-1, 2)
        stable = np.max(np.roots(np.concatenate(([1.0], c[::-1]))).real) < 0
        try:
            hurwitz_check(c, "c")
            ok = True
        except ValueError:
            ok = False
        agree += ok == stable
    assert agree == 300


def test_hurwitz_rejection_names_argument_joint_and_roots():
    H = ControllerGains.from_bandwidth(9.0, n=3).H.copy()
    H[2, 1] = -1.0
    with pytest.raises(ValueError, match=r"H: joint 1: .*not Hurwitz.*roots"):
        ControllerGains.from_coefficients(H)
    with pytest.raises(ValueError, match=r"L: joint 0"):
        ObserverGains.from_coefficients(np.ones(9))  # s^9 + s^8 + ... + 1 has roots on |s| = 1, Re > 0
    with pytest.raises(ValueError, match="Re s < −41"):
        hurwitz_check(binomial(9, 40.0), "L", margin=41.0)
    hurwitz_check(binomial(9, 40.0), "L", margin=39.0)  # repeated poles at −40, huge L0: still decided
    with pytest.raises(ValueError, match="not Hurwitz"):
        hurwitz_check([1.0, 0.0, 1.0, 0.0], "H")  # s^4 + s^2 + 1: on the imaginary axis... and worse
    with pytest.raises(ValueError, match="finite"):
        hurwitz_check([np.nan, 1.0], "H")


def test_gain_objects_validate():
    g = ObserverGains.from_coefficients(binomial(6, [30.0, 40.0]))
    assert g.m == 2 and g.n == 2
    with pytest.raises(ValueError, match="n"):
        ObserverGains.from_bandwidth(5, 40.0)
    with pytest.raises(ValueError, match=r"\(m\+4, n\)"):
        ObserverGains(5, binomial(8, [40.0]))
    with pytest.raises(ValueError, match="shape"):
        ControllerGains.from_bandwidth([9.0, 9.0], n=3)
    assert not ControllerGains.from_bandwidth(9.0, 1).H.flags.writeable
