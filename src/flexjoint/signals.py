"""Time signals with exact analytic derivatives (derivative-form jets).

A *jet* of order ``K`` of a signal ``x(t)`` is the stack ``(x, ẋ, ẍ, …, x^(K))``: ``jets[k]`` is the
k-th time derivative (derivative form, not Taylor coefficients). Every signal here follows one
protocol (see ``docs/ARCHITECTURE.md``):

``sig(t)``
    value, shape ``sig.shape`` for a scalar ``t``, ``(N, *sig.shape)`` for ``t`` of shape ``(N,)``.
``sig.jets(t, order)``
    exact derivatives 0…order, shape ``(order+1, *sig.shape)`` or ``(order+1, N, *sig.shape)``.

The module also holds the small vectorized jet arithmetic the signals are built on
(:func:`jet_mul` by Leibniz' rule, :func:`jet_exp`, :func:`jet_sincos` by their recurrences), so a
new smooth signal can be composed without deriving its derivatives by hand.

Time is in seconds; the unit of a signal's value is whatever it stands for (rad for a reference
trajectory, N·m for a disturbance torque, …), and its k-th jet has that unit per s^k.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Union

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Signal",
    "Constant",
    "Sinusoids",
    "PaperBump",
    "Product",
    "Scaled",
    "Sum",
    "Piecewise",
    "SmoothPointToPoint",
    "as_signal",
    "jet_mul",
    "jet_exp",
    "jet_sincos",
]


# --------------------------------------------------------------------------------------------
# jet arithmetic: arrays of shape (K+1, ...), jets[k] = k-th derivative
# --------------------------------------------------------------------------------------------


def jet_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Jet of the product ``a·b`` by Leibniz' rule, ``(ab)^(k) = Σ_j C(k, j) a^(j) b^(k−j)``.

    Parameters
    ----------
    a, b : ndarray, shape (K+1, ...)
        Derivative-form jets of the same order; trailing shapes broadcast.

    Returns
    -------
    ndarray, shape (K+1, broadcast(...))
    """
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"jet_mul: jets of different orders ({a.shape[0] - 1} and {b.shape[0] - 1})")
    order = a.shape[0] - 1
    out = np.zeros((order + 1,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    for k in range(order + 1):
        for j in range(k + 1):
            out[k] += math.comb(k, j) * a[j] * b[k - j]
    return out


def jet_exp(u: np.ndarray) -> np.ndarray:
    """Jet of ``exp(u)`` from ``y' = y u'``: ``y^(k) = Σ_{j<k} C(k−1, j) y^(j) u^(k−j)``.

    Parameters
    ----------
    u : ndarray, shape (K+1, ...)
        Derivative-form jet of the exponent.

    Returns
    -------
    ndarray, shape (K+1, ...)
    """
    y = np.zeros_like(u, dtype=float)
    y[0] = np.exp(u[0])
    for k in range(1, u.shape[0]):
        for j in range(k):
            y[k] += math.comb(k - 1, j) * y[j] * u[k - j]
    return y


def jet_sincos(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jets of ``sin(u)`` and ``cos(u)`` from the pair ``s' = c u'``, ``c' = −s u'``.

    Parameters
    ----------
    u : ndarray, shape (K+1, ...)
        Derivative-form jet of the argument (rad).

    Returns
    -------
    (s, c) : ndarray, shape (K+1, ...) each
    """
    s = np.zeros_like(u, dtype=float)
    c = np.zeros_like(u, dtype=float)
    s[0] = np.sin(u[0])
    c[0] = np.cos(u[0])
    for k in range(1, u.shape[0]):
        for j in range(k):
            w = math.comb(k - 1, j) * u[k - j]
            s[k] += w * c[j]
            c[k] -= w * s[j]
    return s, c


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _as_times(t: ArrayLike) -> tuple[np.ndarray, bool]:
    """Time argument → (1-D float array, was-scalar flag); rejects non-finite and >1-D input."""
    arr = np.asarray(t, dtype=float)
    if arr.ndim > 1:
        raise ValueError(f"t must be a scalar or a 1-D array of times (s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("t must be finite (no NaN or inf)")
    return np.atleast_1d(arr), arr.ndim == 0


def _check_order(order: int) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"order must be a non-negative integer, got {order!r}")
    return int(order)


def _finite_array(value: ArrayLike, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _finite_scalar(value: float, name: str) -> float:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 0 or not np.isfinite(arr):
        raise ValueError(f"{name} must be a finite scalar, got {value!r}")
    return float(arr)


# --------------------------------------------------------------------------------------------
# the protocol
# --------------------------------------------------------------------------------------------


class Signal(ABC):
    """A time signal with exact derivative jets (abstract base).

    Subclasses set :attr:`shape` and implement :meth:`_jets` on a 1-D time array; the public
    :meth:`__call__` and :meth:`jets` validate ``t`` and ``order`` and drop the time axis for a
    scalar ``t``. Signals combine with ``+``, ``-`` and ``*`` (with another signal or an array,
    element-wise with NumPy broadcasting of their shapes).
    """

    #: Shape of one value of the signal (``()`` for a scalar signal).
    shape: tuple[int, ...] = ()

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Value at ``t`` (s): shape ``self.shape`` for scalar ``t``, ``(N, *shape)`` for ``(N,)``."""
        return self.jets(t, 0)[0]

    def jets(self, t: ArrayLike, order: int) -> np.ndarray:
        """Exact derivatives 0…``order`` at ``t`` (s).

        Returns
        -------
        ndarray
            ``(order+1, *shape)`` for scalar ``t``, ``(order+1, N, *shape)`` for ``t`` of shape (N,);
            ``[k]`` is the k-th derivative (unit of the value per s^k).
        """
        tt, scalar = _as_times(t)
        out = self._jets(tt, _check_order(order))
        return out[:, 0] if scalar else out

    @abstractmethod
    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        """Jets on a validated 1-D time array: shape ``(order+1, N, *self.shape)``."""

    # composition -----------------------------------------------------------------------------
    def __add__(self, other: "SignalLike") -> "Sum":
        return Sum(self, other)

    __radd__ = __add__

    def __neg__(self) -> "Scaled":
        return Scaled(self, -1.0)

    def __sub__(self, other: "SignalLike") -> "Sum":
        return Sum(self, -as_signal(other))

    def __rsub__(self, other: "SignalLike") -> "Sum":
        return Sum(other, -self)

    def __mul__(self, other: "SignalLike") -> "Signal":
        if isinstance(other, Signal):
            return Product(self, other)
        return Scaled(self, other)

    __rmul__ = __mul__

    def __repr__(self) -> str:
        return f"{type(self).__name__}(shape={self.shape})"


SignalLike = Union[Signal, ArrayLike]


def as_signal(value: SignalLike) -> Signal:
    """A :class:`Signal` as is; anything array-like as a :class:`Constant`."""
    return value if isinstance(value, Signal) else Constant(value)


# --------------------------------------------------------------------------------------------
# signals
# --------------------------------------------------------------------------------------------


class Constant(Signal):
    """A constant value; all derivatives are zero.

    Parameters
    ----------
    value : array_like
        The value (any shape, finite).
    """

    def __init__(self, value: ArrayLike) -> None:
        self.value = _finite_array(value, "Constant value")
        self.value.setflags(write=False)
        self.shape = self.value.shape

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        out = np.zeros((order + 1, t.size) + self.shape)
        out[0] = self.value
        return out


class Sinusoids(Signal):
    r"""Per-component sums of sinusoids, ``x(t) = Σ_i a_i sin(ω_i t + φ_i) + offset``.

    Derivatives are closed form: ``x^(k) = Σ_i a_i ω_i^k sin(ω_i t + φ_i + kπ/2)`` (k ≥ 1).

    Parameters
    ----------
    amplitudes : array_like, shape (\*shape, n_terms)
        ``a_i`` per component (unit of the value). A 1-D array is one scalar signal.
    frequencies : array_like, broadcastable to ``amplitudes``
        ``ω_i`` (rad/s).
    phases : array_like, broadcastable to ``amplitudes``, optional
        ``φ_i`` (rad), default 0.
    offset : array_like, broadcastable to ``shape``, optional
        Constant added to each component, default 0.

    Examples
    --------
    The paper's references ``q_r1 = sin t``, ``q_r2 = 0.5 sin t + 0.5 sin 1.5t``:

    >>> ref = Sinusoids([[1.0, 0.0], [0.5, 0.5]], [[1.0, 1.5], [1.0, 1.5]])
    """

    def __init__(
        self,
        amplitudes: ArrayLike,
        frequencies: ArrayLike,
        phases: ArrayLike = 0.0,
        offset: ArrayLike = 0.0,
    ) -> None:
        a = _finite_array(amplitudes, "amplitudes")
        if a.ndim < 1:
            raise ValueError("amplitudes must have a trailing axis of terms, shape (*shape, n_terms)")
        w = _finite_array(frequencies, "frequencies")
        p = _finite_array(phases, "phases")
        try:
            self.amplitudes, self.frequencies, self.phases = np.broadcast_arrays(a, w, p)
        except ValueError:
            raise ValueError(
                f"frequencies {w.shape} and phases {p.shape} must broadcast to amplitudes {a.shape}"
            ) from None
        self.shape = a.shape[:-1]
        off = _finite_array(offset, "offset")
        try:
            self.offset = np.broadcast_to(off, self.shape).copy()
        except ValueError:
            raise ValueError(f"offset {off.shape} must broadcast to the signal shape {self.shape}") from None

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        # d^k/dt^k a sin(ωt + φ) = a ω^k sin(ωt + φ + kπ/2): the cycle sin, cos, −sin, −cos.
        # One sine and one cosine per distinct (ω, φ) of the nonzero terms (the paper's joints
        # share theirs); order k of component c is then Σ_u trig_u · W_k[u, c] with the signed
        # a ω^k (:meth:`_weights`), summed from zero in the order of u: the sums of
        # ``einsum("nu,uc->nc")``, bit for bit, written as whole-column products. einsum itself
        # runs an inner loop of C (the components: 2 for the paper's arm) per time, which was
        # half of a chunk's sampling; a BLAS product would wake OpenBLAS's second thread, which
        # then spins on the core the simulator's loop and its sampling thread need.
        keys = self._distinct()[0]
        n_t, n_keys = t.size, keys.shape[0]
        out = np.empty((order + 1, n_t) + self.shape)
        flat = out.reshape((order + 1, n_t, -1))
        n_comp = flat.shape[2]
        if n_keys == 0:
            flat[...] = 0.0
        elif n_comp == 1 and n_keys > 2:  # einsum's own order here is a SIMD dot's: keep it
            arg = t[:, None] * keys[:, 0] + keys[:, 1]
            trig = (np.sin(arg), np.cos(arg) if order >= 1 else None)
            for k in range(order + 1):
                np.einsum("nu,uc->nc", trig[k % 2], self._weights(k), out=flat[k])
        else:
            arg = keys[:, 0, None] * t + keys[:, 1, None]  # (U, N): a row per (ω, φ)
            trig = (np.sin(arg), np.cos(arg) if order >= 1 else None)
            offset = self.offset.reshape(-1)
            for k in range(order + 1):
                _weighted_rows(trig[k % 2], self._weights(k), flat[k], offset if k == 0 else None)
            return out
        out[0] += self.offset
        return out

    def _distinct(self) -> tuple[np.ndarray, tuple, dict]:
        """``(keys, terms, weights)``, computed once (the parameters are not meant to change after
        construction): the distinct ``(ω, φ)`` (U, 2) of the nonzero terms; each such term's key
        index, component, amplitude and frequency, and the number of components; the cache of
        :meth:`_weights` by order."""
        cache = self.__dict__.get("_distinct_cache")
        if cache is None:
            a = self.amplitudes.reshape((-1, self.amplitudes.shape[-1]))
            w = self.frequencies.reshape(a.shape)
            comp, term = np.nonzero(a != 0.0)
            pairs = np.stack([w[comp, term], self.phases.reshape(a.shape)[comp, term]], axis=1)
            keys, key_of = np.unique(pairs, axis=0, return_inverse=True)
            terms = (key_of.reshape(-1), comp, a[comp, term], w[comp, term], a.shape[0])
            cache = (keys, terms, {})
            self.__dict__["_distinct_cache"] = cache
        return cache

    def _weights(self, k: int) -> np.ndarray:
        """``(U, C)``: the signed ``a ω^k`` of order k summed per distinct (ω, φ) and component."""
        keys, (key_of, comp, amp, freq, n_comp), weights = self._distinct()
        W = weights.get(k)
        if W is None:
            coef = amp * freq**k
            W = np.zeros((keys.shape[0], n_comp))
            np.add.at(W, (key_of, comp), coef if k % 4 < 2 else -coef)
            weights[k] = W
        return W


def _weighted_rows(rows: np.ndarray, weights: np.ndarray, out: np.ndarray,
                   offset: np.ndarray | None) -> None:
    """``out[:, c] = (0 + Σ_u rows[u] · weights[u, c]) + offset[c]`` (N, C), the terms added in
    the order of u (``offset`` None: no offset term).

    The sum starts from zero as einsum's does, so the bits are einsum's followed by the offset's
    addition. The zero start is one addition of +0 at the end (it only turns a sum of negative
    zeros into +0), merged with the offset's as ``offset + 0.0``: x + (o + 0) equals (x + 0) + o
    for every x and o, zeros' signs included. Few components: one column at a time (each
    operation runs over the N times); many: whole rows (each operation's inner loop runs over the
    C components).
    """
    n_keys, n_comp = weights.shape
    last = np.zeros(n_comp) if offset is None else offset + 0.0
    if n_comp <= _COLUMNWISE_MAX:
        tmp = np.empty(rows.shape[1])
        for c in range(n_comp):
            col = out[:, c]
            np.multiply(rows[0], weights[0, c], out=col)
            for u in range(1, n_keys):
                col += np.multiply(rows[u], weights[u, c], out=tmp)
            col += last[c]
        return
    tmp = np.empty(out.shape)
    np.multiply(rows[0][:, None], weights[0], out=out)
    for u in range(1, n_keys):
        out += np.multiply(rows[u][:, None], weights[u], out=tmp)
    out += last


#: Up to this many components :func:`_weighted_rows` goes column by column.
_COLUMNWISE_MAX = 8


class PaperBump(Signal):
    r"""The paper's disturbance shape ``d(t) = exp(−sin²(10t)) cos²(5t)`` (Section 4), scalar.

    Exact derivatives to any order through the jet arithmetic (:func:`jet_sincos`,
    :func:`jet_mul`, :func:`jet_exp`). Values lie in [0, 1].
    """

    shape = ()

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        def linear(rate: float) -> np.ndarray:
            u = np.zeros((order + 1, t.size))
            u[0] = rate * t
            if order >= 1:
                u[1] = rate
            return u

        if order == 0:  # the value alone (what the loop samples), the same operations as below
            s10 = np.sin(10.0 * t)
            c5 = np.cos(5.0 * t)
            return (np.exp(-(s10 * s10)) * (c5 * c5))[None]
        s10, _ = jet_sincos(linear(10.0))
        _, c5 = jet_sincos(linear(5.0))
        return jet_mul(jet_exp(-jet_mul(s10, s10)), jet_mul(c5, c5))


class Product(Signal):
    """Element-wise product of two signals (Leibniz' rule); shapes broadcast.

    Parameters
    ----------
    a, b : Signal or array_like
    """

    def __init__(self, a: SignalLike, b: SignalLike) -> None:
        self.a, self.b = as_signal(a), as_signal(b)
        self.shape = _broadcast_shapes("Product", self.a.shape, self.b.shape)

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        return jet_mul(_lift(self.a._jets(t, order), self.shape), _lift(self.b._jets(t, order), self.shape))


class Scaled(Signal):
    """A signal times a constant factor (element-wise, shapes broadcast).

    Parameters
    ----------
    signal : Signal
    factor : array_like
        Finite constant; ``Scaled(PaperBump(), [2.0, 2.0])`` is the 2-vector ``[2d; 2d]``.
    """

    def __init__(self, signal: Signal, factor: ArrayLike) -> None:
        if not isinstance(signal, Signal):
            raise ValueError(f"Scaled: signal must be a Signal, got {type(signal).__name__}")
        self.signal = signal
        self.factor = _finite_array(factor, "Scaled factor")
        self.shape = _broadcast_shapes("Scaled", signal.shape, self.factor.shape)

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        return _lift(self.signal._jets(t, order), self.shape) * self.factor


class Sum(Signal):
    """Element-wise sum of signals and constants; shapes broadcast.

    Parameters
    ----------
    *terms : Signal or array_like
        At least one term.
    """

    def __init__(self, *terms: SignalLike) -> None:
        if not terms:
            raise ValueError("Sum needs at least one term")
        self.terms = tuple(as_signal(x) for x in terms)
        self.shape = _broadcast_shapes("Sum", *(x.shape for x in self.terms))

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        out = np.zeros((order + 1, t.size) + self.shape)
        for term in self.terms:
            out += _lift(term._jets(t, order), self.shape)
        return out


class Piecewise(Signal):
    """A signal that equals a given piece on each window ``[t0, t1)`` and zero elsewhere.

    Jets are piecewise too: inside a window they are the derivatives of the active piece, outside
    every window they are zero. The steps at the window edges are *not* differentiated (no Dirac
    terms): this is the paper's switched disturbance as printed, and a flatness map fed these
    jets sees a piecewise-smooth signal.

    Parameters
    ----------
    windows : sequence of (t0, t1, piece)
        ``t0 < t1`` (s; ``-inf``/``inf`` allowed), non-overlapping; ``piece`` a Signal or a constant.
    shape : tuple of int, optional
        Value shape; default: the broadcast of the pieces' shapes (required if ``windows`` is empty).

    Examples
    --------
    The paper's ``d1`` (N·m): ``Piecewise([(10, 20, [2, 2]), (20, 30, Scaled(PaperBump(), [2, 2]))])``.
    """

    def __init__(
        self,
        windows: Sequence[tuple[float, float, SignalLike]],
        shape: tuple[int, ...] | None = None,
    ) -> None:
        parsed = []
        for i, w in enumerate(windows):
            if len(w) != 3:
                raise ValueError(f"windows[{i}] must be (t0, t1, piece), got {w!r}")
            t0, t1 = float(w[0]), float(w[1])
            if np.isnan(t0) or np.isnan(t1) or not t0 < t1:
                raise ValueError(f"windows[{i}]: need t0 < t1, got t0={w[0]!r}, t1={w[1]!r}")
            parsed.append((t0, t1, as_signal(w[2])))
        parsed.sort(key=lambda w: w[0])
        for (a0, a1, _), (b0, b1, _) in zip(parsed, parsed[1:]):
            if b0 < a1:
                raise ValueError(f"windows overlap: [{a0}, {a1}) and [{b0}, {b1})")
        if shape is None:
            if not parsed:
                raise ValueError("Piecewise with no windows needs an explicit shape")
            shape = _broadcast_shapes("Piecewise", *(p.shape for _, _, p in parsed))
        else:
            shape = tuple(int(s) for s in shape)
            for t0, t1, p in parsed:
                if np.broadcast_shapes(p.shape, shape) != shape:
                    raise ValueError(f"piece on [{t0}, {t1}) of shape {p.shape} does not fit shape {shape}")
        self.windows = tuple(parsed)
        self.shape = shape

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        out = np.zeros((order + 1, t.size) + self.shape)
        for t0, t1, piece in self.windows:
            idx = np.flatnonzero((t >= t0) & (t < t1))
            if idx.size == 0:
                continue
            if idx[-1] - idx[0] + 1 == idx.size:  # a run of samples (sorted times): a slice
                sl = slice(int(idx[0]), int(idx[-1]) + 1)
                out[:, sl] = _lift(piece._jets(t[sl], order), self.shape)
            else:
                out[:, idx] = _lift(piece._jets(t[idx], order), self.shape)
        return out


class SmoothPointToPoint(Signal):
    r"""Rest-to-rest polynomial motion from ``q0`` to ``q1`` over ``[t0, t0 + T]``.

    ``q(t) = q0 + (q1 − q0) s((t − t0)/T)`` with the odd polynomial of degree ``2r + 1``

    .. math:: s(τ) = τ^{r+1} \sum_{k=0}^{r} \binom{r+k}{k} (1−τ)^k ,

    whose derivatives 1…r vanish at τ = 0 and τ = 1 (r = ``continuity``, default 4: degree 9,
    ``126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹``), so the profile is C^r at both ends. Constant ``q0``
    before ``t0`` and ``q1`` after ``t0 + T``. Derivatives are exact to any order (zero beyond
    the degree); the (r+1)-th derivative jumps at the ends.

    Parameters
    ----------
    q0, q1 : array_like
        Start and end values (e.g. rad); shapes broadcast.
    t0 : float
        Start time (s).
    T : float
        Duration (s), > 0.
    continuity : int, optional
        ``r ≥ 4``: number of derivatives that vanish at both ends (the 4th-order flatness map
        needs a reference with bounded q⁗, so r ≥ 4).
    """

    def __init__(self, q0: ArrayLike, q1: ArrayLike, t0: float, T: float, continuity: int = 4) -> None:
        self.q0 = _finite_array(q0, "q0")
        self.q1 = _finite_array(q1, "q1")
        self.shape = _broadcast_shapes("SmoothPointToPoint", self.q0.shape, self.q1.shape)
        self.t0 = _finite_scalar(t0, "t0")
        self.T = _finite_scalar(T, "T")
        if self.T <= 0:
            raise ValueError(f"T must be > 0 (s), got {T!r}")
        if isinstance(continuity, bool) or not isinstance(continuity, (int, np.integer)) or continuity < 4:
            raise ValueError(f"continuity must be an integer ≥ 4, got {continuity!r}")
        r = int(continuity)
        # s(τ) = τ^{r+1} Σ_k C(r+k, k) (1 − τ)^k, expanded in exact integer arithmetic
        coeffs = [0] * (2 * r + 2)
        for k in range(r + 1):
            for i in range(k + 1):  # (1 − τ)^k = Σ_i C(k, i) (−τ)^i
                coeffs[r + 1 + i] += math.comb(r + k, k) * math.comb(k, i) * (-1) ** i
        self.continuity = r
        self.coefficients = np.array(coeffs, dtype=float)  # ascending powers of τ

    def _jets(self, t: np.ndarray, order: int) -> np.ndarray:
        tau = (t - self.t0) / self.T
        inside = (tau > 0.0) & (tau < 1.0)
        ti = tau[inside]
        delta = self.q1 - self.q0
        out = np.zeros((order + 1, t.size) + self.shape)
        out[0] = self.q0
        out[0, tau >= 1.0] = np.broadcast_to(self.q1, self.shape)
        poly = np.polynomial.Polynomial(self.coefficients)
        extra = (slice(None),) + (None,) * len(self.shape)
        for k in range(order + 1):
            dk = poly.deriv(k) if k else poly
            vals = dk(ti)[extra] * delta / self.T**k
            out[k, inside] = vals + (self.q0 if k == 0 else 0.0)
        return out


def _lift(jets: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Insert unit axes after the (order, time) axes so a jet block broadcasts to ``shape``."""
    missing = len(shape) - (jets.ndim - 2)
    return jets.reshape(jets.shape[:2] + (1,) * missing + jets.shape[2:]) if missing > 0 else jets


def _broadcast_shapes(who: str, *shapes: tuple[int, ...]) -> tuple[int, ...]:
    try:
        return tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(f"{who}: shapes {shapes} do not broadcast") from None
