"""One run of the reproduction, summarised: :class:`RunSummary` (its Table 2 metrics per window
from the results table, its saturation shares and torque peaks from the kept result), and the
small arithmetic every finding shares (per-joint vectors, ratios, stretches of a time grid).

Per-joint values are tuples of Python floats (:data:`Vec`), joints in order; a metric the run
does not reach (a window past its end) is None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from ... import paper
from ...metrics import saturated_fraction
from ..case import Case
from ...columns import column

__all__ = ["Vec", "Window", "WindowMetrics", "RunSummary", "summarise", "metric", "vec", "ratio",
           "ratios", "segments", "plant_of"]

#: Per-joint values [q1, …, qn].
Vec = tuple[float, ...]
#: A window [t0, t1) [s].
Window = tuple[float, float]


def vec(values: Iterable) -> Vec:
    """``values`` as a tuple of Python floats."""
    return tuple(float(v) for v in values)


def ratio(a: float | None, b: float | None) -> float | None:
    """``a / b``, or None when either is missing, ``b`` is 0 or the quotient is not finite."""
    if a is None or b is None or not b or not math.isfinite(a / b):
        return None
    return a / b


def ratios(ours: Sequence[float] | None, ref: Sequence[float] | None) -> tuple[float | None, ...] | None:
    """Per-joint ``ours / ref`` (None for a joint whose reference is 0); None if either is missing."""
    if ours is None or ref is None:
        return None
    return tuple(o / p if p else None for o, p in zip(ours, ref))


def segments(t: np.ndarray, mask: np.ndarray, step: float) -> tuple[Window, ...]:
    """Contiguous stretches ``[a, b)`` of ``t[mask]`` on a grid of ``step`` [s] (gaps larger than
    1.5 steps split)."""
    tt = t[mask]
    if tt.size == 0:
        return ()
    cut = np.where(np.diff(tt) > 1.5 * step)[0]
    return tuple((float(a), float(b)) for a, b in zip(np.r_[tt[0], tt[cut + 1]], np.r_[tt[cut], tt[-1]] + step))


def plant_of(robot: str) -> str:
    """The reproduction's plant name of a case's robot source (the source itself if none)."""
    return next((p for p, src in paper.PLANTS.items() if src == robot), robot)


def metric(row, name: str, w: Window, n: int) -> Vec | None:
    """A run's metric ``name`` ("iae", "itae") per joint on window ``w`` from its results-table
    row; None when the run does not reach the window."""
    v = vec(row[column(name, j, w)] for j in range(n))
    return None if any(math.isnan(x) for x in v) else v


@dataclass(frozen=True)
class WindowMetrics:
    """IAE [rad·s] and ITAE [rad·s²] per joint on one window (None: not reached)."""

    window: Window
    iae: Vec | None
    itae: Vec | None


@dataclass(frozen=True)
class RunSummary:
    """One run as the findings read it.

    Attributes
    ----------
    label : str
        Display text.
    plant : str
    case : Case
    status : str
        "ok", or why the run stopped.
    wall_time_s : float
    windows : tuple of WindowMetrics
        Table 2's windows, in order.
    saturated : tuple of Vec
        Share of the samples per window where the torque saturated (τ_cmd ≠ τ), NaN where the
        window holds no sample (:func:`flexjoint.metrics.saturated_fraction`).
    samples : int
        Logged samples.
    max_abs_tau_cmd, max_abs_tau_v : Vec or None
        max |τ_cmd| [N·m] and max |τ_v| over the run (None without samples).
    """

    label: str
    plant: str
    case: Case
    status: str
    wall_time_s: float
    windows: tuple[WindowMetrics, ...]
    saturated: tuple[Vec, ...]
    samples: int
    max_abs_tau_cmd: Vec | None
    max_abs_tau_v: Vec | None

    def iae(self, w: Window) -> Vec | None:
        """The IAE on window ``w`` (one of :attr:`windows`)."""
        return next(m.iae for m in self.windows if m.window == tuple(w))

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def summarise(rep, label: str, case: Case) -> RunSummary:
    """The :class:`RunSummary` of ``case`` in the reproduction ``rep`` (its table row and kept
    result)."""
    row, res = rep.row(case), rep.result(case)
    plant = plant_of(case.robot)
    n = rep.models[plant].n if plant in rep.models else res.n
    windows = tuple(WindowMetrics(w, metric(row, "iae", w, n), metric(row, "itae", w, n)) for w in paper.WINDOWS)
    samples = len(res.t)

    def peak(a) -> Vec | None:
        return vec(np.max(np.abs(a), axis=0)) if samples else None

    return RunSummary(label, plant, case, str(row["status"]), float(row["wall_time_s"]), windows,
                      tuple(vec(saturated_fraction(res, *w)) for w in paper.WINDOWS), samples,
                      peak(res.tau_cmd), peak(res.tau_v))
