"""Table 2 side by side with the paper, and what it shows: per plant, the cells where the
proposed scheme beats ADRC and where it does not (with the saturation shares there and the
no-ΔJ variant's numbers), and how many of the proposed scheme's printed-plant numbers lie
within a factor of the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from ... import paper
from ..case import Case
from .runs import RunSummary, Vec, Window, ratios

__all__ = ["WITHIN_FACTOR", "Table2Row", "Loss", "LossWindow", "PlantComparison", "RatioCell",
           "DiscretizationNote", "Agreement", "table2_rows", "comparison", "agreement"]

#: "Within a factor of" the paper: ratios in [1/2, 2].
WITHIN_FACTOR = 2.0

_METRICS = ("iae", "itae")


@dataclass(frozen=True)
class Table2Row:
    """One row of Table 2: a plant, a scheme (Table 2's "proposed" or "ADRC"), a window.

    ``iae``/``itae`` are ours (None: the run does not reach the window), ``paper_*`` the paper's
    (None on the physical plant), ``ratio_*`` ours/paper per joint (None where either is).
    """

    plant: str
    scheme: str
    window: Window
    iae: Vec | None
    itae: Vec | None
    paper_iae: Vec | None
    paper_itae: Vec | None
    ratio_iae: tuple[float | None, ...] | None
    ratio_itae: tuple[float | None, ...] | None
    case: Case
    status: str


def table2_rows(main: Mapping[tuple[str, str], RunSummary]) -> tuple[Table2Row, ...]:
    """Table 2, plants and schemes in plan order, windows in the paper's."""
    rows = []
    for (plant, scheme), run in main.items():
        for m in run.windows:
            cell = paper.table2_cell(scheme, m.window) if plant == "printed" else None
            p_iae, p_itae = (tuple(cell[0]), tuple(cell[1])) if cell else (None, None)
            rows.append(Table2Row(plant, scheme, (float(m.window[0]), float(m.window[1])), m.iae, m.itae,
                                  p_iae, p_itae, ratios(m.iae, p_iae), ratios(m.itae, p_itae), run.case, run.status))
    return tuple(rows)


@dataclass(frozen=True)
class Loss:
    """A Table 2 cell where the proposed scheme does not beat ADRC (``joint`` 1-based)."""

    metric: str
    joint: int
    window: Window
    proposed: float
    adrc: float


@dataclass(frozen=True)
class LossWindow:
    """A window holding a :class:`Loss`: the saturation shares there (proposed, ADRC) and the
    IAE of the no-ΔJ variant against ADRC's (None when that variant was not run or does not
    reach the window)."""

    window: Window
    saturated_proposed: Vec
    saturated_adrc: Vec
    no_dj_iae: Vec | None
    adrc_iae: Vec | None


@dataclass(frozen=True)
class PlantComparison:
    """Proposed vs. ADRC on one plant: ``wins`` of ``cells`` compared cells."""

    plant: str
    cells: int
    wins: int
    losses: tuple[Loss, ...]
    loss_windows: tuple[LossWindow, ...]


def _cell(rows: tuple[Table2Row, ...], plant: str, scheme: str, w: Window) -> Table2Row:
    return next(r for r in rows if r.plant == plant and r.scheme == scheme and r.window == tuple(w))


def comparison(rows: tuple[Table2Row, ...], main: Mapping[tuple[str, str], RunSummary], plant: str,
               no_dj: RunSummary | None) -> PlantComparison:
    """Count the cells where the proposed scheme's metric is below ADRC's on ``plant``; for the
    windows where it is not, the saturation shares and the no-ΔJ variant ``no_dj``'s IAE."""
    cells, wins, losses, bad = 0, 0, [], []
    for w in paper.WINDOWS:
        rp, ra = _cell(rows, plant, "proposed", w), _cell(rows, plant, "ADRC", w)
        if rp.iae is None or ra.iae is None:
            continue
        for name in _METRICS:
            ours, theirs = getattr(rp, name), getattr(ra, name)
            for j in range(len(ours)):
                cells += 1
                if ours[j] < theirs[j]:
                    wins += 1
                    continue
                losses.append(Loss(name.upper(), j + 1, w, ours[j], theirs[j]))
                if w not in bad:
                    bad.append(w)
    windows = tuple(
        LossWindow(w, main[(plant, "proposed")].saturated[paper.WINDOWS.index(w)],
                   main[(plant, "ADRC")].saturated[paper.WINDOWS.index(w)],
                   no_dj.iae(w) if no_dj is not None else None, _cell(rows, plant, "ADRC", w).iae)
        for w in bad)
    return PlantComparison(plant, cells, wins, tuple(losses), windows)


@dataclass(frozen=True)
class RatioCell:
    """Ours/paper for one metric ("IAE", "ITAE"), joint (1-based) and window."""

    metric: str
    joint: int
    window: Window
    ratio: float


@dataclass(frozen=True)
class DiscretizationNote:
    """The last window's IAE under another GPIO discretization, and its ratio to the paper's."""

    discretization: str
    window: Window
    iae: Vec
    paper_ratios: tuple[float, ...]


@dataclass(frozen=True)
class Agreement:
    """The proposed scheme's printed-plant numbers within ``factor`` of the paper's and not;
    ``discretization`` when the last window is outside and a discretization variant ran;
    ``duration`` [s] of the runs when shorter than the paper's (ratios not comparable), else None."""

    factor: float
    within: tuple[RatioCell, ...]
    outside: tuple[RatioCell, ...]
    discretization: DiscretizationNote | None
    duration: float | None


def agreement(rows: tuple[Table2Row, ...], other_discretization: RunSummary | None,
              duration: float) -> Agreement:
    """Classify the printed plant's proposed-scheme ratios against :data:`WITHIN_FACTOR`."""
    within, outside = [], []
    for r in rows:
        if r.plant != "printed" or r.scheme != "proposed" or r.iae is None:
            continue
        for name in _METRICS:
            for j, q in enumerate(getattr(r, f"ratio_{name}") or ()):
                cell = RatioCell(name.upper(), j + 1, r.window, q)
                (within if 1 / WITHIN_FACTOR <= q <= WITHIN_FACTOR else outside).append(cell)
    w3 = paper.WINDOWS[2]
    note = None
    x = other_discretization.iae(w3) if other_discretization is not None else None
    if any(c.window == w3 for c in outside) and x is not None:
        ref = paper.table2_cell("proposed", w3)[0]
        note = DiscretizationNote(other_discretization.case.discretization, w3, x,
                                  tuple(x[j] / ref[j] for j in range(len(x))))
    short = duration if duration < paper.SECTION4["duration"] else None
    return Agreement(WITHIN_FACTOR, tuple(within), tuple(outside), note, short)
