"""Signals: exact jets against SymPy and finite differences; composition; validation."""

import numpy as np
import pytest
import sympy as sp

from flexjoint.signals import (
    Constant, PaperBump, Piecewise, Product, Scaled, Signal, Sinusoids, SmoothPointToPoint, Sum,
    jet_exp, jet_mul, jet_sincos,
)

T = sp.symbols("t")
EPS = np.finfo(float).eps
TIMES = np.array([0.0, 0.137, 1.0, 2.71, 23.4])


def sympy_jets(expr, order, times):
    return np.array([[float(sp.diff(expr, T, k).subs(T, x)) for x in times] for k in range(order + 1)])


def test_paper_bump_matches_sympy_to_order_8():
    expr = sp.exp(-sp.sin(10 * T) ** 2) * sp.cos(5 * T) ** 2
    got = PaperBump().jets(TIMES, 8)
    want = sympy_jets(expr, 8, TIMES)
    # rounding grows with the order: the k-th derivative is a sum of terms of size ~20^k
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    assert np.all(np.abs(got - want) <= 50 * np.finfo(float).eps * scale)


def test_jet_arithmetic_against_sympy():
    expr = sp.exp(sp.sin(3 * T) * T) * sp.cos(T**2)
    t = TIMES[:4]
    u = np.zeros((7, t.size)); u[0], u[1], u[2] = t**2, 2 * t, 2.0
    v = np.zeros((7, t.size)); v[0], v[1] = 3 * t, 3.0
    tt = np.zeros((7, t.size)); tt[0], tt[1] = t, 1.0
    s3, _ = jet_sincos(v)
    _, cu = jet_sincos(u)
    got = jet_mul(jet_exp(jet_mul(s3, tt)), cu)
    want = sympy_jets(expr, 6, t)
    # three jet products and two compositions, each a few roundings per Leibniz/Faà di Bruno
    # term: within 16 ulps of the largest value of each order (measured ≤ 3)
    scale = np.abs(want).max(axis=1, keepdims=True)
    assert np.all(np.abs(got - want) <= 16 * EPS * scale)


def test_sinusoids_paper_reference_closed_form():
    ref = Sinusoids([[1.0, 0.0], [0.5, 0.5]], [[1.0, 1.5], [1.0, 1.5]])
    t = TIMES
    j = ref.jets(t, 4)
    assert j.shape == (5, t.size, 2)
    np.testing.assert_allclose(j[0, :, 0], np.sin(t), atol=1e-15)
    np.testing.assert_allclose(j[4, :, 1], 0.5 * np.sin(t) + 0.5 * 1.5**4 * np.sin(1.5 * t), atol=1e-14)
    np.testing.assert_allclose(j[3, :, 1], -0.5 * np.cos(t) - 0.5 * 1.5**3 * np.cos(1.5 * t), atol=1e-14)
    assert ref(0.3).shape == (2,) and ref.jets(0.3, 2).shape == (3, 2)


def _einsum_jets(sig, t, order):
    """Sinusoids' jets as one einsum product per order into zeros, then the offset: the sums
    the column-wise evaluation must reproduce bit for bit."""
    keys = sig._distinct()[0]
    out = np.zeros((order + 1, t.size) + sig.shape)
    if keys.shape[0]:
        flat = out.reshape((order + 1, t.size, -1))
        arg = t[:, None] * keys[:, 0] + keys[:, 1]
        trig = (np.sin(arg), np.cos(arg))
        for k in range(order + 1):
            np.einsum("nu,uc->nc", trig[k % 2], sig._weights(k), out=flat[k])
    out[0] += sig.offset
    return out


@pytest.mark.parametrize("components", [1, 2, 3, 8, 9, 65])
@pytest.mark.parametrize("terms", [1, 2, 4])
def test_sinusoids_bits_are_einsums(components, terms):
    """The column-wise (≤ 8 components) and row-wise sums equal the einsum formulation bit for
    bit, zeros' signs included (a negative weight at t = 0 gives −0 before the sum's zero start;
    a −0 offset), for shared and distinct (ω, φ), zero amplitudes and a 2-D signal shape."""
    rng = np.random.default_rng(components * 10 + terms)
    t = np.concatenate([[0.0], 1e-4 * np.arange(3001), rng.uniform(-50.0, 50.0, 500)])
    a = rng.standard_normal((components, terms)) * (rng.random((components, terms)) < 0.7)
    w = rng.choice([0.2, 0.5, 1.0, 1.5], (components, terms))
    ph = rng.choice([0.0, 0.0, np.pi / 2, 1.0], (components, terms))
    off = rng.choice([0.0, -0.0, 1.0], components)
    shapes = [(components,)] + ([(components // 3, 3)] if components % 3 == 0 else [])
    for shape in shapes:
        sig = Sinusoids(a.reshape(shape + (terms,)), w.reshape(shape + (terms,)),
                        ph.reshape(shape + (terms,)), off.reshape(shape))
        for order in (0, 1, 4):
            got, want = sig.jets(t, order), _einsum_jets(sig, t, order)
            assert got.shape == want.shape
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))


@pytest.mark.parametrize(
    "sig",
    [
        Sinusoids([[1.0, 2.0], [0.3, 0.1]], [[1.0, 1.5], [4.0, 0.2]], [[0.1, 0.0], [1.0, 2.0]], [0.5, -1.0]),
        Product(PaperBump(), Sinusoids([1.0], [2.0])) + Scaled(PaperBump(), 3.0),
        SmoothPointToPoint([0.0, 1.0], [1.0, -2.0], 0.2, 1.5),
    ],
)
def test_jets_are_derivatives_of_each_other(sig):
    """Central differences of jets[k] reproduce jets[k+1] + h²/6 jets[k+3] (Taylor, an
    independent check of three orders at once); what is left is the next Taylor term
    h⁴/120 f⁽⁵⁾ (10 % allowance for its variation over [t − h, t + h] and the h⁶ term) plus the
    rounding of the difference, 64 ulps of |jets[k]| / h (jets are accurate to tens of ulps, see
    the SymPy comparisons). h = 1e-3 makes the h⁴ term dominate, so the bound is tight (measured
    ≤ 0.91 of it)."""
    h = 1e-3
    t = np.array([0.4, 0.9, 1.3])
    j, jp, jm = sig.jets(t, 8), sig.jets(t + h, 8), sig.jets(t - h, 8)
    fd = (jp - jm) / (2 * h)
    for k in range(3):
        fifth = np.maximum.reduce([np.abs(j[k + 5]), np.abs(jp[k + 5]), np.abs(jm[k + 5])])
        bound = 1.1 * h**4 / 120 * fifth + 64 * EPS * np.abs(j[k]).max() / h
        assert np.all(np.abs(fd[k] - j[k + 1] - h**2 / 6 * j[k + 3]) <= bound), k


def test_composition_shapes_and_values():
    b = PaperBump()
    s = Sum(Scaled(b, [1.0, 2.0]), Constant([1.0, 0.0]), b)
    v = s(np.array([0.1, 0.2]))
    assert v.shape == (2, 2)
    # 2b + 0 + b: two roundings of values of the same size
    np.testing.assert_allclose(v[:, 1], 3 * b(np.array([0.1, 0.2])), rtol=2 * EPS)
    np.testing.assert_allclose((b * [1.0, 2.0] - 1.0)(0.1), [b(0.1) - 1, 2 * b(0.1) - 1], rtol=2 * EPS)
    assert Constant([1.0, 2.0]).jets([0.0, 1.0], 3)[1:].any() == False  # noqa: E712


def test_piecewise_is_the_active_piece_and_zero_elsewhere():
    b = PaperBump()
    d1 = Piecewise([(10, 20, [2.0, 2.0]), (20, 30, Scaled(b, [2.0, 2.0]))])
    t = np.array([5.0, 10.0, 19.999, 20.0, 25.0, 30.0])
    j = d1.jets(t, 2)
    np.testing.assert_array_equal(j[0, [0, 5]], 0.0)
    np.testing.assert_array_equal(j[0, 1:3], 2.0)
    np.testing.assert_array_equal(j[1:, 1:3], 0.0)  # constant piece: zero derivatives, steps ignored
    np.testing.assert_array_equal(j[:, 3:5, 0], 2 * b.jets(t[3:5], 2))  # ×2 is exact
    np.testing.assert_array_equal(j[:, 3:5, 1], j[:, 3:5, 0])


def test_smooth_point_to_point_rest_to_rest():
    p = SmoothPointToPoint([0.0, 1.0], [1.0, 3.0], 1.0, 2.0)
    np.testing.assert_array_equal(p.coefficients, [0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
    poly = np.polynomial.Polynomial(p.coefficients)
    for k in range(1, 5):  # derivatives 1..4 vanish at both ends; integer Horner at 1: exact
        assert poly.deriv(k)(0.0) == 0.0 and poly.deriv(k)(1.0) == 0.0
    assert poly(1.0) == 1.0 and abs(poly.deriv(5)(1.0)) > 1.0
    j = p.jets(np.array([0.0, 1.0, 2.0, 3.0, 4.0]), 6)
    # dyadic τ (0, ½, 1) with integer coefficients: every value below is exact in binary
    np.testing.assert_array_equal(j[0, [0, 1], :], [[0, 1], [0, 1]])
    np.testing.assert_array_equal(j[0, [3, 4], :], [[1, 3], [1, 3]])
    np.testing.assert_array_equal(j[0, 2], [0.5, 2.0])  # odd symmetry about the midpoint
    assert np.all(j[1:, [0, 1, 3, 4]] == 0.0)
    tau = sp.symbols("tau")
    s = 126 * tau**5 - 420 * tau**6 + 540 * tau**7 - 315 * tau**8 + 70 * tau**9
    for k in range(7):
        dk = sp.diff(s, tau, k)
        want = (k == 0) + 2.0 * float(dk.subs(tau, sp.Rational(3, 10))) / 2.0**k
        # Horner on degree ≤ 9: error ≤ 2·9 ulps of Σ|terms| at τ = 0.3 (the sum's condition)
        cond = (k == 0) + 2.0 * float(sum(abs(c) * sp.Rational(3, 10) ** d for (d,), c in sp.Poly(dk, tau).terms())) / 2.0**k
        assert abs(p.jets(1.6, 6)[k, 1] - want) <= 18 * EPS * cond, k
    p6 = SmoothPointToPoint(0.0, 1.0, 0.0, 1.0, continuity=6)
    poly6 = np.polynomial.Polynomial(p6.coefficients)
    assert len(p6.coefficients) == 14 and all(poly6.deriv(k)(1.0) == 0.0 for k in range(1, 7))  # integers


def test_validation_errors():
    b = PaperBump()
    with pytest.raises(ValueError, match="finite"):
        b(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="1-D"):
        b(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="order"):
        b.jets(0.0, -1)
    with pytest.raises(ValueError, match="overlap"):
        Piecewise([(0, 2, 1.0), (1, 3, 1.0)])
    with pytest.raises(ValueError, match="t0 < t1"):
        Piecewise([(2, 1, 1.0)])
    with pytest.raises(ValueError, match="broadcast"):
        Sum(Constant([1.0, 2.0]), Constant([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="T must be > 0"):
        SmoothPointToPoint(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="continuity"):
        SmoothPointToPoint(0.0, 1.0, 0.0, 1.0, continuity=2)
    with pytest.raises(ValueError, match="finite"):
        Constant([1.0, np.inf])
    assert isinstance(b, Signal)
