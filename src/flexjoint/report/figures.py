"""The reproduction's figures: the paper's Figures 3–6 per plant (drawn by
:mod:`flexjoint.plots` from the Table 2 runs' results) and the investigation figure (from
:class:`flexjoint.experiments.findings.InvestigationFigure`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .. import plots

if TYPE_CHECKING:  # type hints only: the renderers never import the computing side
    from ..experiments.findings import Findings, InvestigationFigure

__all__ = ["Figures", "PAPER_FIGURES", "INVESTIGATION_CAPTION", "figures", "investigation_figure"]

#: The paper's figure numbers: (number, Table 2 row, kind, caption).
PAPER_FIGURES = (
    (3, "ADRC", "tracking", "Fig. 3 — ADRC: positions vs references, errors, torques"),
    (4, "proposed", "tracking", "Fig. 4 — proposed: positions vs references, errors, torques"),
    (5, "ADRC", "estimates", "Fig. 5 — ADRC: Λ̂0…Λ̂3 and ξ̂0 against the true q, q̇, q̈, q⃛, ξ"),
    (6, "proposed", "estimates", "Fig. 6 — proposed: Λ̂0…Λ̂3 and ξ̂0 against the true values"),
)

INVESTIGATION_CAPTION = (
    "(a) eig(α α0⁻¹) along q_r(t) against the chain-model stability interval, and the frozen "
    "full-plant growth rate; (b) max |e| of the proposed scheme: faithful, without ΔJ, with "
    "anti-windup, without d1/d2, and ADRC; (c) the faithful run's commanded torque.")

#: Line colour per investigation curve (:attr:`Curve.key`).
_CURVE_COLORS = {"adrc": "tab:gray", "anti-windup": "tab:purple", "faithful": "tab:red",
                 "no-disturbance": "tab:orange", "no-dJ": "tab:green"}
#: Floor of the log-scale error axis [rad].
_ERROR_FLOOR = 1e-7


@dataclass(frozen=True)
class Figures:
    """The figures of a reproduction: ``(file name, draw, caption)`` per plant in order, where
    ``draw()`` returns the matplotlib Figure (drawn only when the images are rendered)."""

    by_plant: dict[str, list[tuple[str, Callable[[], Figure], str]]]
    investigation: tuple[str, Callable[[], Figure], str] | None


def figures(f: "Findings") -> Figures:
    """Figures 3–6 per plant and the investigation figure."""
    out: dict[str, list] = {}
    for p in f.settings.plants:
        out[p] = []
        for num, row, kind, caption in PAPER_FIGURES:
            res = f.results[(p, row)]
            draw = plots.tracking_figure if kind == "tracking" else plots.estimates_figure
            out[p].append((f"fig{num}_{row.lower()}_{kind}_{p}.png", lambda d=draw, r=res: d(r), caption))
    inv = None
    if f.investigation is not None:
        data = f.investigation.figure
        inv = (f"investigation_{data.plant}.png", lambda: investigation_figure(data), INVESTIGATION_CAPTION)
    return Figures(out, inv)


def _gain_panel(a: Any, d: "InvestigationFigure") -> None:
    lo5, hi5 = d.margin_m5
    lo1, hi1 = d.margin_m1
    a.fill_between(d.t, d.alpha_lo, d.alpha_hi, color="tab:blue", alpha=0.4, label="eig(α α0⁻¹) along q_r(t)")
    a.axhspan(lo5, hi5, color="tab:green", alpha=0.12, label=f"stable for GPIO m=5: ({lo5:.3f}, {hi5:.3f})")
    for v in (lo5, hi5):
        a.axhline(v, color="tab:green", lw=0.8)
    for v in (lo1, hi1):
        a.axhline(v, color="tab:gray", lw=0.8, ls=":")
    a.plot([], [], color="tab:gray", ls=":", label=f"ESO m=1 bounds ({lo1:.2f}, {hi1:.2f})")
    a.set_ylabel("α/α0")
    a.set_title(f"(a) true/nominal input gain and the chain-model stability interval "
                f"(ω_o = {d.omega_o:g}, ω_c = {d.omega_c:g})", loc="left", fontsize=9)
    a.legend(fontsize=7, loc="upper left")
    a2 = a.twinx()
    a2.plot(d.t, d.growth_m5, color="tab:red", lw=0.8, label="frozen full-plant max Re, m=5 [1/s]")
    a2.plot(d.t, d.growth_m1, color="tab:gray", lw=0.8, label="same, ESO m=1")
    a2.axhline(0, color="tab:red", lw=0.5, ls="--")
    a2.set_ylabel("max Re λ [1/s]", color="tab:red")
    a2.legend(fontsize=7, loc="lower right")


def _error_panel(b: Any, d: "InvestigationFigure") -> None:
    for c in d.curves:
        b.semilogy(c.t, np.maximum(c.max_abs_error, _ERROR_FLOOR), color=_CURVE_COLORS[c.key], lw=0.7, label=c.label)
    b.set_ylabel("max_j |e_j| [rad]")
    b.set_title(f"(b) proposed scheme on the {d.plant} plant, variants", loc="left", fontsize=9)
    b.legend(fontsize=7, loc="lower left", ncol=3)


def _torque_panel(c: Any, d: "InvestigationFigure") -> None:
    lim = d.torque_limit
    for j in range(d.tau_cmd.shape[1]):
        c.plot(d.time, d.tau_cmd[:, j], lw=0.5, alpha=0.6, label=f"τ_cmd,{j + 1}")
    for s in (1, -1):
        c.axhline(s * lim, color="k", lw=0.5, ls="--")
    c.set_ylim(-4 * lim, 4 * lim)
    c.legend(fontsize=7, loc="upper left")
    c.set_ylabel("τ_cmd [N·m]")
    c.set_title(f"(c) faithful proposed scheme: commanded torque (limit ±{lim:g} dashed)", loc="left", fontsize=9)
    c.set_xlabel("t [s]")


def investigation_figure(d: "InvestigationFigure") -> Figure:
    """Three panels: α/α0 against the margins with the frozen growth rate; max |e| of variants;
    the faithful run's commanded torque."""
    fig = Figure(figsize=(9.0, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    a, b, c = fig.subplots(3, 1, sharex=True)
    _gain_panel(a, d)
    _error_panel(b, d)
    _torque_panel(c, d)
    for ax in (a, b, c):
        ax.grid(True, lw=0.3)
    return fig
