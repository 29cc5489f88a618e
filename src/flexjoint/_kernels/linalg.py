"""Dense linear algebra of the closed loop: an in-place Cholesky factor of the nominal mass matrix
and the controller's ``α0 = M0⁻¹ K0 J0⁻¹`` (eq. 4) applied from it, without an inverse or an
allocation.

With ``M0(y) = L Lᵀ`` (:func:`alpha0_factor_into`): ``α0 x = M0⁻¹ (K0/J0 ∘ x)`` is one
Cholesky solve (:func:`alpha0_mul_into`), ``α0⁻¹ x = (J0/K0) ∘ (M0 x) = (J0/K0) ∘ (L (Lᵀ x))``
needs no solve (:func:`alpha0_inv_mul_into`), and the full α0 matrix is n solves
(:func:`alpha0_matrix_into`); each costs O(n²) on the factor. These are the loop's own routines
(:mod:`flexjoint.simulate.loop` calls them every period), so their operation order is the
loop's: ``J0_i / K0_i`` and ``K0_i / J0_i`` are formed per entry, as the loop always has.

The factor itself is O(n³) (and the CRBA O(n²)); from :data:`RECURSIVE_ALPHA0_MIN` joints the
loop takes the two products by O(n) recursions instead (an RNEA at zero velocity without
gravity for ``M0 x``, an ABA for ``M0⁻¹ x``) and this module is not used for them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .dynamics import aba_into, crba_into, rnea_into

__all__ = ["CHOLESKY_REASSOC_MIN", "RECURSIVE_ALPHA0_MIN", "cholesky_into", "cholesky_sequential_into",
           "cholesky_reassociated_into", "cho_solve_into", "alpha0_factor_into",
           "alpha0_mul_into", "alpha0_inv_mul_into", "alpha0_matrix_into", "alpha0_mul_recursive",
           "alpha0_inv_mul_recursive"]


#: From this many joints the Cholesky factor's dot products may be reassociated (vectorized):
#: 2× faster at n = 64, rounding-level different; below it the factor is bit-identical to the
#: sequential sums (the two-link's Table 2 depends on that).
CHOLESKY_REASSOC_MIN = 32

#: From this many joints the control period's α0 products run as O(n) recursions (an ABA for
#: M0⁻¹·, an RNEA for M0·) instead of on the Cholesky factor of M0(y) (CRBA O(n²), factor
#: O(n³)); the same products to rounding. Below it the dense path is kept: it is faster there
#: (measured on spatial chains: the recursions cost 1.16× the dense path at n = 4, 1.00× at 16,
#: 0.97× at 24, 0.69× at 64; ``benchmarks/bench_alpha0.py``) and keeps every smaller arm's runs
#: bit-identical to what they were.
RECURSIVE_ALPHA0_MIN = 20


@njit(cache=True, error_model="numpy", inline="always")
def cholesky_sequential_into(M):
    """:func:`cholesky_into` with its dot products summed in sequence, whatever ``n``: the factor
    :func:`cholesky_into` computes below :data:`CHOLESKY_REASSOC_MIN` rows (inlined; the
    closed loop calls it for those sizes, so that its period makes no call)."""
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        M[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= M[i, k] * M[j, k]
            M[i, j] = acc * inv
        for i in range(j):
            M[i, j] = 0.0
    return True


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def cholesky_reassociated_into(M):
    """:func:`cholesky_sequential_into` compiled with reassociation allowed (SIMD dot products):
    the factor :func:`cholesky_into` computes from :data:`CHOLESKY_REASSOC_MIN` rows on."""
    return cholesky_sequential_into(M)


@njit(cache=True, error_model="numpy")
def cholesky_into(M):
    """In-place Cholesky factor of the symmetric positive definite ``M`` (n, n): on return the
    lower triangle holds ``L`` with ``M = L Lᵀ`` and the strict upper triangle is zero.

    Returns ``False`` (``M`` partly overwritten) when ``M`` is not numerically positive definite.
    Only the lower triangle of ``M`` is read. From :data:`CHOLESKY_REASSOC_MIN` rows on, the dot
    products are summed in a vectorized order (the same factor to rounding).
    """
    if M.shape[0] >= CHOLESKY_REASSOC_MIN:
        return cholesky_reassociated_into(M)
    return cholesky_sequential_into(M)


@njit(cache=True, error_model="numpy")
def cho_solve_into(L, b, out):
    """Solve ``L Lᵀ x = b`` into ``out`` (n,), ``L`` from :func:`cholesky_into`; ``out`` may be
    ``b``."""
    n = b.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * out[k]
        out[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


@njit(cache=True, error_model="numpy", inline="always")
def alpha0_factor_into(km0, y, s, ws, L):
    """Factor the nominal ``M0(y) = L Lᵀ`` into ``L`` (n, n) for the α0 products, no allocation.

    Parameters
    ----------
    km0 : KernelModel
        The controller's (nominal) model.
    y : (n,)
        Link position at which α0 is evaluated [rad or m] (the measured output).
    s : (nb,)
        Per-body mass scale of the nominal model (ones).
    ws : tuple
        Scratch from :func:`flexjoint._kernels.dynamics.aba_workspace` (n).
    L : (n, n)
        Output: lower Cholesky factor, strict upper triangle zero.

    Returns
    -------
    bool
        ``False`` when ``M0(y)`` is not numerically positive definite (then ``L`` is garbage).

    Notes
    -----
    This and the two products are inlined into their caller: as calls they would bind their
    arrays once more (reference counts). The loop's period writes the same steps itself, with
    the CRBA and the sequential factor inlined (:mod:`flexjoint.simulate.loop`); here they stay
    calls, so a caller from Python compiles only this.
    """
    crba_into(km0, y, s, ws, L)
    return cholesky_into(L)


@njit(cache=True, error_model="numpy", inline="always")
def alpha0_mul_into(L, K0, J0, x, out):
    """``out = α0 x = M0⁻¹ (K0/J0 ∘ x)`` (n,) from the factor of :func:`alpha0_factor_into`.

    ``K0`` [N·m/rad], ``J0`` [kg·m²] (n,) the nominal stiffness and motor inertia; ``out`` may
    be ``x``. Used for the observer input ``u = α0 (τ − Γ̂)`` [rad/s⁴] (eq. 6).
    """
    for i in range(x.shape[0]):
        out[i] = K0[i] / J0[i] * x[i]
    cho_solve_into(L, out, out)


@njit(cache=True, error_model="numpy", inline="always")
def alpha0_inv_mul_into(L, K0, J0, x, out):
    """``out = α0⁻¹ x = (J0/K0) ∘ (M0 x) = (J0/K0) ∘ (L (Lᵀ x))`` (n,), no solve; ``out`` may be
    ``x``. Used for the torque command ``τ_cmd = α0⁻¹ v + Γ̂`` [N·m] (eqs. 13, 22)."""
    n = x.shape[0]
    for i in range(n):  # t = Lᵀ x (t_i needs x_k, k ≥ i: safe in place)
        acc = 0.0
        for k in range(i, n):
            acc += L[k, i] * x[k]
        out[i] = acc
    for i in range(n - 1, -1, -1):  # y = L t (y_i needs t_k, k ≤ i: safe in place, backwards)
        acc = 0.0
        for k in range(i + 1):
            acc += L[i, k] * out[k]
        out[i] = J0[i] / K0[i] * acc


@njit(cache=True, error_model="numpy")
def alpha0_matrix_into(L, K0, J0, A):
    """``A = α0 = M0⁻¹ diag(K0/J0)`` (n, n) (eq. 4) from the factor of
    :func:`alpha0_factor_into`: column j is the Cholesky solve of ``(K0_j/J0_j) e_j``."""
    n = K0.shape[0]
    for j in range(n):
        kj = K0[j] / J0[j]
        for i in range(n):  # forward substitution, column j of A as the buffer
            acc = kj if i == j else 0.0
            for k in range(i):
                acc -= L[i, k] * A[k, j]
            A[i, j] = acc / L[i, i]
        for i in range(n - 1, -1, -1):
            acc = A[i, j]
            for k in range(i + 1, n):
                acc -= L[k, i] * A[k, j]
            A[i, j] = acc / L[i, i]


@njit(cache=True, error_model="numpy")
def alpha0_inv_mul_recursive(km0, y, zero, s, grav, ws, K0, J0, x, out):
    """``out = α0⁻¹ x = (J0/K0) ∘ (M0(y) x)`` (n,) by an RNEA at zero velocity (``zero``) and
    without gravity (``grav`` False, passed in so that the RNEA keeps one specialization), O(n).
    ``s`` the nominal mass scale (ones), ``ws`` from :func:`~flexjoint._kernels.dynamics.aba_workspace`."""
    rnea_into(km0, y, zero, x, s, grav, ws, out)
    for i in range(x.shape[0]):
        out[i] = J0[i] / K0[i] * out[i]


@njit(cache=True, error_model="numpy")
def alpha0_mul_recursive(km0, y, zero, s, grav, ws, K0, J0, x, out):
    """``out = α0 x = M0(y)⁻¹ (K0/J0 ∘ x)`` (n,) by an ABA at zero velocity without gravity, O(n)
    (``x`` is overwritten with ``K0/J0 ∘ x``). Returns ``False`` when an ABA pivot D_i is not
    positive: M0(y) is positive definite exactly when every pivot is."""
    for i in range(x.shape[0]):
        x[i] = K0[i] / J0[i] * x[i]
    aba_into(km0, y, zero, x, s, grav, ws, out)
    Du = ws[6]  # (1/D_i, ·)
    definite = True
    for i in range(x.shape[0]):
        definite = definite and 0.0 < Du[i, 0] < np.inf
    return definite
