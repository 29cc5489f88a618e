r"""Tracking metrics of a closed-loop run: IAE, ITAE, final error, chattering (paper Section 4).

Per joint, over a window ``[t0, t1)`` [s], with the tracking error ``e = q_r − q`` [rad]:

.. math::

    \mathrm{IAE} = \int_{t_0}^{t_1} |e(t)|\,dt \quad [\mathrm{rad·s}], \qquad
    \mathrm{ITAE} = \int_{t_0}^{t_1} (t − t_0)\,|e(t)|\,dt \quad [\mathrm{rad·s^2}],

the paper's definitions (Table 2).

How the integral is taken from the log
    A :class:`~flexjoint.simulate.SimulationResult` holds the *exact* plant state at the sample
    times ``t_k`` (every ``log_every``-th control period, spacing ``Δ = log_every · dt``); the
    torque logged at ``t_k`` is held over the control period that starts there. Between samples
    the error is not known, so the integral is a quadrature on the sample grid:

    ``rule="rectangle"`` (default)
        Each sample stands for its logging interval ``I_k = [t_k, t_k + Δ)``, the same convention
        as the logged (held) torque: ``IAE ≈ Σ_k |e_k| · |I_k ∩ [t0, t1)|`` and
        ``ITAE ≈ Σ_k |e_k| ∫_{I_k ∩ [t0, t1)} (t − t0) dt`` (the weight is integrated exactly).
        Windows are additive (``IAE[0, 10) + IAE[10, 30) = IAE[0, 30)`` to rounding) and a run
        of duration T is covered up to ``t_last + Δ = T``. First order: the error is bounded by
        ``½ Δ (t1 − t0) max|ė|`` for IAE and ``½ Δ (t1 − t0)² max|ė|`` for ITAE. With
        ``log_every = 1`` at the paper's dt = 0.1 ms this is below 10⁻⁴ of the paper's values;
        with ``log_every > 1`` the bound grows linearly in Δ.
    ``rule="trapezoid"``
        ``e`` is interpolated linearly between samples and ``|e|`` (and ``(t − t0)|e|``) of that
        interpolant is integrated exactly, sign changes included. Second order: the error is
        bounded by ``⅛ Δ² (t1 − t0) max|ë|`` (IAE). It covers ``[t_0, t_last]`` only: the last
        interval ``[t_last, t_last + Δ)`` of a run has no right end point and is left out.

    Each window reports ``covered`` [s], the part of ``[t0, t1)`` the samples cover; it is less
    than ``t1 − t0`` when a run stopped early (divergence) or the window reaches past its end.

Other quantities
    *max |e| over the last second*: over the samples with ``t_k ≥ t_end − 1`` (``t_end = t_last + Δ``).
    *Chattering index*: the total variation of the applied torque per second, from the variation
    the loop accumulates at every control period (:func:`chattering`), so it does not depend on
    ``log_every``; results without it fall back to the logged samples
    (:func:`flexjoint.controllers.chattering_index`, a lower bound when decimated).

*End status* (:func:`end_status`): a run the simulator finished ("ok") whose max |e| over
    the last second exceeds, on some joint, the motion asked of it — the reference's peak
    excursion ``R_j = max_k |q_r,j(t_k) − q_r,j(t_0)|`` over the logged samples, at least
    :data:`MOTION_FLOOR` for a reference that holds still — is "not tracking": its error is
    larger than the whole motion. This sits under the simulator's hard stop at ten times the
    motion ("tracking lost", floor 0.1 rad: ten times this floor), which ends a run early. A run
    no longer than one second is not judged (its last second is its start).

One object, two presentations
    :class:`RunMetrics` computes all of the above once per run; :meth:`RunMetrics.to_json` is
    the ``metrics.json`` dict (:func:`metrics`) and :meth:`RunMetrics.row` the metric columns of
    a results table (names: :mod:`flexjoint.columns`). The module is a little over 600 lines
    because the quadrature, the result-level quantities and that object are one topic.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import columns
from ._io import sanitize as _sanitize
from .controllers import chattering_index as _chattering_index

__all__ = [
    "RULES",
    "PAPER_WINDOWS",
    "sample_period",
    "saturated_fraction",
    "iae",
    "itae",
    "integrate_abs_error",
    "max_abs_error",
    "chattering",
    "estimate_error",
    "metrics",
    "RunMetrics",
    "WindowMetrics",
    "LISTINGS",
    "end_status",
    "motion",
    "MOTION_FLOOR",
    "NOT_TRACKING",
]

#: Smallest motion [rad, or m for a prismatic joint] a joint is asked for in :func:`end_status`:
#: a reference that holds still still counts an error beyond 0.01 rad as not tracking (a tenth
#: of the simulator's 0.1 rad floor of its hard tracking bound, as the motion is a tenth of it).
MOTION_FLOOR = 0.01
#: The word that starts the status of a finished run that does not track (:func:`end_status`).
NOT_TRACKING = "not tracking"

#: Accepted quadrature rules.
RULES = ("rectangle", "trapezoid")
#: The paper's Table 2 windows [s].
PAPER_WINDOWS = ((0.0, 10.0), (10.0, 30.0), (30.0, 50.0))


# ----------------------------------------------------------------------------------------------
# array level


def _check_te(t: ArrayLike, e: ArrayLike) -> tuple[np.ndarray, np.ndarray, bool]:
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"t must be a finite 1-D array of sample times [s], got shape {t.shape}")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("t must be strictly increasing")
    single = e.ndim == 1
    e2 = e[:, None] if single else e
    if e2.ndim != 2 or e2.shape[0] != t.size:
        raise ValueError(f"e must have shape (N,) or (N, n) with N = {t.size} samples; got {e.shape}")
    return t, e2, single


def _period(t: np.ndarray, period: float | None) -> float:
    if period is not None:
        p = float(period)
        if not (math.isfinite(p) and p > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        return p
    if t.size < 2:
        raise ValueError("a single sample needs an explicit period (the logging interval Δ, s)")
    return float(np.median(np.diff(t)))


def _check_window(t0: float, t1: float) -> tuple[float, float]:
    t0, t1 = float(t0), float(t1)
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f"a window [t0, t1) needs finite t1 > t0, got [{t0}, {t1})")
    return t0, t1


def integrate_abs_error(
    t: ArrayLike,
    e: ArrayLike,
    t0: float,
    t1: float,
    *,
    rule: str = "rectangle",
    period: float | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """IAE and ITAE of sampled errors over ``[t0, t1)``, per joint.

    Parameters
    ----------
    t : (N,)
        Sample times [s], strictly increasing.
    e : (N,) or (N, n)
        Errors at the sample times [rad].
    t0, t1 : float
        Window [s]; ITAE's weight is ``t − t0``.
    rule : {"rectangle", "trapezoid"}
        Quadrature (module docstring).
    period : float, optional
        Logging interval Δ [s]: the length of the last sample's interval for ``"rectangle"``.
        Default: the median sample spacing.

    Returns
    -------
    iae : (n,) or scalar [rad·s]
    itae : (n,) or scalar [rad·s²]
    covered : float
        Length of ``[t0, t1)`` covered by the samples [s].
    """
    t, e2, single = _check_te(t, e)
    t0, t1 = _check_window(t0, t1)
    if rule not in RULES:
        raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
    a = np.abs(e2)
    if rule == "rectangle":
        p = _period(t, period)
        right = np.append(t[1:], t[-1] + p)
        lo = np.clip(t, t0, t1)
        hi = np.clip(right, t0, t1)
        w = hi - lo  # |I_k ∩ [t0, t1)|
        w2 = 0.5 * ((hi - t0) ** 2 - (lo - t0) ** 2)  # ∫ (t − t0) over it
        inside = w > 0  # samples outside the window do not count (0·NaN would poison the sum)
        iae_v = w[inside] @ a[inside]
        itae_v = w2[inside] @ a[inside]
        covered = float(np.sum(w))
    else:
        if t.size < 2:
            z = np.zeros(e2.shape[1])
            return (z[0], z[0], 0.0) if single else (z, z.copy(), 0.0)
        iae_v, itae_v, covered = _trapezoid(t, e2, t0, t1)
    if single:
        return float(iae_v[0]), float(itae_v[0]), covered
    return iae_v, itae_v, covered


def _trapezoid(t: np.ndarray, e: np.ndarray, t0: float, t1: float):
    """Exact ∫|ℓ| and ∫(t − t0)|ℓ| of the piecewise-linear interpolant ℓ of e over [t0, t1)."""
    ta, tb = t[:-1], t[1:]
    lo = np.clip(ta, t0, t1)
    hi = np.clip(tb, t0, t1)
    keep = hi > lo
    ta, tb, lo, hi = ta[keep], tb[keep], lo[keep], hi[keep]
    ea, eb = e[:-1][keep], e[1:][keep]
    covered = float(np.sum(hi - lo))
    if ta.size == 0:
        z = np.zeros(e.shape[1])
        return z, z.copy(), covered
    h = (tb - ta)[:, None]
    slope = (eb - ea) / h

    def val(tt):
        return ea + slope * (tt[:, None] - ta[:, None])

    ul, uh = val(lo), val(hi)  # interpolant at the clipped ends, (S, n)
    # root of ℓ strictly inside (lo, hi): split there (|ℓ| is linear on each side)
    with np.errstate(divide="ignore", invalid="ignore"):
        tr = lo[:, None] + (hi - lo)[:, None] * ul / (ul - uh)
    cross = (ul * uh) < 0
    tr = np.where(cross, tr, hi[:, None])
    ur = np.where(cross, 0.0, uh)
    LO = np.broadcast_to(lo[:, None], ul.shape)
    HI = np.broadcast_to(hi[:, None], ul.shape)

    def piece(pa, pb, fa, fb):
        fa, fb = np.abs(fa), np.abs(fb)
        d = pb - pa
        iae = 0.5 * d * (fa + fb)
        # (t − t0)|ℓ| is quadratic on the piece: Simpson's rule is exact
        fm = 0.5 * (fa + fb)
        itae = d / 6.0 * ((pa - t0) * fa + 4.0 * (0.5 * (pa + pb) - t0) * fm + (pb - t0) * fb)
        return iae, itae

    i1, w1 = piece(LO, tr, ul, ur)
    i2, w2 = piece(tr, HI, ur, uh)
    return np.sum(i1 + i2, axis=0), np.sum(w1 + w2, axis=0), covered


def iae(t: ArrayLike, e: ArrayLike, t0: float, t1: float, *, rule: str = "rectangle",
        period: float | None = None):
    """``∫_{t0}^{t1} |e| dt`` [rad·s] per joint from samples; see :func:`integrate_abs_error`."""
    return integrate_abs_error(t, e, t0, t1, rule=rule, period=period)[0]


def itae(t: ArrayLike, e: ArrayLike, t0: float, t1: float, *, rule: str = "rectangle",
         period: float | None = None):
    """``∫_{t0}^{t1} (t − t0)|e| dt`` [rad·s²] per joint from samples; see :func:`integrate_abs_error`."""
    return integrate_abs_error(t, e, t0, t1, rule=rule, period=period)[1]


# ----------------------------------------------------------------------------------------------
# result level


def sample_period(result) -> float:
    """Logging interval Δ = ``log_every · dt`` [s] of a result (from its metadata, else the
    median spacing of ``result.t``)."""
    meta = getattr(result, "meta", {}) or {}
    if "dt" in meta and "log_every" in meta:
        return float(meta["dt"]) * int(meta["log_every"])
    return _period(np.asarray(result.t, float), None)


def _t_end(result) -> float:
    return float(result.t[-1]) + sample_period(result)


def max_abs_error(result, last: float = 1.0) -> np.ndarray:
    """max |e| per joint [rad] over the samples with ``t ≥ t_end − last`` (``t_end = t_last + Δ``)."""
    if len(result.t) == 0:
        return np.full(result.q.shape[1], np.nan)
    m = np.asarray(result.t) >= _t_end(result) - float(last) - 1e-12
    return np.max(np.abs(result.error[m]), axis=0)


def motion(result) -> np.ndarray:
    """The motion asked of each joint [rad, or m]: the reference's peak excursion
    ``max_k |q_r,j(t_k) − q_r,j(t_0)|`` over the logged samples, at least :data:`MOTION_FLOOR`."""
    q_r = np.asarray(result.ref, float)[:, 0]
    if q_r.shape[0] == 0:
        return np.full(q_r.shape[1], MOTION_FLOOR)
    return np.maximum(np.max(np.abs(q_r - q_r[0]), axis=0), MOTION_FLOOR)


def end_status(result, last: float = 1.0) -> str:
    """The status of a run judged by its end: the simulator's own when it stopped the run
    (``result.status`` not "ok"); else "not tracking: joint <name>, |e| = … rad (motion … rad)"
    when the max |e| over the last ``last`` seconds exceeds a joint's :func:`motion` (the joint
    whose error is the largest multiple of its motion is named); else "ok". A run no longer than
    ``last`` is not judged (its last second would be its start).

    Parameters
    ----------
    result : SimulationResult
    last : float
        The final interval [s] (as :func:`max_abs_error`).

    Returns
    -------
    str
    """
    if result.status != "ok" or np.asarray(result.t).size == 0 or _t_end(result) <= last:
        return result.status
    err, asked = max_abs_error(result, last), motion(result)
    ratio = err / asked
    j = int(np.argmax(ratio))
    if not ratio[j] > 1.0:
        return result.status
    return (f"{NOT_TRACKING}: joint {result.joint_names[j]}, |e| = {err[j]:.3g} rad (motion {asked[j]:.3g} rad), "
            f"max over the last {last:g} s")


def chattering(result, t0: float | None = None, t1: float | None = None) -> np.ndarray:
    """Chattering index: total variation of the applied torque per second [N·m/s], per joint,
    over ``[t0, t1)`` (default the whole run).

    With the loop's own accumulation (``result.torque_variation``, summed at *every* control
    period by :func:`flexjoint.simulate.simulate`) it is ``(V(b) − V(a)) / (b − a)`` with
    ``V(t) = Σ_{t_i < t} |τ_i − τ_{i−1}|``, ``a`` the first logged time ≥ t0 and ``b`` the first
    logged time ≥ t1 (or the run's end): it does not depend on ``log_every`` when the window's
    edges are on the log grid (the paper's windows and the whole run always are). A result without
    it (built by hand, older files) falls back to the logged samples,
    :func:`flexjoint.controllers.chattering_index` (a lower bound when ``log_every > 1``).
    """
    t = np.asarray(result.t, float)
    n = result.q.shape[1]
    V = getattr(result, "torque_variation", None)
    V_end = getattr(result, "torque_variation_end", None)
    if V is None or V_end is None:
        m = np.ones(t.shape, bool)
        if t0 is not None:
            m &= t >= t0
        if t1 is not None:
            m &= t < t1
        if np.count_nonzero(m) < 2:
            return np.full(n, np.nan)
        return _chattering_index(t[m], result.tau[m])
    if t.size == 0:
        return np.full(n, np.nan)
    t_end = float(result.t_end)
    tol = 1e-9 * max(1.0, abs(t_end))  # log times are k·dt; window edges given in decimal

    def at(x: float | None, default: int) -> tuple[float, np.ndarray]:
        i = default if x is None else int(np.searchsorted(t, float(x) - tol))
        return (float(t[i]), np.asarray(V[i], float)) if i < t.size else (t_end, np.asarray(V_end, float))

    ta, Va = at(t0, 0)
    tb, Vb = at(t1, t.size)
    if not tb > ta:
        return np.full(n, np.nan)
    return (Vb - Va) / (tb - ta)


def saturated_fraction(result, t0: float | None = None, t1: float | None = None) -> np.ndarray:
    """Share of the logged samples in ``[t0, t1)`` (default the whole run) where the torque
    saturated (``τ_cmd ≠ τ``), per joint; NaN where the window holds no sample."""
    t = np.asarray(result.t, float)
    m = np.ones(t.shape, bool)
    if t0 is not None:
        m &= t >= t0
    if t1 is not None:
        m &= t < t1
    if not np.any(m):
        return np.full(result.q.shape[1], np.nan)
    return np.mean(np.asarray(result.tau_cmd)[m] != np.asarray(result.tau)[m], axis=0)


def estimate_error(result, t0: float, t1: float, signal: str = "xi") -> dict[str, np.ndarray]:
    """How well the observer follows the truth over ``[t0, t1)``, per joint.

    ``signal="xi"`` compares ξ̂0 with the true ξ (reverse flatness map); ``"Lambda1"`` …
    ``"Lambda3"`` compare Λ̂_k with the true k-th derivative of q.

    Returns
    -------
    dict
        ``rms``, ``max`` (absolute, in the signal's unit), ``scale`` (max |truth| over the
        window), ``rms_rel`` = rms/scale, ``max_rel`` = max/scale; each (n,).
    """
    t = np.asarray(result.t, float)
    m = (t >= t0) & (t < t1)
    if signal == "xi":
        est, true = result.xi_hat[m], result.xi[m]
    elif signal in ("Lambda1", "Lambda2", "Lambda3"):
        k = int(signal[-1])
        est, true = result.estimates[m, :, k], result.true_jets[m, k]
    else:
        raise ValueError(f"signal must be 'xi' or 'Lambda1'…'Lambda3', got {signal!r}")
    if not np.any(m):
        raise ValueError(f"no samples in [{t0}, {t1})")
    d = est - true
    rms = np.sqrt(np.mean(d**2, axis=0))
    mx = np.max(np.abs(d), axis=0)
    scale = np.max(np.abs(true), axis=0)
    return {"rms": rms, "max": mx, "scale": scale, "rms_rel": rms / scale, "max_rel": mx / scale}


def _windows(windows) -> tuple[tuple[float, float], ...]:
    """``None`` → (), ``"paper"`` → Table 2's windows, else each (t0, t1) checked."""
    if windows is None:
        return ()
    if isinstance(windows, str):
        if windows != "paper":
            raise ValueError(f"windows must be None, 'paper' or a list of (t0, t1), got {windows!r}")
        return PAPER_WINDOWS
    out = []
    for w in windows:
        if len(w) != 2:
            raise ValueError(f"each window must be (t0, t1) [s], got {w!r}")
        out.append(_check_window(*w))
    return tuple(out)


#: Lists of floats with non-finite values as None (strict JSON): the one sanitiser, in ``_io``.
_json = _sanitize

#: How :meth:`RunMetrics.to_json` lists the windows: the whole run only, the windows that start
#: before the run's end (Table 2's on a short run), or every window asked for.
LISTINGS = ("run", "reached", "all")


@dataclass(frozen=True, eq=False)
class WindowMetrics:
    """IAE and ITAE of one window ``[t0, t1)`` [s], per joint, as integrated (not masked).

    Attributes
    ----------
    t0, t1 : float
        [s]
    covered : float
        Length of the window the samples cover [s] (:func:`integrate_abs_error`).
    iae : (n,) rad·s
    itae : (n,) rad·s²
    saturated : (n,)
        Share of the window's samples with τ_cmd ≠ τ (:func:`saturated_fraction`; NaN where the
        window holds no sample).
    """

    t0: float
    t1: float
    covered: float
    iae: np.ndarray
    itae: np.ndarray
    saturated: np.ndarray

    def reached(self, relative: float = 0.0) -> bool:
        """Whether the samples cover more than ``relative`` × the window's length."""
        return self.covered > relative * (self.t1 - self.t0)

    def masked(self, metric: str, relative: float = 0.0) -> np.ndarray:
        """``iae`` or ``itae``, NaN on every joint when the window is not :meth:`reached`."""
        v = getattr(self, metric)
        return v if self.reached(relative) else np.full(v.shape, np.nan)


@dataclass(frozen=True, eq=False)
class RunMetrics:
    """The tracking metrics of one run, per joint and per window, computed once
    (:meth:`compute`) and presented two ways: :meth:`to_json` (the ``metrics.json`` dict of
    ``flexjoint simulate``, as :func:`metrics` returns it) and :meth:`row` (the metric columns of
    a results table, named by :mod:`flexjoint.columns`).

    Attributes
    ----------
    robot, controller, scenario, status : str or None
        From the result (``status``: "ok", "diverged at …", "tracking lost at …").
    n : int
    joint_names : tuple of str
    dt : float or None
        Control period [s]; ``log_every`` (int or None) the logging decimation.
    rule : {"rectangle", "trapezoid"}
    wall_time_s : float or None
        The simulator's wall time.
    samples : int
        Logged samples.
    sample_period, t_start, t_end : float or None
        Δ = log_every·dt, the first sample time and t_last + Δ [s]; None without samples.
    run : WindowMetrics or None
        ``[t_start, t_end)``: the whole run.
    windows : tuple of WindowMetrics
        The windows asked for.
    listed : {"run", "reached", "all"}
        Which windows :meth:`to_json` lists (:data:`LISTINGS`).
    last : float
        Length of the final interval [s] for the errors "last".
    last_interval : (2,) s
    max_abs_error_last, rms_error_last, max_abs_error : (n,) rad
        Over the last ``last`` seconds (``t_k ≥ t_end − last``), and over the whole run.
    chattering : (n,) N·m/s
        :func:`chattering` over the run.
    max_abs_tau, max_abs_tau_cmd : (n,) N·m
        max |τ| applied and max |τ_cmd| commanded.
    saturated_fraction : (n,)
        Over the whole run.
    """

    robot: Any
    controller: Any
    scenario: Any
    status: str
    n: int
    joint_names: tuple[str, ...]
    dt: Any
    log_every: Any
    rule: str
    wall_time_s: Any
    samples: int
    sample_period: float | None = None
    t_start: float | None = None
    t_end: float | None = None
    run: WindowMetrics | None = None
    windows: tuple[WindowMetrics, ...] = ()
    listed: str = "run"
    last: float = 1.0
    last_interval: tuple[float, float] | None = None
    max_abs_error_last: np.ndarray | None = None
    rms_error_last: np.ndarray | None = None
    max_abs_error: np.ndarray | None = None
    chattering: np.ndarray | None = None
    max_abs_tau: np.ndarray | None = None
    max_abs_tau_cmd: np.ndarray | None = None
    saturated_fraction: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @classmethod
    def compute(cls, result, windows: str | Iterable[Sequence[float]] | None = None, *,
                rule: str = "rectangle", last: float = 1.0, listed: str | None = None) -> "RunMetrics":
        """The metrics of a :class:`~flexjoint.simulate.SimulationResult`.

        Parameters
        ----------
        result : SimulationResult
        windows : None, "paper" or iterable of (t0, t1)
            IAE/ITAE windows [s] (``"paper"``: Table 2's [0, 10), [10, 30), [30, 50)).
        rule : {"rectangle", "trapezoid"}
            Quadrature on the sample grid (module docstring).
        last : float
            Length [s] of the final interval of ``max_abs_error_last``.
        listed : {"run", "reached", "all"}, optional
            What :meth:`to_json` lists under ``windows``; default "run" for None, "reached"
            for "paper" (the windows that start before the run's end), else "all".
        """
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        wins = _windows(windows)
        listed = listed or ("run" if windows is None else "reached" if isinstance(windows, str) else "all")
        if listed not in LISTINGS:
            raise ValueError(f"listed must be one of {LISTINGS}, got {listed!r}")
        meta = dict(getattr(result, "meta", {}) or {})
        t = np.asarray(result.t, float)
        head = dict(robot=meta.get("robot"), controller=meta.get("controller"), scenario=meta.get("scenario"),
                    status=result.status, n=int(result.q.shape[1]), joint_names=tuple(result.joint_names),
                    dt=meta.get("dt"), log_every=meta.get("log_every"), rule=rule,
                    wall_time_s=meta.get("wall_time_s"), samples=int(t.size), listed=listed, last=float(last))
        if t.size == 0:  # nothing logged: every window is empty
            nan = np.full(head["n"], np.nan)
            return cls(**head, windows=tuple(WindowMetrics(w0, w1, 0.0, nan, nan, nan) for w0, w1 in wins))
        dp = sample_period(result)
        t_start, t_end = float(t[0]), float(t[-1]) + dp
        e = result.error

        def window(w0: float, w1: float) -> WindowMetrics:
            wi, wt, wc = integrate_abs_error(t, e, w0, w1, rule=rule, period=dp)
            return WindowMetrics(w0, w1, wc, wi, wt, saturated_fraction(result, w0, w1))

        return cls(**head, sample_period=dp, t_start=t_start, t_end=t_end, run=window(t_start, t_end),
                   windows=tuple(window(*w) for w in wins),
                   **_error_and_torque_summary(result, t, e, t_start, t_end, float(last)))

    def to_json(self) -> dict[str, Any]:
        """The ``metrics.json`` dict (JSON-ready: per-joint lists in joint order, non-finite
        numbers None); the keys are listed under :func:`metrics`."""
        base: dict[str, Any] = {
            "robot": self.robot, "controller": self.controller, "scenario": self.scenario,
            "status": self.status, "ok": self.ok, "n": self.n, "joint_names": list(self.joint_names),
            "dt": self.dt, "log_every": self.log_every, "integration_rule": self.rule,
            "wall_time_s": self.wall_time_s,
        }
        if self.run is None:
            base.update({"sample_period": None, "t_start": None, "t_end": None, "iae": None,
                         "itae": None, "windows": []})
            return _json(base)
        if self.listed == "run":
            shown = (self.run,)
        else:
            shown = tuple(w for w in self.windows if self.listed == "all" or w.t0 < self.t_end)
        base.update({
            "sample_period": self.sample_period, "t_start": self.t_start, "t_end": self.t_end,
            "iae": self.run.iae, "itae": self.run.itae, "covered": self.run.covered,
            "windows": [{"t0": w.t0, "t1": w.t1, "covered": w.covered, "iae": w.masked("iae"),
                         "itae": w.masked("itae")} for w in shown],
            "last_interval": list(self.last_interval), "max_abs_error_last": self.max_abs_error_last,
            "rms_error_last": self.rms_error_last, "max_abs_error": self.max_abs_error,
            "chattering_index": self.chattering if self.samples >= 2 else np.full(self.n, np.nan),
            "max_abs_tau": self.max_abs_tau, "saturated_fraction": self.saturated_fraction,
        })
        return _json(base)

    def row(self) -> dict[str, float]:
        """The metric columns of a results table (:func:`flexjoint.columns.metric_columns` of
        :attr:`windows`): IAE, ITAE (NaN for a window the samples do not cover beyond rounding,
        1e-9 of its length) and the saturated share per window and joint; max |e| over the last
        second, max |τ_cmd| and the chattering index per joint; ``t_end`` (0 without samples).

        Raises
        ------
        ValueError
            When computed with ``last`` ≠ 1 s (the column is the last second's).
        """
        if self.last != 1.0:
            raise ValueError(f"the table's max |e| column is over the last 1 s; these metrics use {self.last:g} s")
        n, nan = self.n, np.full(self.n, np.nan)
        row: dict[str, float] = {}
        for w in self.windows:
            for metric, values in (("iae", w.masked("iae", 1e-9)), ("itae", w.masked("itae", 1e-9)),
                                   ("sat", w.saturated)):
                row.update({columns.column(metric, j, (w.t0, w.t1)): float(values[j]) for j in range(n)})
        for metric, values in (("max_abs_error_last_1s", self.max_abs_error_last),
                               ("max_abs_tau_cmd", self.max_abs_tau_cmd), ("chattering", self.chattering)):
            v = nan if values is None else values
            row.update({columns.column(metric, j): float(v[j]) for j in range(n)})
        row[columns.T_END] = float(self.t_end) if self.t_end is not None else 0.0
        return row


def metrics(
    result,
    windows: str | Iterable[Sequence[float]] | None = None,
    *,
    rule: str = "rectangle",
    last: float = 1.0,
) -> dict[str, Any]:
    """Tracking metrics of a :class:`~flexjoint.simulate.SimulationResult`, JSON-ready
    (:meth:`RunMetrics.compute` then :meth:`RunMetrics.to_json`).

    Parameters
    ----------
    result : SimulationResult
    windows : None, "paper" or iterable of (t0, t1)
        Extra IAE/ITAE windows [s]; ``"paper"`` = Table 2's [0, 10), [10, 30), [30, 50) (those
        that start before the run's end). The whole run is always reported at the top level.
    rule : {"rectangle", "trapezoid"}
        Quadrature on the sample grid (module docstring).
    last : float
        Length [s] of the final interval for ``max_abs_error_last``.

    Returns
    -------
    dict
        Per-joint values are lists in the order of ``joint_names``; non-finite numbers are None.

        - ``robot, controller, scenario, status, ok, n, joint_names``
        - ``dt, log_every, sample_period`` [s], ``t_start, t_end`` [s] (``t_end = t_last + Δ``),
          ``integration_rule``
        - ``iae`` [rad·s], ``itae`` [rad·s²], ``covered`` [s]: the whole run ``[t_start, t_end)``
        - ``windows``: list of ``{t0, t1, covered, iae, itae}`` (without ``windows``: the whole run)
        - ``max_abs_error_last`` [rad] and ``rms_error_last`` [rad] over ``last_interval``
          ``[t_end − last, t_end)``
        - ``max_abs_error`` [rad] over the whole run
        - ``chattering_index`` [N·m/s] (total variation of τ per second, :func:`chattering`)
        - ``max_abs_tau`` [N·m], ``saturated_fraction`` (share of samples with τ_cmd ≠ τ)
        - ``wall_time_s``: the simulator's wall time (``result.meta``)
    """
    return RunMetrics.compute(result, windows, rule=rule, last=last).to_json()


def _error_and_torque_summary(result, t: np.ndarray, e: np.ndarray, t_start: float, t_end: float,
                              last: float) -> dict[str, Any]:
    """Errors over the last ``last`` seconds and the whole run, chattering, torque and saturation."""
    m_last = t >= t_end - last - 1e-12
    return {
        "last_interval": (max(t_start, t_end - last), t_end),
        "max_abs_error_last": np.max(np.abs(e[m_last]), axis=0),
        "rms_error_last": np.sqrt(np.mean(e[m_last] ** 2, axis=0)),
        "max_abs_error": np.max(np.abs(e), axis=0),
        "chattering": chattering(result),
        "max_abs_tau": np.max(np.abs(result.tau), axis=0),
        "max_abs_tau_cmd": np.max(np.abs(result.tau_cmd), axis=0),
        "saturated_fraction": saturated_fraction(result),
    }
