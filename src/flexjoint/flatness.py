"""The exact differential-flatness map of a flexible-joint robot (numeric, O(n) per sample).

With the link position as flat output Λ = q (eq. 3 and the appendix), for the plant of eq. (1)
``M(q)q̈ + C(q,q̇)q̇ + G(q) = K(θ − q) + d1``, ``Jθ̈ + Bθ̇ + K(θ − q) = τ + d2``::

    w  = ID(q, q̇, q̈) − d1                     (the spring torque K(θ − q))
    θ  = q + K⁻¹ w,   θ̇ = q̇ + d/dt(K⁻¹ w),   θ̈ = q̈ + d²/dt²(K⁻¹ w)
    τ  = J θ̈ + B θ̇ + w − d2 = J K⁻¹ M(q) q⁗ + Γ

and ``q⁗ = α τ + ξ`` (eq. 4) with ``α = M⁻¹ K J⁻¹`` (an n×n matrix). The time derivatives of ID
come exactly from the higher-order Newton–Euler recursion in :mod:`flexjoint._kernels` (no
finite differences). Parameters may vary in time (K(t), J(t), per-body mass scales s(t)); their
rates enter through the Leibniz products (the "rate terms" the paper's appendix leaves out).

:func:`forward` maps flat-output jets to the motor state and torque; :func:`reverse` maps the
full state and torque back to the jets and the true lumped disturbance ξ = q⁗ − α0 τ, where α0
uses the *nominal* robot (the controller's model).

About 650 lines, over the house's ~600: the two directions of the map share their
parameter jets (:class:`FlatParameters`), argument preparation (:func:`_prepare`) and batching,
and splitting them would put one concept in two files.
"""

from __future__ import annotations

import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from . import _kernels as _k
from . import _warmup
from ._kernels import calls as _calls
from .errors import InvalidArgument

__all__ = ["FlatParameters", "ForwardResult", "ReverseResult", "alpha", "forward", "reverse",
           "parameters_of"]


@dataclass(frozen=True)
class FlatParameters:
    """Parameter jets for the flatness map (derivative-form: ``[value, rate, 2nd rate]``).

    Attributes
    ----------
    K : (3, n) or (N, 3, n)
        Joint stiffness and its first two time derivatives [N·m/rad, N·m/(rad·s), …].
    J : (3, n) or (N, 3, n)
        Motor inertia [kg·m²] and rates (only the value enters the map of eq. (1)).
    B : (n,)
        Motor damping [N·m·s/rad] (constant).
    s : (3, nb) or (N, 3, nb)
        Per-body mass scale (mass and rotational inertia together) and rates.
    """

    K: np.ndarray
    J: np.ndarray
    B: np.ndarray
    s: np.ndarray


@dataclass(frozen=True)
class ForwardResult:
    """Output of :func:`forward`; each array (n,) or (N, n).

    Attributes
    ----------
    theta, dtheta, ddtheta
        Motor position θ [rad], velocity θ̇ [rad/s], acceleration θ̈ [rad/s²] (eq. 3).
    tau
        Motor torque τ [N·m] (eq. 3, appendix).
    gamma
        Γ in ``τ = J K⁻¹ M(q) q⁗ + Γ`` [N·m] (τ at q⁗ = 0).
    """

    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    tau: np.ndarray
    gamma: np.ndarray

    def __getattr__(self, name: str) -> np.ndarray:
        # Reached only for an attribute not in the instance: a single-jet result of the fast
        # path holds its (5, n) block and makes each field, a row view, on first access (five
        # views cost ≈ 0.8 µs, more than the rest of the call's Python side).
        rows = self.__dict__.get("_rows")
        index = _FIELD_INDEX.get(name)
        if rows is None or index is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = rows[index]
        self.__dict__[name] = value
        return value


_FIELD_INDEX = {"theta": 0, "dtheta": 1, "ddtheta": 2, "tau": 3, "gamma": 4}


@dataclass(frozen=True)
class ReverseResult:
    """Output of :func:`reverse`.

    Attributes
    ----------
    jets : (5, n) or (N, 5, n)
        ``q, q̇, q̈, q⃛, q⁗`` of the plant at the given state and torque.
    xi : (n,) or (N, n)
        True lumped disturbance ``ξ = q⁗ − α0(q) τ`` (eq. 4) [rad/s⁴], α0 from the nominal robot.
    """

    jets: np.ndarray
    xi: np.ndarray


def _constant_parameters(robot) -> FlatParameters:
    n = robot.n
    nb = robot.links.n_bodies
    z = np.zeros((2, n))
    return FlatParameters(
        K=np.vstack([np.asarray(robot.K, float)[None], z]),
        J=np.vstack([np.asarray(robot.J, float)[None], z]),
        B=np.asarray(robot.B, float).copy(),
        s=np.vstack([np.ones((1, nb)), np.zeros((2, nb))]),
    )


def _signal_jets(sig, t, order, nominal):
    """Jets (order+1, [N,] *shape) of a parameter signal; ``None`` → constant ``nominal``."""
    t = np.asarray(t, float)
    if sig is None:
        base = np.asarray(nominal, float)
        shape = (order + 1,) + t.shape + base.shape
        out = np.zeros(shape)
        out[0] = base
        return out
    if hasattr(sig, "jets"):
        return np.asarray(sig.jets(t, order), float)
    if not callable(sig):  # a constant
        base = np.broadcast_to(np.asarray(sig, float), np.shape(nominal))
        out = np.zeros((order + 1,) + t.shape + base.shape)
        out[0] = base
        return out
    if order > 0:
        raise InvalidArgument(
            "plant", "a parameter given as a plain callable has no derivatives; give a "
            "flexjoint.signals Signal (with .jets) for the rate terms"
        )
    return np.asarray(sig(t), float)[None]


def parameters_of(plant, t=None) -> FlatParameters:
    """Parameter jets of a robot (constant) or a :class:`~flexjoint.robot.TruePlant` at time(s) t.

    Parameters
    ----------
    plant
        A :class:`~flexjoint.robot.FlexibleJointRobot` (nominal, constant parameters) or a
        ``TruePlant`` whose ``mass_scale``, ``stiffness``, ``motor_inertia`` are ``None`` or
        signals with ``.jets(t, order)``.
    t : float or (N,) array, optional
        Time [s]; required for a ``TruePlant``.
    """
    if not hasattr(plant, "nominal"):
        return _constant_parameters(plant)
    if t is None:
        raise InvalidArgument("t", "is required to evaluate a TruePlant's parameters; give the "
                                   "time [s] (a float or an (N,) array)")
    robot = plant.nominal
    nb = robot.links.n_bodies
    K = _signal_jets(plant.stiffness, t, 2, robot.K)
    J = _signal_jets(plant.motor_inertia, t, 2, robot.J)
    s = _signal_jets(plant.mass_scale, t, 2, np.ones(nb))
    if np.ndim(t) == 1:  # (3, N, n) -> (N, 3, n)
        K, J, s = (np.moveaxis(a, 0, 1) for a in (K, J, s))
    return FlatParameters(K=K, J=J, B=np.asarray(robot.B, float).copy(), s=s)


# ----------------------------------------------------------------------------------------------
# compiled per-sample maps


@njit(cache=True)
def _forward_one(km, qj, d1j, d2, Kj, Jj, B, sj, out):
    n = qj.shape[1]
    ID = _k.id_jets(km, qj, sj, _k.plain(True))  # (3, n)
    Mq4 = _k.rnea(km, qj[0], np.zeros(n), qj[4], sj[0], _k.plain(False))
    for i in range(n):
        w0 = ID[0, i] - d1j[0, i]
        w1 = ID[1, i] - d1j[1, i]
        w2 = ID[2, i] - d1j[2, i]
        K0, K1, K2 = Kj[0, i], Kj[1, i], Kj[2, i]
        k0 = 1.0 / K0
        k1 = -K1 * k0 * k0
        k2 = -K2 * k0 * k0 + 2.0 * K1 * K1 * k0 * k0 * k0
        th = qj[0, i] + k0 * w0
        dth = qj[1, i] + k1 * w0 + k0 * w1
        ddth = qj[2, i] + k2 * w0 + 2.0 * k1 * w1 + k0 * w2
        tau = Jj[0, i] * ddth + B[i] * dth + w0 - d2[i]
        out[0, i] = th
        out[1, i] = dth
        out[2, i] = ddth
        out[3, i] = tau
        out[4, i] = tau - Jj[0, i] * k0 * Mq4[i]


@njit(cache=True, inline="always")
def _ix(a, k):
    """Row k of a batch whose leading dimension is 1 (broadcast) or N."""
    return a[k] if a.shape[0] > 1 else a[0]


@njit(cache=True, parallel=True)
def _forward_batch(km, qj, d1j, d2, Kj, Jj, B, sj):
    N = qj.shape[0]
    out = np.empty((N, 5, qj.shape[2]))
    for k in prange(N):
        _forward_one(km, qj[k], _ix(d1j, k), _ix(d2, k), _ix(Kj, k), _ix(Jj, k), B, _ix(sj, k),
                     out[k])
    return out


@njit(cache=True)
def _forward_serial(km, qj, d1j, d2, Kj, Jj, B, sj):
    N = qj.shape[0]
    out = np.empty((N, 5, qj.shape[2]))
    for k in range(N):
        _forward_one(km, qj[k], _ix(d1j, k), _ix(d2, k), _ix(Kj, k), _ix(Jj, k), B, _ix(sj, k),
                     out[k])
    return out


#: Batches at least this long run on all cores (numba prange); shorter ones serially.
PARALLEL_MIN_BATCH = 64


@njit(cache=True)
def _reverse_one(km, km0, x, tau, d1j, d2, Kj, Jj, B, sj, K0, J0, out, xi, ws, scratch, ones):
    """One sample of :func:`reverse` into ``out`` (5, n) and ``xi`` (n,); ``ws`` from
    :func:`_kernels.aba_workspace`, ``scratch`` (5, n; row 3 zero) and ``ones`` (nb0,) reused
    across samples."""
    n = tau.shape[0]
    q = x[:n]
    v = x[n : 2 * n]
    th = x[2 * n : 3 * n]
    dth = x[3 * n :]
    spring, r, u, zero, a0tau = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    qj = out
    for i in range(n):
        spring[i] = Kj[0, i] * (th[i] - q[i]) + d1j[0, i]
        qj[0, i] = q[i]
        qj[1, i] = v[i]
        qj[3, i] = 0.0
        qj[4, i] = 0.0
    a = qj[2]
    with_gravity = _k.plain(True)
    _k.aba_into(km, q, v, spring, sj[0], with_gravity, ws, a)
    b1 = _k.id_jets(km, qj[:4], sj[:2], with_gravity)[1]  # d/dt ID without the M q⃛ term
    for i in range(n):
        r[i] = Kj[1, i] * (th[i] - q[i]) + Kj[0, i] * (dth[i] - v[i]) + d1j[1, i] - b1[i]
    # q⃛ = M⁻¹ r: the ABA at zero velocity without gravity
    _k.aba_into(km, q, zero, r, sj[0], not with_gravity, ws, qj[3])
    b2 = _k.id_jets(km, qj, sj, with_gravity)[2]  # d²/dt² ID without the M q⁗ term
    for i in range(n):
        ddth = (tau[i] + d2[i] - B[i] * dth[i] - Kj[0, i] * (th[i] - q[i])) / Jj[0, i]
        r[i] = (Kj[2, i] * (th[i] - q[i]) + 2.0 * Kj[1, i] * (dth[i] - v[i])
                + Kj[0, i] * (ddth - a[i]) + d1j[2, i] - b2[i])
        u[i] = K0[i] / J0[i] * tau[i]
    _k.aba_into(km, q, zero, r, sj[0], not with_gravity, ws, qj[4])
    _k.aba_into(km0, q, zero, u, ones, not with_gravity, ws, a0tau)  # α0 τ = M0⁻¹ K0 J0⁻¹ τ
    for i in range(n):
        xi[i] = qj[4, i] - a0tau[i]


@njit(cache=True, nogil=True)
def _reverse_batch(km, km0, x, tau, d1j, d2, Kj, Jj, B, sj, K0, J0):
    N = x.shape[0]
    n = tau.shape[1]
    out = np.empty((N, 5, n))
    xi = np.empty((N, n))
    ws = _k.aba_workspace(n)
    scratch = np.empty((5, n))
    scratch[3] = 0.0  # the zero velocity of the M⁻¹ solves (read only)
    ones = np.ones(km0.mass.shape[0])
    for k in range(N):  # serial (a prange costs ≈ 15 s of compile): _reverse_rows uses threads
        _reverse_one(km, km0, x[k], _ix(tau, k), _ix(d1j, k), _ix(d2, k), _ix(Kj, k),
                     _ix(Jj, k), B, _ix(sj, k), K0, J0, out[k], xi[k], ws, scratch, ones)
    return out, xi


#: A reverse map over at least this many samples per thread is split over
#: ``numba.get_num_threads()`` threads (the compiled batch releases the GIL).
THREAD_MIN_BATCH = 4096


def _reverse_rows(km, km0, xa, ta, d1j, d2a, Kj, Jj, B, sj, K0, J0):
    """:func:`_reverse_batch` over all rows, in contiguous row blocks on several threads when the
    batch is long (each row is independent: the same numbers as one call)."""
    N = xa.shape[0]
    parts = min(numba.get_num_threads(), N // THREAD_MIN_BATCH)
    if parts < 2:
        return _k.interruptible(_reverse_batch, km, km0, xa, ta, d1j, d2a, Kj, Jj, B, sj, K0, J0)
    edges = np.linspace(0, N, parts + 1).astype(np.int64)

    def block(lo, hi):
        rows = [a[lo:hi] if a.shape[0] == N else a for a in (xa, ta, d1j, d2a, Kj, Jj, sj)]
        x, t, d1, d2, K, J, s = rows
        return _reverse_batch(km, km0, x, t, d1, d2, K, J, B, s, K0, J0)

    with ThreadPoolExecutor(parts) as pool:
        done = list(pool.map(block, edges[:-1], edges[1:]))
    return np.concatenate([d[0] for d in done]), np.concatenate([d[1] for d in done])


# ----------------------------------------------------------------------------------------------
# single-call fast path: the robot's kernel model and nominal parameters in two flat buffers
#
# Calling a compiled function with a KernelModel from Python costs ≈ 6 µs (numba types every
# field of the tuple on each call); two flat arrays cost ≈ 0.3 µs. The buffers are built once
# per robot and unpacked into a KernelModel of views inside the compiled code.


def _pack_buffers(robot):
    """``(fbuf, ibuf)``: ``robot.kernel_model`` in the kernels' flat buffers
    (:func:`flexjoint._kernels.flatten`), then the nominal parameter jets ``K, J (3, n), B (n,),
    s (3, nb)`` and ``4 n`` zeros (no disturbance: d1 jets (3, n), d2 (n,)) appended, in the
    order :func:`_unpack` reads them."""
    p = _constant_parameters(robot)
    n = robot.n
    return _k.flatten(robot.kernel_model, p.K, p.J, p.B, p.s, np.zeros(4 * n))


@njit(cache=True)
def _unpack(fbuf, ibuf):
    """The KernelModel and nominal ``(K, J, B, s)`` of :func:`_pack_buffers`, as views."""
    km, tail = _k.unflatten(fbuf, ibuf)
    n = km.parent.shape[0]
    nb = km.mass.shape[0]
    K = tail[: 3 * n].reshape((3, n))
    J = tail[3 * n : 6 * n].reshape((3, n))
    B = tail[6 * n : 7 * n]
    s = tail[7 * n : 7 * n + 3 * nb].reshape((3, nb))
    return km, K, J, B, s


@njit(cache=True, inline="always")
def _all_finite(a):
    for v in a.ravel():
        if not np.isfinite(v):
            return False
    return True


#: Codes of :func:`_forward_nominal0`.
_DONE, _NOT_FINITE, _NOT_5N = 0, 1, 2


@njit(cache=True)
def _forward_nominal0(fbuf, ibuf, qj, out):
    """:func:`_forward_nominal` without disturbances into ``out`` (5, n): ``_DONE``, or
    ``_NOT_FINITE`` / ``_NOT_5N`` (nothing computed; the caller's validating path reports it).

    Compiled for one signature only (C-ordered writable float64 buffers and 2-D arrays; see
    :func:`_fast_arrays`): any other argument type is a ``TypeError`` at dispatch, which is the
    type check of the single-call fast path."""
    km, K, J, B, s = _unpack(fbuf, ibuf)
    n = km.parent.shape[0]
    if qj.shape[0] != 5 or qj.shape[1] != n or out.shape[0] != 5 or out.shape[1] != n:
        return _NOT_5N
    if not _all_finite(qj):
        return _NOT_FINITE
    z = fbuf[fbuf.shape[0] - 4 * n :]  # the zeros _pack_buffers appends
    _forward_one(km, qj, z[: 3 * n].reshape((3, n)), z[3 * n :], K, J, B, s, out)
    return _DONE


@njit(cache=True)
def _forward_nominal(fbuf, ibuf, qj, d1j, d2, out):
    """:func:`_forward_one` with the robot's nominal parameters from the buffers; ``False``
    (nothing computed) when an input is not finite (the caller then reports which)."""
    if not (_all_finite(qj) and _all_finite(d1j) and _all_finite(d2)):
        return False
    km, K, J, B, s = _unpack(fbuf, ibuf)
    _forward_one(km, qj, d1j, d2, K, J, B, s, out)
    return True


def _fast_arrays(robot):
    """Cached ``(n, fbuf, ibuf, zero d1 jets (3, n), zero d2 (n,), jet shape (5, n))`` of a robot.

    Keyed by ``id(robot)`` (a plain dict lookup is 5× cheaper than a ``WeakKeyDictionary``'s);
    a finalizer drops the entry when the robot is collected, so an id is never reused stale.
    """
    cache = _FAST.get(id(robot))
    if cache is None:
        n = robot.n
        fbuf, ibuf = _pack_buffers(robot)
        z1, z2 = np.zeros((3, n)), np.zeros(n)  # writable for the reason in _pack_buffers
        cache = (n, fbuf, ibuf, z1, z2, (5, n))
        if _forward_nominal0.signatures == []:  # compile (or load) the one signature, then close
            _forward_nominal0(fbuf, ibuf, np.zeros((4, n)), np.empty((5, n)))  # _NOT_5N: no call
            _forward_nominal0.disable_compile()
        _warmup.resolve_calls(*_calls.needed(robot.kernel_model.kind, "forward"))
        _FAST[id(robot)] = cache
        weakref.finalize(robot, _FAST.pop, id(robot), None)
    return cache


_FAST: dict = {}


def _forward_result(out) -> "ForwardResult":
    """A :class:`ForwardResult` of the rows of ``out`` (5, n) without the frozen dataclass's
    per-field ``object.__setattr__`` (the documented way around ``frozen``, as ``__post_init__``
    would do it): a third of the single-call overhead otherwise."""
    res = object.__new__(ForwardResult)
    res.__dict__.update(theta=out[0], dtheta=out[1], ddtheta=out[2], tau=out[3], gamma=out[4])
    return res


_F64 = np.dtype(np.float64)


def _plain(a, shape) -> bool:
    """``a`` is a C-contiguous, writable, native float64 ndarray of exactly ``shape`` (the fast
    path's input; anything else takes the validating path)."""
    return type(a) is np.ndarray and a.dtype is _F64 and a.shape == shape and \
        a.flags.c_contiguous and a.flags.writeable


def _forward_fast(cache, jets, d1_jets, d2):
    """The single-jet, nominal-parameter :func:`forward` with disturbances, without Python-side
    validation copies (``cache`` from :func:`_fast_arrays`); ``None`` when an input is not of the
    plain kind (the full path then validates)."""
    n, fbuf, ibuf, z1, z2, _ = cache
    if not _plain(jets, (5, n)):
        return None
    if d1_jets is None:
        d1_jets = z1
    elif not _plain(d1_jets, (3, n)):
        return None
    if d2 is None:
        d2 = z2
    elif not _plain(d2, (n,)):
        return None
    out = np.empty((5, n))
    if not _forward_nominal(fbuf, ibuf, jets, d1_jets, d2, out):
        return None
    return _forward_result(out)


# ----------------------------------------------------------------------------------------------
# public API


def _as_batch(name, a, tail, N, single):
    """Validate ``a`` of shape ``tail`` or ``(N, *tail)``; return (1 or N, *tail) float64."""
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidArgument(name, f"must be a float array of shape {tail}; got "
                                    f"{type(a).__name__} ({exc})") from None
    if a.shape == tail:
        a = a.reshape((1,) + tail)
    elif single or a.shape != (N,) + tail:
        exp = f"{tail}" if single else f"{tail} or {(N,) + tail}"
        raise InvalidArgument(name, f"must have shape {exp}, got {a.shape}")
    if not np.isfinite(a).all():
        raise InvalidArgument(name, "contains NaN or inf; give finite values")
    return np.require(a, requirements=("C", "W"))  # writable: one numba type for every caller


def _nominal_arrays(robot):
    """Cached (1, …)-shaped constant parameter arrays and zero disturbances of a robot."""
    cache = _NOMINAL.get(robot)
    if cache is None:
        p = _constant_parameters(robot)
        n = robot.n
        cache = (p.K[None].copy(), p.J[None].copy(), p.B.copy(), p.s[None].copy(),
                 np.zeros((1, 3, n)), np.zeros((1, n)))  # writable: see _pack_buffers
        _NOMINAL[robot] = cache
    return cache


_NOMINAL: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _prepare(robot, lead_name, lead, lead_tail, d1_jets, d2, params):
    n = robot.n
    try:
        lead = np.asarray(lead, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidArgument(lead_name, f"must be a float array of shape {lead_tail}; got "
                                         f"{type(lead).__name__} ({exc})") from None
    single = lead.shape == lead_tail
    if not single and (lead.ndim != len(lead_tail) + 1 or lead.shape[1:] != lead_tail):
        raise InvalidArgument(
            lead_name,
            f"must have shape {lead_tail} or (N, {', '.join(map(str, lead_tail))}) "
            f"for robot '{robot.name}' with n = {n}, got {lead.shape}"
        )
    N = 1 if single else lead.shape[0]
    lead = _as_batch(lead_name, lead, lead_tail, N, single)
    Kc, Jc, Bc, sc, d1c, d2c = _nominal_arrays(robot)
    d1j = d1c if d1_jets is None else _as_batch("d1_jets", d1_jets, (3, n), N, single)
    d2a = d2c if d2 is None else _as_batch("d2", d2, (n,), N, single)
    if params is None:
        return single, N, lead, d1j, d2a, Kc, Jc, Bc, sc
    nb = robot.links.n_bodies
    Kj = _as_batch("params.K", params.K, (3, n), N, single)
    Jj = _as_batch("params.J", params.J, (3, n), N, single)
    sj = _as_batch("params.s", params.s, (3, nb), N, single)
    B = _as_batch("params.B", params.B, (n,), 1, True)[0]
    if np.any(Kj[:, 0] <= 0):
        raise InvalidArgument("params.K", "must be positive (the value row of the jets) [N·m/rad]")
    if np.any(Jj[:, 0] <= 0):
        raise InvalidArgument("params.J", "must be positive (the value row of the jets) [kg·m²]")
    return single, N, lead, d1j, d2a, Kj, Jj, B, sj


def forward(robot, jets, d1_jets=None, d2=None, *, params: FlatParameters | None = None
            ) -> ForwardResult:
    """Flat output jets → motor state and torque (eq. 3 and the appendix), exact.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The robot (its link backend: Pinocchio URDF or closed form).
    jets : (5, n) or (N, 5, n)
        ``q, q̇, q̈, q⃛, q⁗`` [rad, rad/s, …] (derivative-form).
    d1_jets : (3, n) or (N, 3, n), optional
        Link-side disturbance d1 [N·m] and its first two time derivatives.
    d2 : (n,) or (N, n), optional
        Motor-side disturbance [N·m].
    params : FlatParameters, optional
        Parameter jets (default: the robot's nominal, constant K, J, B and unit mass scale);
        see :func:`parameters_of` for a ``TruePlant``.

    Returns
    -------
    ForwardResult
        ``theta, dtheta, ddtheta, tau, gamma``, each (n,) or (N, n).

    Raises
    ------
    InvalidArgument
        A shape that is neither the single nor the batched one, NaN or inf, non-positive K or J.

    Notes
    -----
    A single jet given as a C-contiguous float64 array (and ``d1_jets``, ``d2`` likewise or
    ``None``) with the nominal parameters takes a fast path: the robot's kernel model and
    parameters are cached per robot in two flat buffers, finiteness is checked in the compiled
    code and nothing is copied; the result's arrays are rows of one (5, n) array. Any other
    input is validated (and copied) first; both paths give the same numbers.
    """
    if params is None:  # the common single call: plain float64 arrays, nominal parameters
        cache = _FAST.get(id(robot)) or _fast_arrays(robot)
        if d1_jets is None and d2 is None:  # written out here: every call it saves is ≈ 0.1 µs
            out = np.empty(cache[5])
            try:  # the compiled call's one signature is the type check (≈ 0.4 µs saved)
                code = _forward_nominal0(cache[1], cache[2], jets, out)
            except TypeError:  # not a writable C-ordered float64 2-D array: validated below
                code = _NOT_5N
            if code == _DONE:
                res = object.__new__(ForwardResult)  # fields made on first access
                res.__dict__["_rows"] = out
                return res
        else:
            res = _forward_fast(cache, jets, d1_jets, d2)
            if res is not None:
                return res
    n = robot.n
    single, N, qj, d1j, d2a, Kj, Jj, B, sj = _prepare(robot, "jets", jets, (5, n), d1_jets, d2,
                                                      params)
    kernel = _forward_batch if N >= PARALLEL_MIN_BATCH else _forward_serial
    km = robot.kernel_model
    needs = _calls.needed(km.kind, "forward")
    if N and not _calls.resolved(*needs):  # the map's compile (no sample: no call), then its calls'
        kernel(km, qj[:0], d1j[:0], d2a[:0], Kj[:0], Jj[:0], B, sj[:0])
        _warmup.resolve_calls(*needs)
    out = kernel(km, qj, d1j, d2a, Kj, Jj, B, sj)
    if single:
        out = out[0]
        return ForwardResult(*(out[k].copy() for k in range(5)))
    return ForwardResult(*(out[:, k].copy() for k in range(5)))


def reverse(robot, x, tau, d1_jets=None, d2=None, *, plant=None, t=None,
            params: FlatParameters | None = None) -> ReverseResult:
    """Full state and torque → flat output jets and the true lumped disturbance ξ, exact.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The *nominal* robot: its α0 = M0⁻¹ K0 J0⁻¹ defines ξ = q⁗ − α0 τ (eq. 4).
    x : (4n,) or (N, 4n)
        State ``(q, q̇, θ, θ̇)`` of the (true) plant.
    tau : (n,) or (N, n)
        Applied motor torque [N·m].
    d1_jets : (3, n) or (N, 3, n), optional
        True link-side disturbance and its first two derivatives [N·m, N·m/s, N·m/s²].
    d2 : (n,) or (N, n), optional
        True motor-side disturbance [N·m].
    plant : TruePlant, optional
        The true plant (time-varying K(t), J(t), mass scales); default: the nominal robot.
    t : float or (N,) array, optional
        Time(s) [s] at which ``plant``'s parameters are evaluated.
    params : FlatParameters, optional
        Explicit true parameter jets (instead of ``plant`` and ``t``).

    Returns
    -------
    ReverseResult
        ``jets`` (5, n) or (N, 5, n) and ``xi`` (n,) or (N, n).
    """
    n = robot.n
    if params is None and plant is not None:
        params = parameters_of(plant, t)
    single, N, xa, d1j, d2a, Kj, Jj, B, sj = _prepare(robot, "x", x, (4 * n,), d1_jets, d2,
                                                      params)
    ta = _as_batch("tau", tau, (n,), N, single)
    km = robot.kernel_model if plant is None else plant.nominal.kernel_model
    K0 = np.array(robot.K, float)  # copies: the robot's arrays are read-only (another numba type)
    J0 = np.array(robot.J, float)
    needs = _calls.needed((km.kind, robot.kernel_model.kind), "reverse")
    if N and not _calls.resolved(*needs):  # the map's compile (no sample: no call), then its calls'
        _reverse_rows(km, robot.kernel_model, xa[:0], ta[:0], d1j[:0], d2a[:0], Kj[:0], Jj[:0], B, sj[:0], K0, J0)
        _warmup.resolve_calls(*needs)
    jets, xi = _reverse_rows(km, robot.kernel_model, xa, ta, d1j, d2a, Kj, Jj, B, sj, K0, J0)
    if single:
        return ReverseResult(jets[0], xi[0])
    return ReverseResult(jets, xi)


def alpha(robot, q, mass_scale=None) -> np.ndarray:
    """``α(q) = M(q)⁻¹ K J⁻¹`` (eq. 4, n-link form), shape (n, n) or (N, n, n).

    Parameters
    ----------
    robot : FlexibleJointRobot
        Uses its nominal K, J (so this is the controller's α0 for the nominal robot).
    q : (n,) or (N, n)
        Link position [rad].
    mass_scale : (nb,), optional
        Per-body mass scale (default 1).
    """
    n = robot.n
    q = np.asarray(q, float)
    single = q.shape == (n,)
    if not single and (q.ndim != 2 or q.shape[1] != n):
        raise InvalidArgument("q", f"must have shape ({n},) or (N, {n}), got {q.shape}")
    qb = _as_batch("q", q, (n,), 1 if single else q.shape[0], single)
    s = np.ones(robot.links.n_bodies) if mass_scale is None else np.asarray(mass_scale, float)
    KJ = np.asarray(robot.K, float) / np.asarray(robot.J, float)
    out = np.empty((qb.shape[0], n, n))
    km = robot.kernel_model
    for k in range(qb.shape[0]):
        M = _k.crba(km, qb[k], s)
        out[k] = np.linalg.solve(M, np.diag(KJ))
    return out[0] if single else out
