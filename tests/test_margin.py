r"""Input-gain margin of the GPIO(m) + eq. (13) loop, derived exactly in the test.

One joint, regulation, frozen and unsaturated: the chain ``y⁗ = r v`` (``v = α0 τ`` the law's
output, ``r = α/α0`` the input-gain ratio), the GPIO of eq. (6) with all poles at ``−ω_o`` fed
with ``(v, y)``, and the linear part of eq. (13) with ``τ_v = 0``:
``v = −H_0 y − H_1 Λ̂_1 − H_2 Λ̂_2 − H_3 Λ̂_3 − ξ̂_0``, ``H`` from ``(s + ω_c)^4``.

The observer is solved in the Laplace domain with SymPy in exact rational arithmetic
(``Λ̂_k = P_k(s) y + Q_k(s) v``), which gives the closed-loop characteristic polynomial
``p(s, r) = p_0(s) + r p_1(s)``, monic of degree m + 8 with integer coefficients. ``r`` enters
affinely, so the roots cross the imaginary axis only at the ``r`` where ``p(jω, r) = 0`` for a
real ``ω``: ``ω = 0`` gives ``r = 0``; ``ω > 0`` solves ``Re p_0 Im p_1 − Re p_1 Im p_0 = 0``
(real roots isolated exactly), ``r = −Re p_0(jω)/Re p_1(jω)``. The stable interval around 1 is
bounded by the nearest crossings on either side. None of this goes through
:mod:`flexjoint.design`, :mod:`flexjoint.gains` or :mod:`flexjoint.observers`.
"""

from __future__ import annotations

import functools

import pytest
import sympy as sp

from flexjoint.design import input_gain_margin

S, W = sp.symbols("s W")

#: input_gain_margin steps 0.005 out from 1, then bisects 20 times and returns the midpoint:
#: its edge is within half the final bracket, 0.005·2⁻²¹ ≈ 2.4e-9, of the true one (the eigenvalue
#: decision near the edge errs far less: Re λ moves ∝ (r − r*) and is computed to ~1e-12).
BISECTION = 0.005 * 2.0**-21


@functools.lru_cache(maxsize=None)
def loop_polynomials(m: int, omega_o: int, omega_c: int) -> tuple[sp.Poly, sp.Poly]:
    """``(p_0, p_1)`` with ``p(s, r) = p_0 + r p_1`` the closed-loop characteristic polynomial."""
    N = m + 4
    # eq. (6): state k gets l_k (y − Λ̂_0), l_k the coefficient of s^{N−1−k} in (s + ω_o)^N
    l = sp.Poly((S + omega_o) ** N, S).all_coeffs()[1:]
    H = sp.Poly((S + omega_c) ** 4, S).all_coeffs()[::-1][:4]  # H_0 … H_3 (ascending)
    y, v = sp.symbols("y v")
    x = sp.symbols(f"x0:{N}")  # Λ̂_0 … Λ̂_3, ξ̂_0 … ξ̂_{m−1}
    err = y - x[0]
    eqs = [sp.Eq(S * x[k], (x[k + 1] if k + 1 < N else 0) + l[k] * err + (v if k == 3 else 0))
           for k in range(N)]
    est = sp.solve(eqs, x, dict=True)[0]
    law = -H[0] * y - sum(H[i] * est[x[i]] for i in (1, 2, 3)) - est[x[4]]  # = c_y y + c_v v
    c_y, c_v = sp.diff(law, y), sp.diff(law, v)
    D = (S + omega_o) ** N  # the observer's own denominator
    # s⁴ y = r v and v = c_y y + c_v v  ⇒  s⁴ (1 − c_v) − r c_y = 0, cleared of D
    p0 = sp.Poly(sp.cancel(S**4 * (1 - c_v) * D), S)
    p1 = sp.Poly(sp.cancel(-c_y * D), S)
    return p0, p1


def on_imaginary_axis(p: sp.Poly) -> tuple[sp.Expr, sp.Expr]:
    """Real and imaginary parts of ``p(jω)`` as polynomials in ``W = ω`` (ω real)."""
    c = p.all_coeffs()[::-1]
    re = sum(c[k] * (-1) ** (k // 2) * W**k for k in range(0, len(c), 2))
    im = sum(c[k] * (-1) ** (k // 2) * W**k for k in range(1, len(c), 2))
    return re, im


def routh_hurwitz(p: sp.Poly) -> bool:
    """Exact Routh–Hurwitz test (all first-column entries > 0) for a polynomial with rational
    coefficients; a zero pivot means a root on or right of the axis, reported as not stable."""
    c = p.all_coeffs()
    rows = [c[0::2], c[1::2]]
    for _ in range(len(c) - 2):
        a, b = rows[-2], rows[-1] + [0] * (len(rows[-2]) - len(rows[-1]))
        if b[0] == 0:
            return False
        rows.append([(b[0] * a[i + 1] - a[0] * b[i + 1]) / b[0] for i in range(len(a) - 1)])
    return all(row[0] > 0 for row in rows if row)


@functools.lru_cache(maxsize=None)
def exact_margin(m: int, omega_o: int, omega_c: int) -> tuple[float, float]:
    """Stable interval of r around 1 from the axis crossings of ``p(s, r)`` (module docstring)."""
    p0, p1 = loop_polynomials(m, omega_o, omega_c)
    a0, b0 = on_imaginary_axis(p0)
    a1, b1 = on_imaginary_axis(p1)
    crossing = sp.Poly(sp.expand(a0 * b1 - a1 * b0), W)
    crossings = [0.0]  # ω = 0: p_0 has the factor s⁴ and p_1(0) ≠ 0
    for w in crossing.real_roots():
        if w > 0:
            w = sp.N(w, 50)
            a1w = sp.N(a1.subs(W, w), 50)
            r = -sp.N(a0.subs(W, w), 50) / a1w if a1w != 0 else -sp.N(b0.subs(W, w), 50) / sp.N(b1.subs(W, w), 50)
            crossings.append(float(r))
    lo = max(r for r in crossings if r < 1.0)
    hi = min(r for r in crossings if r > 1.0)
    return lo, hi


@pytest.mark.parametrize("m, omega_o", [(1, 40), (5, 40), (5, 60)])
def test_input_gain_margin_matches_the_exact_axis_crossings(m, omega_o):
    omega_c = 9
    p0, p1 = loop_polynomials(m, omega_o, omega_c)
    # with r = 1 the loop is the nominal one: separation puts the poles at (s+ω_c)⁴ (s+ω_o)^{m+4}
    assert (p0 + p1).as_expr().expand() == sp.expand((S + omega_c) ** 4 * (S + omega_o) ** (m + 4))
    lo, hi = exact_margin(m, omega_o, omega_c)
    got = input_gain_margin(m, omega_o=float(omega_o), omega_c=float(omega_c))
    assert abs(got[0] - lo) <= BISECTION and abs(got[1] - hi) <= BISECTION
    # the crossings are true edges: stable a hair inside, unstable a hair outside (exact Routh)
    assert routh_hurwitz(p0 + p1)
    for edge in map(sp.Rational, (lo, hi)):
        hair = (1 - edge) * sp.Rational(1, 10**6)
        assert routh_hurwitz(p0 + (edge + hair) * p1)
        assert not routh_hurwitz(p0 + (edge - hair) * p1)


def test_margin_shrinks_with_observer_order():
    """Higher m: more phase lead in ξ̂ and a resonant peak near ω_o, so a narrower interval."""
    lo1, hi1 = exact_margin(1, 40, 9)
    lo5, hi5 = exact_margin(5, 40, 9)
    assert 0.0 < lo1 < lo5 < 1.0 < hi5 < hi1
