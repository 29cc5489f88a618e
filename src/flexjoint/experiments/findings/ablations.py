"""The ablations' findings per plant: each run's IAE per window and in total, its chattering
index and saturation share; the observer's and the sliding term's shares of the IAE (ADRC m = 1
→ ADRC m = 5 → CSMC m = 5, eq. 14); the smallest total IAE."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import paper
from ...metrics import chattering, saturated_fraction
from .runs import RunSummary, Vec, Window, summarise, vec

__all__ = ["AblationRun", "SplitRow", "PlantAblations", "ablations"]


@dataclass(frozen=True)
class AblationRun:
    """One ablation run.

    Attributes
    ----------
    run : RunSummary
    law : str
        The controller class ("CSMC", "ADRC", "SMC", "BLSMC").
    m : int
        GPIO order.
    anti_windup : str or None
    lam : float
        CSMC's λ (the case's value for the other laws).
    total_iae : tuple of float or None
        IAE summed over the joints, per window (None: not reached).
    sum_iae : float
        The reached windows' total.
    chattering : Vec
        Chattering index [N·m/s] (:func:`flexjoint.metrics.chattering`).
    saturated : Vec or None
        Share of the run's samples with τ_cmd ≠ τ (None without samples).
    """

    run: RunSummary
    law: str
    m: int
    anti_windup: str | None
    lam: float
    total_iae: tuple[float | None, ...]
    sum_iae: float
    chattering: Vec
    saturated: Vec | None


@dataclass(frozen=True)
class SplitRow:
    """One window's total IAE for ADRC m = 1, ADRC m = 5 and CSMC m = 5, and the differences:
    the observer's share (m = 1 → 5) and the sliding term's (ADRC → CSMC, same GPIO and H)."""

    window: Window
    adrc_m1: float
    adrc_m5: float
    csmc_m5: float
    observer: float
    sliding: float


@dataclass(frozen=True)
class PlantAblations:
    """A plant's ablation runs; ``split`` None unless ADRC m = 1, m = 5 and the paper's CSMC
    m = 5 all ran; ``best`` (label, ΣIAE) among the finished runs with ``paper_choice`` the
    paper's CSMC m = 5's ΣIAE (both None without that run)."""

    plant: str
    log_every: int
    runs: tuple[AblationRun, ...]
    split: tuple[SplitRow, ...] | None
    best: tuple[str, float] | None
    paper_choice: float | None


def _run(rep, v) -> AblationRun:
    c, res = v.case, rep.result(v.case)
    s = summarise(rep, v.label, c)
    total = tuple(None if m.iae is None else float(np.sum(m.iae)) for m in s.windows)
    return AblationRun(s, paper.SCHEMES[c.scheme].law, c.order, None if c.anti_windup == "none" else c.anti_windup,
                       c.lam, total, sum(x for x in total if x is not None), vec(chattering(res)),
                       vec(saturated_fraction(res)) if len(res.t) else None)


def _plant(plant: str, runs: tuple[AblationRun, ...], lam: float, log_every: int) -> PlantAblations:
    by = {(a.law, a.m, a.anti_windup, a.lam if a.law == "CSMC" else None): a for a in runs}
    a1, a5 = by.get(("ADRC", 1, None, None)), by.get(("ADRC", 5, None, None))
    c5 = by.get(("CSMC", 5, None, lam))
    split = None
    if a1 and a5 and c5:
        split = []
        for k, w in enumerate(paper.WINDOWS):
            x1, x5, xc = (a.total_iae[k] for a in (a1, a5, c5))
            if None not in (x1, x5, xc):
                split.append(SplitRow(w, x1, x5, xc, x1 - x5, x5 - xc))
        split = tuple(split)
    ranked = sorted((a.sum_iae, a.run.label) for a in runs if a.run.status == "ok")
    best = (ranked[0][1], ranked[0][0]) if ranked and c5 else None
    return PlantAblations(plant, log_every, runs, split, best, c5.sum_iae if best else None)


def ablations(rep) -> tuple[PlantAblations, ...]:
    """The ablations of every plant of ``rep`` that has them, in plan order."""
    base = rep.plan.base
    return tuple(_plant(p, tuple(_run(rep, v) for v in vs), base.lam, base.log_every)
                 for p, vs in rep.plan.ablations.items())
