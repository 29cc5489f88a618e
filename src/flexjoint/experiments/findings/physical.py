"""The physical two-link plant's findings: gravity against the torque limit, ξ's size, its runs
and checks (no torque limit, no ΔJ), and what the frozen-time analysis says (and does not
predict) there."""

from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np

from ... import paper
from ..case import Case
from .investigation import iae_of
from .runs import RunSummary, Vec, Window, summarise, vec

__all__ = ["EARLY_SECONDS", "NoLimit", "PhysicalFindings", "physical"]

#: The start-up transient [s] whose commanded torque peak is reported.
EARLY_SECONDS = 2.0


@dataclass(frozen=True)
class NoLimit:
    """The run without a torque limit: first-window IAE against the faithful run's, the faithful
    run's commanded torque peak [N·m] in the first ``early_seconds`` [s], and the run's status."""

    iae: Vec
    faithful_iae: Vec
    early_seconds: float
    early_peak: Vec
    status: str


@dataclass(frozen=True)
class PhysicalFindings:
    """The physical plant's findings.

    Attributes
    ----------
    gravity_q0_abs, gravity_max : Vec
        |G(q = 0)| and max |G| along the reference [N·m].
    torque_limit, headroom : float
        The |τ| bound and what joint 1 has left of it at rest [N·m].
    xi_median, xi_max : float
        Median and max |ξ| of the faithful run [rad/s⁴].
    rows : tuple of RunSummary
        Proposed, ADRC (as Table 2) and the checks.
    no_limit : NoLimit or None
    shrink : tuple of (window, factor) or None
        Mean over the joints of IAE(faithful)/IAE(no ΔJ) per window after the first; None
        without the no-ΔJ check.
    alpha_min, alpha_max : float
        Range of α/α0 along the reference.
    unstable_m5_s, unstable_m1_s, span_s : float
        Time [s] the frozen loop with GPIO m = 5 / the ESO is unstable, of ``span_s``.
    growth_m5_max, t_growth_m5_max, growth_m1_max : float
        Largest frozen growth rates [1/s] and where [s].
    gravity_joint1 : float
        |G_1(q = 0)| [N·m].
    median_error_unstable : float
        Median over the flagged-unstable times of the faithful run's max_j |e_j| [rad].
    """

    gravity_q0_abs: Vec
    gravity_max: Vec
    torque_limit: float
    headroom: float
    xi_median: float
    xi_max: float
    rows: tuple[RunSummary, ...]
    no_limit: NoLimit | None
    shrink: tuple[tuple[Window, float], ...] | None
    alpha_min: float
    alpha_max: float
    unstable_m5_s: float
    span_s: float
    growth_m5_max: float
    t_growth_m5_max: float
    unstable_m1_s: float
    growth_m1_max: float
    gravity_joint1: float
    median_error_unstable: float


def _no_limit(rep, faithful: Case) -> NoLimit | None:
    nl = rep.plan.variant("physical", torque_limit=None)
    w1 = paper.WINDOWS[0]
    x, b = (iae_of(rep, nl.case, w1), iae_of(rep, faithful, w1)) if nl else (None, None)
    if not (x and b):
        return None
    mp = rep.result(faithful)
    early = mp.t < EARLY_SECONDS
    return NoLimit(x, b, EARLY_SECONDS, vec(np.max(np.abs(mp.tau_cmd[early]), axis=0)), str(rep.row(nl.case)["status"]))


def _shrink(rep, faithful: Case) -> tuple[tuple[Window, float], ...] | None:
    nj = rep.plan.variant("physical", variation="paper-no-dJ")
    if nj is None:
        return None
    out = []
    for w in paper.WINDOWS[1:]:
        a, b = iae_of(rep, faithful, w), iae_of(rep, nj.case, w)
        if b and a:
            out.append((w, float(np.mean(np.array(a) / np.array(b)))))
    return tuple(out)


def _median_error_unstable(res, t: np.ndarray, growth: np.ndarray) -> float:
    unst = np.interp(res.t, t, growth) > 0 if len(res.t) else np.zeros(0, bool)
    return float(np.median(np.abs(res.error[unst]).max(axis=1))) if np.any(unst) else math.nan


def physical(rep, runs: tuple[RunSummary, ...]) -> PhysicalFindings:
    """The physical plant's findings of ``rep`` (with physical checks and an analysis); ``runs``
    the summaries of ``rep.plan.physical_checks``, in order."""
    plan, a = rep.plan, rep.analysis
    pa, g0 = a.plants["physical"], rep.models["physical"].gravity_q0
    mp_case, ma_case = plan.main[("physical", "proposed")], plan.main[("physical", "ADRC")]
    mp = rep.result(mp_case)
    xi = np.abs(mp.xi[np.isfinite(mp.xi)]) if mp.xi.size else np.array([np.nan])
    rows = (summarise(rep, "proposed (as Table 2)", mp_case), summarise(rep, "ADRC (as Table 2)", ma_case),
            *runs)
    t, g5, g1, ar, step = a.t, pa.growth_m5, pa.growth_m1, pa.alpha_ratio, a.step
    lim = pa.torque_limit
    return PhysicalFindings(
        vec(np.abs(g0)), vec(pa.gravity_max), lim, float(lim - abs(g0[0])), float(np.median(xi)), float(xi.max()),
        rows, _no_limit(rep, mp_case), _shrink(rep, mp_case), float(ar.min()), float(ar.max()),
        np.count_nonzero(g5 > 0) * step, float(t[-1] + step), float(g5.max()), float(t[g5.argmax()]),
        np.count_nonzero(g1 > 0) * step, float(g1.max()), float(abs(g0[0])),
        _median_error_unstable(mp, t, g5))
