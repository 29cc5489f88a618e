r"""Why the proposed scheme's 10–30 s window departs from the paper (printed plant): where the
error is, what it is not (disturbances, saturation), what it is (α/α0 beyond the GPIO(m = 5)
loop's input-gain margin, eq. 4), the candidates the variant runs rule out, and the data of the
investigation figure.

Every quantity is computed here from the reproduction's runs and its analysis
(:class:`~flexjoint.experiments.reproduce.Analysis`); the renderers only format them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ... import paper
from ...metrics import saturated_fraction
from ..case import Case
from .runs import RunSummary, Vec, Window, metric, plant_of, ratio, segments, vec

__all__ = ["Margins", "margins", "Compared", "InvestigationRow", "ErrorLocation", "SaturationRole",
           "GainDrift", "NoDeltaJ", "DiscretizationRun", "DiscretizationCheck", "StartCheck",
           "BandwidthCheck", "Curve", "InvestigationFigure", "Investigation", "investigation", "iae_of"]


@dataclass(frozen=True)
class Margins:
    """The chain model's stable α/α0 intervals with the paper's gains (ω_o, ω_c [rad/s]).

    ``by_order``: GPIO order m → (lo, hi); ``widths``: m → hi − lo; ``m5_by_omega_o``: ω_o →
    (lo, hi) for m = 5."""

    omega_o: float
    omega_c: float
    by_order: Mapping[int, tuple[float, float]]
    widths: Mapping[int, float]
    m5_by_omega_o: Mapping[float, tuple[float, float]]


def margins(analysis) -> Margins:
    """The :class:`Margins` of an :class:`~flexjoint.experiments.reproduce.Analysis`."""
    mg = analysis.margins
    return Margins(analysis.omega_o, analysis.omega_c, dict(mg), {m: y - x for m, (x, y) in mg.items()},
                   dict(analysis.margins_m5_omega_o))


def iae_of(rep, case: Case | None, w: Window) -> Vec | None:
    """The IAE per joint of ``case`` (a run of ``rep``) on window ``w``; None if no such run or
    window."""
    if case is None:
        return None
    return metric(rep.row(case), "iae", w, rep.models[plant_of(case.robot)].n)


def _per_joint(x: Vec, ref: Vec) -> tuple[float | None, ...]:
    return tuple(ratio(a, b) for a, b in zip(x, ref))


@dataclass(frozen=True)
class Compared:
    """A variant's IAE per joint against a reference IAE, with the ratios variant/reference."""

    iae: Vec
    ref: Vec
    ratios: tuple[float | None, ...]

    @classmethod
    def of(cls, x: Vec, ref: Vec) -> "Compared":
        return cls(x, ref, _per_joint(x, ref))


@dataclass(frozen=True)
class InvestigationRow:
    """A variant run and its saturation share inside the stretch (None without samples)."""

    run: RunSummary
    saturated_in_stretch: Vec | None


@dataclass(frozen=True)
class ErrorLocation:
    """Where the faithful run's 10–30 s error is: ``iae_share_percent`` of the window's IAE
    falls in the stretch; max |e| [rad] elsewhere in the window spans ``outside_min`` …
    ``outside_max``; in the stretch the commanded torque peaks at ``tau_peak`` [N·m],
    ``tau_over_limit`` times the limit ``torque_limit``, and saturates on ``saturated``."""

    iae_share_percent: float
    outside_min: float
    outside_max: float
    tau_peak: float
    tau_over_limit: float
    torque_limit: float
    saturated: Vec


@dataclass(frozen=True)
class SaturationRole:
    """The runs that show saturation bounds the error: the no-limit run's status, anti-windup
    against the faithful run, and the λ ablation (``lam`` None when not run)."""

    no_limit_status: str
    anti_windup: Compared | None
    lam: float | None
    lam_iae: Vec | None
    faithful_lam: float


@dataclass(frozen=True)
class GainDrift:
    """α/α0 along the reference (overall and in the stretch), the J(t) minimum behind it
    (J [kg·m²] at ``t_J_min`` [s]), the share ΔK and Δm add (``others_percent``), and the
    frozen full-plant growth rates [1/s] with GPIO m = 5 (unstable stretches) and the ESO."""

    min: float
    max: float
    stretch_min: float
    stretch_max: float
    excess_percent: float
    J_min: float
    t_J_min: float
    J0_over_J: float
    others_percent: float
    growth_m5_max: float
    t_growth_m5_max: float
    unstable_m5: tuple[Window, ...]
    growth_m1_max: float


@dataclass(frozen=True)
class NoDeltaJ:
    """The no-ΔJ run: ``run`` False when not in the plan; ``iae`` None when it does not reach
    10–30 s; its ratios to the paper's and saturation share in the stretch."""

    run: bool
    iae: Vec | None
    paper_ratios: tuple[float | None, ...] | None
    saturated: Vec | None


@dataclass(frozen=True)
class DiscretizationRun:
    discretization: str
    iae_first: Vec | None
    iae_last: Vec | None


@dataclass(frozen=True)
class DiscretizationCheck:
    """Other GPIO discretizations: the largest relative change of the 10–30 s IAE [%] and each
    one's first- and last-window IAE against the faithful run's."""

    max_change_percent: float
    runs: tuple[DiscretizationRun, ...]
    faithful: DiscretizationRun


@dataclass(frozen=True)
class StartCheck:
    """The other start: first-window IAE and ratios to the paper's for both starts, and the
    10–30 s IAE of both."""

    start: str
    iae_first: Vec
    paper_ratios: tuple[float | None, ...]
    other_start: str
    other_iae_first: Vec
    other_paper_ratios: tuple[float | None, ...]
    iae_second: Vec | None
    other_iae_second: Vec | None


@dataclass(frozen=True)
class BandwidthCheck:
    """A faster observer (ω_o [rad/s]): its 10–30 s IAE against the faithful run's and the paper's."""

    omega_o: float
    iae: Vec
    faithful_ratios: tuple[float | None, ...]
    paper_ratios: tuple[float | None, ...]


@dataclass(frozen=True, eq=False)
class Curve:
    """max_j |e_j| [rad] of one run over its logged times ``t`` [s]; ``key`` names its role."""

    key: str
    label: str
    t: np.ndarray
    max_abs_error: np.ndarray


@dataclass(frozen=True, eq=False)
class InvestigationFigure:
    """The investigation figure's data: (a) the band of eig(α α0⁻¹) on the analysis grid ``t``
    against the m = 5 and m = 1 margins, with the frozen growth rates; (b) the variants'
    :class:`Curve`; (c) the faithful run's commanded torque (``time``, ``tau_cmd`` (T, n)) and
    the limit [N·m]."""

    plant: str
    t: np.ndarray
    alpha_lo: np.ndarray
    alpha_hi: np.ndarray
    margin_m5: tuple[float, float]
    margin_m1: tuple[float, float]
    omega_o: float
    omega_c: float
    growth_m5: np.ndarray
    growth_m1: np.ndarray
    curves: tuple[Curve, ...]
    time: np.ndarray
    tau_cmd: np.ndarray
    torque_limit: float


@dataclass(frozen=True, eq=False)
class Investigation:
    """The investigation of the printed plant (see the module docstring).

    ``duration`` [s] of the variant runs; ``paper_first``/``paper_second`` the paper's
    proposed-scheme IAE on 0–10 s and 10–30 s; ``stretch`` the part of 10–30 s where α/α0
    exceeds the m = 5 margin (the whole window if it never does)."""

    duration: float
    faithful: Case
    windows: tuple[Window, ...]
    paper_first: Vec
    paper_second: Vec
    stretch: Window
    rows: tuple[InvestigationRow, ...]
    location: ErrorLocation | None
    no_disturbance: Compared | None
    saturation: SaturationRole | None
    drift: GainDrift
    no_dj: NoDeltaJ
    discretization: DiscretizationCheck | None
    start: StartCheck | None
    bandwidth: BandwidthCheck | None
    figure: InvestigationFigure


def _stretch(analysis, plant: str) -> Window | None:
    """The first stretch inside 10–30 s where α/α0 exceeds the GPIO(m = 5) loop's upper margin."""
    t, ar = analysis.t, analysis.plants[plant].alpha_ratio
    hi5 = analysis.margins[5][1]
    w = paper.WINDOWS[1]
    segs = segments(t, (ar[:, -1] > hi5) & (t >= w[0]) & (t < w[1]), analysis.step)
    return segs[0] if segs else None


def _abs_err_in(res, t0: float, t1: float) -> np.ndarray:
    m = (res.t >= t0) & (res.t < t1)
    return np.abs(res.error[m]).max(axis=1) if np.any(m) else np.array([np.nan])


def _iae_share(res, a: float, b: float, w: Window) -> float:
    """Share of the window's IAE (all joints) that falls in [a, b)."""
    e = np.abs(res.error).sum(axis=1)
    inw = (res.t >= w[0]) & (res.t < w[1])
    ins = inw & (res.t >= a) & (res.t < b)
    return float(e[ins].sum() / e[inw].sum()) if e[inw].sum() > 0 else math.nan


def _location(rep, faithful: Case, stretch: Window, limit: float) -> ErrorLocation | None:
    w2 = paper.WINDOWS[1]
    sa, sb = stretch
    fres = rep.result(faithful)
    outside = np.r_[_abs_err_in(fres, w2[0], sa), _abs_err_in(fres, sb, w2[1])]
    m_s = (fres.t >= sa) & (fres.t < sb)
    tau_peak = float(np.max(np.abs(fres.tau_cmd[m_s]))) if np.any(m_s) else math.nan
    if iae_of(rep, faithful, w2) is None or not np.isfinite(outside).any():
        return None
    return ErrorLocation(100 * _iae_share(fres, sa, sb, w2), float(np.nanmin(outside)), float(np.nanmax(outside)),
                         tau_peak, tau_peak / limit, limit, vec(saturated_fraction(fres, sa, sb)))


def _saturation(rep, faithful: Case) -> SaturationRole | None:
    plan, w2 = rep.plan, paper.WINDOWS[1]
    nl = plan.variant(torque_limit=None)
    if nl is None:
        return None
    ff = iae_of(rep, faithful, w2)
    aw = plan.variant(anti_windup="clamp")
    x = iae_of(rep, aw.case if aw is not None else None, w2)
    lam_v = next((v for v in plan.ablations.get("printed", ())
                  if v.case.lam != faithful.lam and v.case.scheme == "csmc"), None)
    return SaturationRole(str(rep.row(nl.case)["status"]),
                          Compared.of(x, ff) if x is not None and ff is not None else None,
                          lam_v.case.lam if lam_v is not None else None,
                          iae_of(rep, lam_v.case, w2) if lam_v is not None else None, faithful.lam)


def _drift(analysis, stretch: Window) -> GainDrift:
    pa, t = analysis.plants["printed"], analysis.t
    ar, J, J0 = pa.alpha_ratio, pa.J, pa.J0
    sel = (t >= stretch[0]) & (t < stretch[1])
    k = int(np.argmin(J[:, 0]))
    jr = float(J0[0] / J[k, 0])
    g5, g1 = pa.growth_m5, pa.growth_m1
    return GainDrift(float(ar.min()), float(ar.max()), float(ar[sel].min()), float(ar[sel].max()),
                     float(100 * (ar.max() - 1)), float(J[k, 0]), float(t[k]), jr, 100 * float(ar.max() / jr - 1.0),
                     float(g5.max()), float(t[g5.argmax()]), segments(t, g5 > 0, analysis.step), float(g1.max()))


def _no_dj(rep, stretch: Window, pap2: Vec) -> NoDeltaJ:
    nj = rep.plan.variant(variation="paper-no-dJ")
    x = iae_of(rep, nj.case if nj is not None else None, paper.WINDOWS[1])
    if not x:
        return NoDeltaJ(nj is not None, None, None, None)
    return NoDeltaJ(True, x, _per_joint(x, pap2), vec(saturated_fraction(rep.result(nj.case), *stretch)))


def _discretization(rep, faithful: Case) -> DiscretizationCheck | None:
    w1, w2, w3 = paper.WINDOWS
    discs = rep.plan.varying("discretization")
    ref = iae_of(rep, faithful, w2)
    devs: list[float] = []
    for v in discs if ref is not None else ():
        x = iae_of(rep, v.case, w2)
        if x is not None:
            devs += [abs(x[j] / ref[j] - 1) for j in range(len(ref))]
    if not devs:
        return None
    runs = tuple(DiscretizationRun(v.case.discretization, iae_of(rep, v.case, w1), iae_of(rep, v.case, w3))
                 for v in discs)
    return DiscretizationCheck(100 * max(devs), runs, DiscretizationRun(
        faithful.discretization, iae_of(rep, faithful, w1), iae_of(rep, faithful, w3)))


def _start(rep, faithful: Case, pap1: Vec) -> StartCheck | None:
    w1, w2 = paper.WINDOWS[:2]
    sv = next(iter(rep.plan.varying("start")), None)
    a0 = iae_of(rep, faithful, w1)
    b0 = iae_of(rep, sv.case, w1) if sv is not None else None
    if a0 is None or b0 is None:
        return None
    return StartCheck(faithful.start, a0, _per_joint(a0, pap1), sv.case.start, b0, _per_joint(b0, pap1),
                      iae_of(rep, faithful, w2), iae_of(rep, sv.case, w2))


def _bandwidth(rep, faithful: Case, pap2: Vec) -> BandwidthCheck | None:
    w2 = paper.WINDOWS[1]
    ov = next(iter(rep.plan.varying("omega_o")), None)
    x = iae_of(rep, ov.case, w2) if ov is not None else None
    ref = iae_of(rep, faithful, w2)
    if x is None or ref is None:
        return None
    return BandwidthCheck(ov.case.omega_o, x, _per_joint(x, ref), _per_joint(x, pap2))


def _figure(rep, plant: str = "printed") -> InvestigationFigure:
    plan, a = rep.plan, rep.analysis
    pa = a.plants[plant]
    adrc = next((v for v in plan.investigation if v.case == plan.main[(plant, "ADRC")]), None)
    curves = []
    for key, v in (("adrc", adrc), ("anti-windup", plan.variant(anti_windup="clamp")), ("faithful", plan.variant()),
                   ("no-disturbance", plan.variant(disturbance_scale=0.0)),
                   ("no-dJ", plan.variant(variation="paper-no-dJ"))):
        if v is None or not len(rep.result(v.case).t):
            continue
        r = rep.result(v.case)
        curves.append(Curve(key, v.label, r.t, np.abs(r.error).max(axis=1)))
    r = rep.result(plan.main[(plant, "proposed")])
    return InvestigationFigure(plant, a.t, pa.alpha_ratio[:, 0], pa.alpha_ratio[:, -1], tuple(a.margins[5]),
                               tuple(a.margins[1]), a.omega_o, a.omega_c, pa.growth_m5, pa.growth_m1,
                               tuple(curves), r.t, r.tau_cmd, pa.torque_limit)


def investigation(rep, runs: tuple[RunSummary, ...]) -> Investigation:
    """The investigation of ``rep`` (a :class:`~flexjoint.experiments.reproduce.Reproduction`
    with investigation runs and an analysis); ``runs`` the summaries of ``rep.plan.investigation``,
    in order."""
    plan, a = rep.plan, rep.analysis
    faithful = plan.main[("printed", "proposed")]
    w1, w2 = paper.WINDOWS[:2]
    pap1, pap2 = (tuple(paper.table2_cell("proposed", w)[0]) for w in (w1, w2))
    stretch = _stretch(a, "printed") or w2
    rows = []
    for s in runs:
        rows.append(InvestigationRow(s, vec(saturated_fraction(rep.result(s.case), *stretch)) if s.samples else None))
    nd = plan.variant(disturbance_scale=0.0)
    ff, x = iae_of(rep, faithful, w2), iae_of(rep, nd.case if nd is not None else None, w2)
    return Investigation(
        plan.investigation_duration, faithful, tuple(paper.WINDOWS), pap1, pap2, stretch, tuple(rows),
        _location(rep, faithful, stretch, a.plants["printed"].torque_limit),
        Compared.of(x, ff) if x is not None and ff is not None else None, _saturation(rep, faithful),
        _drift(a, stretch), _no_dj(rep, stretch, pap2), _discretization(rep, faithful), _start(rep, faithful, pap1),
        _bandwidth(rep, faithful, pap2), _figure(rep))
