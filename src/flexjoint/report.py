r"""Renderers and the writer of the paper reproduction (``flexjoint reproduce``).

Input: a :class:`flexjoint.experiments.reproduce.Reproduction` (the plan, the results table and
full results, the frozen-time analysis). Renderers return data, text or figures; :func:`render`
builds every output in memory and :func:`write` writes them, each file atomically. Every number
in the text is read from the reproduction (a run's table row or kept result, or the analysis),
or from :mod:`flexjoint.paper` for the paper's own values.

Files: ``table2.csv``, ``table2.json`` (a list of rows ``{"plant", "scheme", "window": [t0, t1],
"iae": [q1, q2] | null, "itae": [q1, q2] | null, "paper_iae": [q1, q2] | null, "paper_itae"}``),
``fig{3,4,5,6}_<scheme>_<kind>_<plant>.png`` (the paper's Figures 3–6 per plant),
``investigation_printed.png``, ``investigation.json``, ``ablations.csv`` / ``ablations.json``
(with ablations), ``runs.csv`` (the plan's results table), ``metadata.json``, ``report.md``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import paper

__all__ = ["Figures", "table2_rows", "table2_csv", "investigation_data", "ablation_rows", "ablations_csv",
           "figures", "investigation_figure", "metadata", "report_markdown", "render", "write",
           "WITHIN_FACTOR"]

#: "Within a factor of" the paper: ratios in [1/2, 2].
WITHIN_FACTOR = 2.0


# ----------------------------------------------------------------------------------------------
# reading a run


def _wl(w) -> str:
    return f"{w[0]:g}_{w[1]:g}"


def _wname(w) -> str:
    return f"{w[0]:g}–{w[1]:g} s"


def _vals(rep, case, metric: str, w, n: int = 2) -> list[float] | None:
    """A run's metric per joint on window w (None when the run does not reach it)."""
    row = rep.row(case)
    v = [float(row[f"{metric}_{_wl(w)}_q{j + 1}"]) for j in range(n)]
    return None if any(math.isnan(x) for x in v) else v


def _status(rep, case) -> str:
    return str(rep.row(case)["status"])


def _sat(res, t0: float, t1: float) -> np.ndarray:
    m = (res.t >= t0) & (res.t < t1)
    if not np.any(m):
        return np.full(res.n, np.nan)
    return np.mean(res.tau_cmd[m] != res.tau[m], axis=0)


def _f(x, nd=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    ax = abs(x)
    if ax != 0 and (ax < 10 ** -(nd - 1) or ax >= 1e4):
        return f"{x:.{max(nd - 2, 1)}e}"
    return f"{x:.{nd}f}"


def _vec(v, fmt="{:.4f}") -> str:
    """``[a, b]`` with ``fmt`` per element ("—" for a missing vector or a NaN element)."""
    if v is None:
        return "—"
    return "[" + ", ".join("—" if not math.isfinite(float(x)) else fmt.format(x) for x in v) + "]"


def _fv(v) -> str:
    return "—" if v is None else "[" + ", ".join(_f(x) for x in v) + "]"


def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _segments(t: np.ndarray, mask: np.ndarray, step: float) -> list[tuple[float, float]]:
    """Contiguous stretches of ``t[mask]`` (gaps larger than 1.5 steps split)."""
    tt = t[mask]
    if tt.size == 0:
        return []
    cut = np.where(np.diff(tt) > 1.5 * step)[0]
    return list(zip(np.r_[tt[0], tt[cut + 1]], np.r_[tt[cut], tt[-1]] + step))


def _seg_text(segs) -> str:
    return ", ".join(f"{a:.1f}–{b:.1f} s" for a, b in segs) or "none"


def _x(a, b) -> str:
    """``a/b`` as "1.23" ("—" when either is missing)."""
    if a is None or b is None or not b or not math.isfinite(a / b):
        return "—"
    return f"{a / b:.2f}"


def _ratio(ours, ref):
    if ours is None or ref is None:
        return None
    return [o / p if p else None for o, p in zip(ours, ref)]


# ----------------------------------------------------------------------------------------------
# Table 2


def table2_rows(rep) -> list[dict]:
    """Table 2 rows (the ``table2.json`` schema), plants and schemes in plan order."""
    rows = []
    for (plant, scheme), case in rep.plan.main.items():
        for w in paper.WINDOWS:
            cell = paper.table2_cell(scheme, w) if plant == "printed" else None
            rows.append({"plant": plant, "scheme": scheme, "window": [float(w[0]), float(w[1])],
                         "iae": _vals(rep, case, "iae", w), "itae": _vals(rep, case, "itae", w),
                         "paper_iae": list(cell[0]) if cell else None, "paper_itae": list(cell[1]) if cell else None})
    return rows


def _csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def table2_csv(rep, rows: list[dict]) -> str:
    """``table2.csv``: Table 2 flattened, with ours/paper ratios and the run's settings."""
    header = ["plant", "scheme", "t0", "t1", "iae_q1", "iae_q2", "itae_q1", "itae_q2",
              "paper_iae_q1", "paper_iae_q2", "paper_itae_q1", "paper_itae_q2",
              "ratio_iae_q1", "ratio_iae_q2", "ratio_itae_q1", "ratio_itae_q2",
              "start", "discretization", "variation", "log_every", "status", "case_id"]
    pad = lambda v: list(v) if v is not None else [None, None]  # noqa: E731
    out = []
    for r in rows:
        c = rep.plan.main[(r["plant"], r["scheme"])]
        out.append([r["plant"], r["scheme"], r["window"][0], r["window"][1], *pad(r["iae"]), *pad(r["itae"]),
                    *pad(r["paper_iae"]), *pad(r["paper_itae"]), *pad(_ratio(r["iae"], r["paper_iae"])),
                    *pad(_ratio(r["itae"], r["paper_itae"])), c.start, c.discretization, c.variation,
                    c.log_every, _status(rep, c), c.case_id])
    return _csv_text(header, out)


# ----------------------------------------------------------------------------------------------
# investigation and ablations (data)


def _windows_of(rep, case) -> list[dict]:
    return [{"window": [w[0], w[1]], "iae": _vals(rep, case, "iae", w), "itae": _vals(rep, case, "itae", w)}
            for w in paper.WINDOWS]


def _plant_of(case) -> str:
    return next(p for p, src in paper.PLANTS.items() if src == case.robot)


def investigation_data(rep) -> dict:
    """``investigation.json``: the variant runs and the chain-model margins."""
    runs = []
    for v in rep.plan.investigation + rep.plan.physical_checks:
        res = rep.result(v.case)
        row = rep.row(v.case)
        runs.append({"plant": _plant_of(v.case), "label": v.label, "case_id": v.case.case_id,
                     "case": v.case.to_dict(), "status": str(row["status"]), "wall_time_s": float(row["wall_time_s"]),
                     "windows": _windows_of(rep, v.case),
                     "saturated_fraction": {_wname(w): _sat(res, *w) for w in paper.WINDOWS},
                     "max_abs_tau_v": np.max(np.abs(res.tau_v), axis=0) if len(res.t) else None})
    a = rep.analysis
    return {"runs": runs, "analysis": {
        "input_gain_margin": {f"m={m}": list(v) for m, v in a.get("input_gain_margin", {}).items()},
        "input_gain_margin_m5_omega_o": {f"ω_o={w:g}": list(v) for w, v in a.get("input_gain_margin_m5_omega_o", {}).items()},
    }}


def ablation_rows(rep) -> list[dict]:
    """One row per ablation run (``ablations.json``)."""
    from .metrics import chattering

    rows = []
    for plant, variants in rep.plan.ablations.items():
        for v in variants:
            res, c = rep.result(v.case), v.case
            ws = _windows_of(rep, c)
            rows.append({"plant": plant, "label": v.label, "law": paper.SCHEMES[c.scheme].law, "m": c.order,
                         "anti_windup": None if c.anti_windup == "none" else c.anti_windup, "lam": c.lam,
                         "case_id": c.case_id, "status": _status(rep, c), "windows": ws,
                         "total_iae": [None if w["iae"] is None else float(np.sum(w["iae"])) for w in ws],
                         "chattering_index": chattering(res),
                         "saturated_fraction": np.mean(res.tau_cmd != res.tau, axis=0) if len(res.t) else None,
                         "wall_time_s": float(rep.row(c)["wall_time_s"])})
    return rows


def ablations_csv(rows: list[dict]) -> str:
    header = ["plant", "label", "law", "m", "anti_windup", "status"]
    for w in paper.WINDOWS:
        header += [f"iae_q1_{_wl(w)}", f"iae_q2_{_wl(w)}"]
    header += ["chattering_q1", "chattering_q2", "saturated_q1", "saturated_q2"]
    out = []
    for a in rows:
        r = [a["plant"], a["label"], a["law"], a["m"], a["anti_windup"] or "none", a["status"]]
        for w in a["windows"]:
            r += list(w["iae"]) if w["iae"] is not None else [None, None]
        r += [float(v) for v in a["chattering_index"]] + [float(v) for v in a["saturated_fraction"]]
        out.append(r)
    return _csv_text(header, out)


# ----------------------------------------------------------------------------------------------
# figures


@dataclass(frozen=True)
class Figures:
    """The figures of a reproduction: ``(file name, draw, caption)`` per plant in order, where
    ``draw()`` returns the matplotlib Figure (drawn only when the images are rendered)."""

    by_plant: dict[str, list[tuple[str, Any, str]]]
    investigation: tuple[str, Any, str] | None


#: The paper's figure numbers: (number, Table 2 row, kind, caption).
PAPER_FIGURES = (
    (3, "ADRC", "tracking", "Fig. 3 — ADRC: positions vs references, errors, torques"),
    (4, "proposed", "tracking", "Fig. 4 — proposed: positions vs references, errors, torques"),
    (5, "ADRC", "estimates", "Fig. 5 — ADRC: Λ̂0…Λ̂3 and ξ̂0 against the true q, q̇, q̈, q⃛, ξ"),
    (6, "proposed", "estimates", "Fig. 6 — proposed: Λ̂0…Λ̂3 and ξ̂0 against the true values"),
)


def figures(rep) -> Figures:
    """Figures 3–6 per plant and the investigation figure."""
    from . import plots

    out: dict[str, list] = {}
    for p in rep.plan.plants:
        out[p] = []
        for num, row, kind, caption in PAPER_FIGURES:
            res = rep.result(rep.plan.main[(p, row)])
            draw = plots.tracking_figure if kind == "tracking" else plots.estimates_figure
            out[p].append((f"fig{num}_{row.lower()}_{kind}_{p}.png", lambda d=draw, r=res: d(r), caption))
    inv = None
    if rep.plan.investigation and rep.analysis:
        inv = ("investigation_printed.png", lambda: investigation_figure(rep, "printed"),
               "(a) eig(α α0⁻¹) along q_r(t) against the chain-model stability interval, and the frozen "
               "full-plant growth rate; (b) max |e| of the proposed scheme: faithful, without ΔJ, with "
               "anti-windup, without d1/d2, and ADRC; (c) the faithful run's commanded torque.")
    return Figures(out, inv)


def _variant(rep, group: str = "investigation", **changes):
    """The variant of ``group`` ("investigation": printed plant; "physical": its checks) whose
    case is the plant's proposed main run with exactly ``changes`` (and any duration); no
    changes: the main run itself. None if the plan has no such run."""
    plant = "printed" if group == "investigation" else "physical"
    variants = rep.plan.investigation if group == "investigation" else rep.plan.physical_checks
    base = rep.plan.main.get((plant, "proposed"))
    if base is None:
        return None
    return next((v for v in variants if v.case.replace(duration=base.duration) == base.replace(**changes)), None)


def _varying(rep, field: str) -> list:
    """The investigation variants that change only ``field`` of the faithful run."""
    base = rep.plan.main[("printed", "proposed")]
    return [v for v in rep.plan.investigation
            if getattr(v.case, field) != getattr(base, field)
            and v.case.replace(duration=base.duration, **{field: getattr(base, field)}) == base]


def investigation_figure(rep, plant: str = "printed"):
    """Three panels: α/α0 against the margins with the frozen growth rate; max |e| of variants;
    the faithful run's commanded torque."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    a_ = rep.analysis
    t, ar = a_["t"], a_[f"alpha_ratio_{plant}"]
    lo5, hi5 = a_["input_gain_margin"][5]
    lo1, hi1 = a_["input_gain_margin"][1]
    lim = a_[f"torque_limit_{plant}"]
    fig = Figure(figsize=(9.0, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    a, b, c = fig.subplots(3, 1, sharex=True)
    a.fill_between(t, ar[:, 0], ar[:, -1], color="tab:blue", alpha=0.4, label="eig(α α0⁻¹) along q_r(t)")
    a.axhspan(lo5, hi5, color="tab:green", alpha=0.12, label=f"stable for GPIO m=5: ({lo5:.3f}, {hi5:.3f})")
    for v in (lo5, hi5):
        a.axhline(v, color="tab:green", lw=0.8)
    for v in (lo1, hi1):
        a.axhline(v, color="tab:gray", lw=0.8, ls=":")
    a.plot([], [], color="tab:gray", ls=":", label=f"ESO m=1 bounds ({lo1:.2f}, {hi1:.2f})")
    a.set_ylabel("α/α0")
    a.set_title(f"(a) true/nominal input gain and the chain-model stability interval "
                f"(ω_o = {a_['omega_o']:g}, ω_c = {a_['omega_c']:g})", loc="left", fontsize=9)
    a.legend(fontsize=7, loc="upper left")
    a2 = a.twinx()
    a2.plot(t, a_[f"frozen_growth_m5_{plant}"], color="tab:red", lw=0.8, label="frozen full-plant max Re, m=5 [1/s]")
    a2.plot(t, a_[f"frozen_growth_m1_{plant}"], color="tab:gray", lw=0.8, label="same, ESO m=1")
    a2.axhline(0, color="tab:red", lw=0.5, ls="--")
    a2.set_ylabel("max Re λ [1/s]", color="tab:red")
    a2.legend(fontsize=7, loc="lower right")
    adrc = next((v for v in rep.plan.investigation if v.case == rep.plan.main[(plant, "ADRC")]), None)
    for v, color in ((adrc, "tab:gray"), (_variant(rep, anti_windup="clamp"), "tab:purple"),
                     (_variant(rep), "tab:red"), (_variant(rep, disturbance_scale=0.0), "tab:orange"),
                     (_variant(rep, variation="paper-no-dJ"), "tab:green")):
        if v is None or not len(rep.result(v.case).t):
            continue
        r = rep.result(v.case)
        b.semilogy(r.t, np.maximum(np.abs(r.error).max(axis=1), 1e-7), color=color, lw=0.7, label=v.label)
    b.set_ylabel("max_j |e_j| [rad]")
    b.set_title(f"(b) proposed scheme on the {plant} plant, variants", loc="left", fontsize=9)
    b.legend(fontsize=7, loc="lower left", ncol=3)
    r = rep.result(rep.plan.main[(plant, "proposed")])
    for j in range(r.n):
        c.plot(r.t, r.tau_cmd[:, j], lw=0.5, alpha=0.6, label=f"τ_cmd,{j + 1}")
    for s in (1, -1):
        c.axhline(s * lim, color="k", lw=0.5, ls="--")
    c.set_ylim(-4 * lim, 4 * lim)
    c.legend(fontsize=7, loc="upper left")
    c.set_ylabel("τ_cmd [N·m]")
    c.set_title(f"(c) faithful proposed scheme: commanded torque (limit ±{lim:g} dashed)", loc="left", fontsize=9)
    c.set_xlabel("t [s]")
    for ax in (a, b, c):
        ax.grid(True, lw=0.3)
    return fig


# ----------------------------------------------------------------------------------------------
# metadata


def _robot_meta(case) -> dict:
    from .experiments.run import robot_for

    r = robot_for(case)
    d = {"plant": _plant_of(case), "name": r.name, "links": r.links.kind, "n": r.n,
         "joint_names": list(r.joint_names), "K": r.K.tolist(), "J": r.J.tolist(), "B": r.B.tolist(),
         "body_masses": np.asarray(r.links.body_masses).tolist(),
         "gravity_at_q0_Nm": np.asarray(r.gravity(np.zeros(r.n))).tolist()}
    params = getattr(r.links, "params", None)
    if params:
        d["closed_form_params"] = dict(params)
    return d


def _base(rep):
    return next(iter(rep.plan.main.values()))


def metadata(rep, files: list[str]) -> dict:
    """``metadata.json``: command, versions, machine, robots, scenario, controllers, every run."""
    from ._io import versions

    c = _base(rep)
    table = rep.runs.table
    labels = {}
    for v in rep.plan.investigation + rep.plan.physical_checks:
        labels.setdefault(v.case.case_id, v.label)
    for vs in rep.plan.ablations.values():
        for v in vs:
            labels.setdefault(v.case.case_id, v.label)
    for (p, s), case in rep.plan.main.items():
        labels[case.case_id] = f"{p}/{s}"
    return {
        "command": rep.command, "created_unix": time.time(), "wall_time_total_s": rep.wall_time_s,
        "executor": rep.runs.executor, "versions": versions(), "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "robots": {p: _robot_meta(rep.plan.main[(p, "proposed")]) for p in rep.plan.plants},
        "scenario": {"name": "paper, Section 4", "duration_s": rep.plan.duration, "dt_s": c.dt,
                     "torque_limit_Nm": c.torque_limit, "windows": [list(w) for w in paper.WINDOWS],
                     "variation": c.variation},
        "controllers": {row: {"law": paper.SCHEMES[case.scheme].law, "m": case.order, "omega_o": case.omega_o,
                              "omega_c": case.omega_c, **({"lambda": case.lam, "anti_windup": None}
                                                          if case.scheme == "csmc" else {})}
                        for (p, row), case in rep.plan.main.items() if p == rep.plan.plants[0]},
        "start": c.start, "discretization": c.discretization, "log_every": c.log_every, "seed": c.seed,
        "noise_std": c.noise_std, "metrics": "flexjoint.metrics.integrate_abs_error, rectangle rule",
        "runs": [{"case_id": r["case_id"], "label": labels.get(r["case_id"], ""), "plant": _plant_of_robot(r["robot"]),
                  "scheme": r["scheme"], "status": r["status"], "wall_time_s": r["wall_time_s"]}
                 for _, r in table.iterrows()],
        "files": sorted(set(files + ["metadata.json", "report.md"])),
    }


def _plant_of_robot(robot: str) -> str:
    return next((p for p, src in paper.PLANTS.items() if src == robot), robot)


def _json_text(obj) -> str:
    from .metrics import _json

    return json.dumps(_json(obj), indent=2, ensure_ascii=False, allow_nan=False) + "\n"


# ----------------------------------------------------------------------------------------------
# report.md


def _scenario_text(c) -> str:
    s = paper.SECTION4
    (dk, wk), (dj, wj), (dm, wm) = s["delta_K"], s["delta_J"], s["delta_mass"]
    d1, d1a, d1b = s["d1"]
    d2, d2a, d2b = s["d2"]
    iv = lambda w: f"[{w[0]:g}, {w[1]:g})"  # noqa: E731
    return (f"ΔK = {dk:g} cos {wk:g}t, ΔJ = {dj:g} sin {wj:g}t, Δm = {dm:g} sin {wm:g}t; d1 = {d1:g} on {iv(d1a)}, "
            f"{d1:g}d on {iv(d1b)}; d2 = {d2:g} on {iv(d2a)}, {d2:g}d on {iv(d2b)}; d = exp(−sin²10t) cos²5t; "
            f"q_r1 = sin t, q_r2 = 0.5 sin t + 0.5 sin 1.5t; |τ| ≤ {c.torque_limit:g} N·m; fixed step "
            f"dt = {c.dt * 1e3:g} ms, plant RK4, ZOH torque")


def _scheme_text(case) -> str:
    if case.scheme == "csmc":
        return (f"GPIO (m = {case.order}, ω_o = {case.omega_o:g}) + CSMC (ω_c = {case.omega_c:g}, "
                f"λ = {case.lam:g}), eqs. (6), (12)–(13)")
    return f"ESO (GPIO m = {case.order}, ω_o = {case.omega_o:g}) + eq. (22), ω_c = {case.omega_c:g}"


def _header_md(rep) -> list[str]:
    c = _base(rep)
    L = ["# flexjoint reproduce — the paper's Section 4 comparison\n",
         f"Generated by `{rep.command}` in {rep.wall_time_s:.0f} s of computation on {rep.runs.executor}.\n"]
    start = ("(q = q_r(0), q̇ = 0, motors at static equilibrium — the paper does not say; `--start reference` "
             "starts exactly on the reference through the flatness map)" if c.start == "rest" else
             "(exactly on the reference through the flatness map; `--start rest` is the default)")
    L.append(f"**Where every number comes from.** Scenario: the paper's Section 4 test ({_scenario_text(c)}), "
             f"{rep.plan.duration:g} s. Initial state: **{c.start}** {start}. GPIO discretization: "
             f"**{c.discretization}**. Parameter variation: **{c.variation}**"
             + (" (faithful)" if c.variation == "paper" else " (NOT the paper's: an explanatory option)")
             + f". Errors logged every {c.log_every} control periods ({c.log_every * c.dt * 1e3:g} ms); "
             "IAE = ∫|e| dt, ITAE = ∫(t − t0)|e| dt per window [t0, t1), rectangle rule on the logged samples "
             "(`flexjoint.metrics`).\n")
    for p in rep.plan.plants:
        L.append(f"- **{p}** plant: {paper.PLANT_TEXT[p]}.")
    p0 = rep.plan.plants[0]
    L.append(f"- **proposed**: {_scheme_text(rep.plan.main[(p0, 'proposed')])}; faithful law (S from eq. 12 "
             "with the applied torque, no anti-windup).")
    L.append(f"- **ADRC**: {_scheme_text(rep.plan.main[(p0, 'ADRC')])}.\n")
    return L


def _table2_md(rep, rows) -> list[str]:
    c = _base(rep)
    L = ["## Table 2, ours vs. the paper\n"]
    for p in rep.plan.plants:
        L.append(f"### {p} plant (start {c.start}, GPIO {c.discretization}, variation {c.variation})\n")
        trs = []
        for r in rows:
            if r["plant"] != p:
                continue
            ours = (r["iae"] or [None, None]) + (r["itae"] or [None, None])
            pap = (r["paper_iae"] or [None, None]) + (r["paper_itae"] or [None, None])
            rat = (_ratio(r["iae"], r["paper_iae"]) or [None, None]) + (_ratio(r["itae"], r["paper_itae"]) or [None, None])
            trs.append([r["scheme"], _wname(r["window"])] +
                       [f"{_f(o)} / {_f(pp)} ({'—' if q is None else f'{q:.2f}'}×)" if pp is not None else _f(o)
                        for o, pp, q in zip(ours, pap, rat)])
        L.append(("Cells: ours / paper (ratio ours/paper).\n\n" if p == "printed" else
                  "The paper has no values for this plant.\n\n")
                 + _md_table(["scheme", "window", "IAE q1", "IAE q2", "ITAE q1", "ITAE q2"], trs) + "\n")
        for s in ("proposed", "ADRC"):
            st = _status(rep, rep.plan.main[(p, s)])
            if st != "ok":
                L.append(f"*{s} on the {p} plant stopped early: {st}.*\n")
    return L


def _comparison_md(rep, rows) -> list[str]:
    L = ["## What the numbers show\n"]
    get = lambda p, s, w: next((r for r in rows if r["plant"] == p and r["scheme"] == s and r["window"] == list(w)), None)  # noqa: E731
    for p in rep.plan.plants:
        cells, wins, losses, bad_w = 0, 0, [], []
        for w in paper.WINDOWS:
            rp, ra = get(p, "proposed", w), get(p, "ADRC", w)
            if rp["iae"] is None or ra["iae"] is None:
                continue
            for metric in ("iae", "itae"):
                for j in range(2):
                    cells += 1
                    if rp[metric][j] < ra[metric][j]:
                        wins += 1
                    else:
                        losses.append(f"{metric.upper()} q{j + 1} {_wname(w)} ({_f(rp[metric][j])} vs ADRC {_f(ra[metric][j])})")
                        if w not in bad_w:
                            bad_w.append(w)
        L.append(f"- **{p} plant**: the proposed scheme beats ADRC in **{wins} of {cells}** cells"
                 + (f"; it does not in: {'; '.join(losses)}." if losses else "."))
        if losses:
            mp, ma = rep.result(rep.plan.main[(p, "proposed")]), rep.result(rep.plan.main[(p, "ADRC")])
            sat = "; ".join(f"{_wname(w)}: proposed {_vec(_sat(mp, *w), '{:.2f}')}, ADRC {_vec(_sat(ma, *w), '{:.2f}')}"
                            for w in bad_w)
            why = (f"  Why: in those windows the proposed scheme's loop leaves its stability margin and runs into "
                   f"the torque limit (share of saturated samples {sat}); ADRC's ESO loop has a much wider margin "
                   "(investigation below).")
            alt = _variant(rep, "investigation" if p == "printed" else "physical", variation="paper-no-dJ")
            if alt is not None:
                cmp = [f"{_wname(w)} IAE {_fv(_vals(rep, alt.case, 'iae', w))} vs ADRC {_fv(get(p, 'ADRC', w)['iae'])}"
                       for w in bad_w if _vals(rep, alt.case, "iae", w) is not None]
                if cmp:
                    why += (" With ΔJ removed (the explanatory variant, proposed scheme only) the same windows give "
                            + "; ".join(cmp) + ".")
            L.append(why)
    if "printed" in rep.plan.plants:
        within, outside = [], []
        for r in rows:
            if r["plant"] != "printed" or r["scheme"] != "proposed" or r["iae"] is None:
                continue
            for metric in ("iae", "itae"):
                for j, q in enumerate(_ratio(r[metric], r[f"paper_{metric}"]) or []):
                    tag = f"{metric.upper()} q{j + 1} {_wname(r['window'])}: {q:.2f}×"
                    (within if 1 / WITHIN_FACTOR <= q <= WITHIN_FACTOR else outside).append(tag)
        L.append(f"- **Within {WITHIN_FACTOR:g}× of the paper** (proposed, printed): {len(within)} of "
                 f"{len(within) + len(outside)} numbers ({'; '.join(within) or 'none'}).")
        if outside:
            L.append(f"- **Not within {WITHIN_FACTOR:g}×**: {'; '.join(outside)}. A ratio below {1 / WITHIN_FACTOR:g} "
                     f"means our error is smaller than the paper's; above {WITHIN_FACTOR:g} larger. The 10–30 s "
                     "window is explained in the investigation below.")
            z = _variant(rep, discretization="zoh") or _variant(rep, discretization="matched")
            w3 = paper.WINDOWS[2]
            zz = _vals(rep, z.case, "iae", w3) if z is not None else None
            if any(_wname(w3) in o for o in outside) and zz is not None:
                cell = paper.table2_cell("proposed", w3)[0]
                L.append(f"- **{_wname(w3)}**: our error is smaller than the paper's. We have no evidence of what the "
                         "paper's error there consists of; the window is sensitive to the observer's discretization — "
                         f"with the {z.case.discretization} GPIO it is {_fv(zz)}, {zz[0] / cell[0]:.1f}× and "
                         f"{zz[1] / cell[1]:.1f}× the paper's — so a factor of a few either way is within what "
                         "implementation details decide.")
        if rep.plan.duration < paper.SECTION4["duration"]:
            L.append(f"- The runs are {rep.plan.duration:g} s long (duration override): windows past "
                     f"{rep.plan.duration:g} s are empty and the covered part of a window is shorter than the "
                     "paper's; ratios are not comparable.")
    L.append("")
    L.append("### Torque saturation (share of samples with τ_cmd ≠ τ, per window, [q1, q2])\n")
    srows = []
    for (p, s), case in rep.plan.main.items():
        res = rep.result(case)
        srows.append([p, s, *(_vec(_sat(res, *w), "{:.3f}") for w in paper.WINDOWS),
                      _vec(np.max(np.abs(res.tau_cmd), axis=0), "{:.0f}") if len(res.t) else "—"])
    L.append(_md_table(["plant", "scheme", *(_wname(w) for w in paper.WINDOWS), "max |τ_cmd| [N·m]"], srows) + "\n")
    return L


def _figures_md(rep, figs: Figures) -> list[str]:
    c = _base(rep)
    L = ["## Figures\n"]
    for p, items in figs.by_plant.items():
        L.append(f"### {p} plant (start {c.start}, GPIO {c.discretization})\n")
        for name, _, caption in items:
            L.append(f"![{caption} ({p})]({name})\n\n*{caption}, {p} plant.*\n")
    return L


def _describe(case, base) -> str:
    """The fields in which a variant differs from its base run."""
    bits = [f"{case.scheme} m={case.order} ω_o={case.omega_o:g}"]
    for k, text in (("anti_windup", "aw={}"), ("discretization", "{}"), ("start", "start={}"),
                    ("variation", "var={}"), ("disturbance_scale", "d×{:g}")):
        v = getattr(case, k)
        if v != getattr(base, k) or k in ("discretization", "start", "variation"):
            bits.append(text.format(v))
    bits.append("τmax=" + ("∞" if case.torque_limit is None else f"{case.torque_limit:g}"))
    return " ".join(bits)


def _stretch(rep, plant: str) -> tuple[float, float] | None:
    """The first stretch inside 10–30 s where α/α0 exceeds the GPIO(m = 5) loop's upper margin."""
    a = rep.analysis
    t, ar = a["t"], a[f"alpha_ratio_{plant}"]
    hi5 = a["input_gain_margin"][5][1]
    w = paper.WINDOWS[1]
    segs = _segments(t, (ar[:, -1] > hi5) & (t >= w[0]) & (t < w[1]), 0.1)
    return (float(segs[0][0]), float(segs[0][1])) if segs else None


def _abs_err_in(res, t0, t1) -> np.ndarray:
    m = (res.t >= t0) & (res.t < t1)
    return np.abs(res.error[m]).max(axis=1) if np.any(m) else np.array([np.nan])


def _iae_share(res, a, b, w) -> float:
    """Share of the window's IAE (both joints) that falls in [a, b)."""
    e = np.abs(res.error).sum(axis=1)
    inw = (res.t >= w[0]) & (res.t < w[1])
    ins = inw & (res.t >= a) & (res.t < b)
    return float(e[ins].sum() / e[inw].sum()) if e[inw].sum() > 0 else math.nan


def _investigation_md(rep, figs: Figures) -> list[str]:  # noqa: C901  (one section of prose, each number computed)
    """The investigation section: every claim next to the number that supports it."""
    plan, a = rep.plan, rep.analysis
    faithful = plan.main[("printed", "proposed")]
    w1, w2, w3 = paper.WINDOWS
    pap1 = paper.table2_cell("proposed", w1)[0]
    pap2 = paper.table2_cell("proposed", w2)[0]
    L = ["## Investigation: why the proposed scheme's 10–30 s window departs from the paper\n",
         f"Each variant changes one thing from the faithful run (printed plant, {plan.investigation_duration:g} s, "
         f"start {faithful.start}, GPIO {faithful.discretization}); IAE [q1, q2]. The paper's proposed scheme: "
         f"{_wname(w1)} {_fv(list(pap1))}, {_wname(w2)} {_fv(list(pap2))}.\n"]
    st = _stretch(rep, "printed")
    sa, sb = st if st is not None else w2
    rows = []
    for v in plan.investigation:
        res = rep.result(v.case)
        rows.append([v.label, _describe(v.case, faithful), *(_fv(_vals(rep, v.case, "iae", w)) for w in paper.WINDOWS),
                     _vec(_sat(res, sa, sb), "{:.2f}") if len(res.t) else "—",
                     "ok" if _status(rep, v.case) == "ok" else _status(rep, v.case).split(";")[0]])
    L.append(_md_table(["variant", "spec", *(f"IAE {_wname(w)}" for w in paper.WINDOWS),
                        f"sat. share {sa:.1f}–{sb:.1f} s", "status"], rows) + "\n")
    fres = rep.result(faithful)
    ff = _vals(rep, faithful, "iae", w2)
    outside = np.r_[_abs_err_in(fres, w2[0], sa), _abs_err_in(fres, sb, w2[1])]
    lim = a["torque_limit_printed"]
    m_s = (fres.t >= sa) & (fres.t < sb)
    tau_peak = float(np.max(np.abs(fres.tau_cmd[m_s]))) if np.any(m_s) else math.nan
    if ff is not None and np.isfinite(outside).any():
        L.append(f"**Where the error is.** α/α0 leaves the GPIO(m = 5) loop's margin on {sa:.1f}–{sb:.1f} s (analysis "
             f"below); {100 * _iae_share(fres, sa, sb, w2):.1f} % of the faithful run's {_wname(w2)} IAE falls there "
             f"(figure below, panel b). Elsewhere in the window max |e| stays within "
             f"{np.nanmin(outside):.1e}–{np.nanmax(outside):.1e} rad. In {sa:.1f}–{sb:.1f} s the commanded torque "
             f"reaches {tau_peak:.0f} N·m, {tau_peak / lim:.1f}× the ±{lim:g} N·m limit (panel c), and the torque "
             f"is saturated on {_vec(_sat(fres, sa, sb), '{:.2f}')} of the samples.\n")
    nd = _variant(rep, disturbance_scale=0.0)
    if nd is not None and ff is not None:
        x = _vals(rep, nd.case, "iae", w2)
        if x is not None:
            L.append(f"**It is not the time-varying d1.** With d1 = d2 = 0 the window is still {_fv(x)} (faithful "
                     f"{_fv(ff)}, {_x(x[0], ff[0])}× and {_x(x[1], ff[1])}× of it).\n")
    nl = _variant(rep, torque_limit=None)
    aw = _variant(rep, anti_windup="clamp")
    lam_v = next((v for v in plan.ablations.get("printed", ()) if v.case.lam != faithful.lam and v.case.scheme == "csmc"), None)
    if nl is not None:
        st_nl = _status(rep, nl.case)
        txt = (f"**It is not caused by saturation either: saturation bounds it.** Without the torque limit the same run "
               + (f"diverges: {st_nl.split(';')[0]}." if st_nl != "ok" else "stays bounded."))
        x = _vals(rep, aw.case, "iae", w2) if aw is not None else None
        if x is not None and ff is not None:
            txt += f" Anti-windup (clamp) gives {_fv(x)} ({_x(x[0], ff[0])}× and {_x(x[1], ff[1])}× the faithful run)."
        txt += (" Unsaturated, S = −τ_v (eq. 14) and τ_v only chatters by ±λ·dt, so the sliding term plays no part; "
                "under saturation τ_v winds up")
        if lam_v is not None:
            txt += f" (λ = {lam_v.case.lam:g} instead of {faithful.lam:g}: {_wname(w2)} {_fv(_vals(rep, lam_v.case, 'iae', w2))}, ablations)"
        L.append(txt + ".\n")
    mg = a["input_gain_margin"]
    lo5, hi5 = mg[5]
    lo1, hi1 = mg[1]
    L.append("**It is the input-gain error α/α0 exceeding the GPIO(m = 5) loop's margin.** The controller uses "
             "α0 = M0⁻¹K0J0⁻¹; the lumped disturbance ξ = q⁗ − α0τ then contains (α − α0)τ, so the observer feeds "
             f"back on the law's own torque. On the chain Λ⁗ = α τ with the paper's gains (ω_o = {a['omega_o']:g}, "
             f"ω_c = {a['omega_c']:g}), the loop GPIO(m) + eq. (13) (unsaturated, τ_v = 0) is stable only for α/α0 in:\n")
    L.append(_md_table(["GPIO order", "stable α/α0 interval"], [[f"m={m}", f"({x:.3f}, {y:.3f})"] for m, (x, y) in mg.items()]) + "\n")
    wid = {m: y - x for m, (x, y) in mg.items()}
    L.append(f"The higher the order, the narrower: the interval is {wid[1]:.3f} wide for m = 1 and {wid[5]:.3f} for "
             "m = 5 (the higher-order GPIO's ξ-estimate has more phase lead and a resonant peak near ω_o). Raising ω_o "
             "hardly widens it for m = 5: " + ", ".join(f"ω_o={w:g} ({x:.3f}, {y:.3f})" for w, (x, y) in
                                                        a["input_gain_margin_m5_omega_o"].items()) + ".\n")
    t, ar = a["t"], a["alpha_ratio_printed"]
    sel = (t >= sa) & (t < sb)
    J, J0 = a["J_printed"], a["J0_printed"]
    k = int(np.argmin(J[:, 0]))
    jr = float(J0[0] / J[k, 0])
    other = float(ar.max() / jr - 1.0)
    g5, g1 = a["frozen_growth_m5_printed"], a["frozen_growth_m1_printed"]
    L.append(f"Along the reference, the paper's own variations give α/α0 ∈ [{ar.min():.3f}, {ar.max():.3f}]; in "
             f"{sa:.1f}–{sb:.1f} s it reaches [{ar[sel].min():.3f}, {ar[sel].max():.3f}] — ΔJ has its minimum "
             f"J = {J[k, 0]:.3g} kg·m² (J0/J = {jr:.3f}) at t = {t[k]:.1f} s, and ΔK, Δm add {100 * other:.0f} % on top. "
             f"That is beyond the m = 5 upper bound {hi5:.3f} and inside the ESO's ({lo1:.2f}, {hi1:.2f}). The "
             "frozen-time linearization of the full flexible plant (true M, K, J, B, gravity stiffness) with GPIO "
             f"m = 5 has its largest growth rate {g5.max():.1f} 1/s (at t = {t[g5.argmax()]:.1f} s; unstable on "
             f"{_seg_text(_segments(t, g5 > 0, 0.1))}); with the ESO the maximum is {g1.max():.2f} 1/s.")
    nj = _variant(rep, variation="paper-no-dJ")
    x = _vals(rep, nj.case, "iae", w2) if nj is not None else None
    L.append("The run confirms it: with ΔJ removed "
             + (f"the {_wname(w2)} window drops to {_fv(x)}, {_x(x[0], pap2[0])}× and {_x(x[1], pap2[1])}× the "
                f"paper's, and the torque saturates on {_vec(_sat(rep.result(nj.case), sa, sb), '{:.2f}')} of the "
                f"samples in {sa:.1f}–{sb:.1f} s." if x else
                "(not run)." if nj is None else f"(the run does not reach {_wname(w2)}).") + "\n")
    if figs.investigation is not None:
        name, _, caption = figs.investigation
        L.append(f"![investigation]({name})\n\n*{caption}*\n")
    L += _ruled_out_md(rep, faithful, pap1)
    L.append(f"**Conclusion.** Our faithful implementation, with the paper's ΔJ acting on the plant's motor inertia and "
             f"the nominal α0 in the law, leaves the stability region of the m = 5 GPIO loop during {sa:.1f}–{sb:.1f} s; "
             "the torque limit turns the divergence into a bounded, saturated oscillation that ends when J(t) "
             f"recovers. The paper's {_wname(w2)} numbers {_fv(list(pap2))} are those of a loop that stayed stable "
             f"there. The simplest explanation consistent with them is that the input gain the paper's controller saw "
             f"did not drift by {100 * (ar.max() - 1):+.0f} % — e.g. ΔJ not acting on the plant's J θ̈ term, or the "
             "true α used in the law. We cannot tell which from the paper. The faithful law and scenario stay the "
             "default; `--variation paper-no-dJ` is the explanatory option (every other choice unchanged), and both "
             "are reported here.\n")
    return L


def _ruled_out_md(rep, faithful, pap1) -> list[str]:
    w1, w2, w3 = paper.WINDOWS
    bits = []
    discs = _varying(rep, "discretization")
    ref = _vals(rep, faithful, "iae", w2)
    devs = [abs(_vals(rep, v.case, "iae", w2)[j] / ref[j] - 1) for v in discs for j in range(2)
            if ref is not None and _vals(rep, v.case, "iae", w2) is not None]
    if devs:
        dev = max(devs)
        per = "; ".join(f"{v.case.discretization}: {_wname(w1)} {_fv(_vals(rep, v.case, 'iae', w1))}, "
                        f"{_wname(w3)} {_fv(_vals(rep, v.case, 'iae', w3))}" for v in discs)
        bits.append(f"the GPIO discretization (the {_wname(w2)} IAE differs from the {faithful.discretization} one "
                    f"by at most {100 * dev:.0f} %; {per}, against {faithful.discretization} "
                    f"{_fv(_vals(rep, faithful, 'iae', w1))} and {_fv(_vals(rep, faithful, 'iae', w3))})")
    sv = next(iter(_varying(rep, "start")), None)
    a0, b0 = _vals(rep, faithful, "iae", w1), (_vals(rep, sv.case, "iae", w1) if sv is not None else None)
    if a0 is not None and b0 is not None:
        bits.append(f"the start (it changes {_wname(w1)}: from {faithful.start} {_fv(a0)}, "
                    f"{_x(a0[0], pap1[0])}× and {_x(a0[1], pap1[1])}× the paper's; from {sv.case.start} {_fv(b0)}, "
                    f"{_x(b0[0], pap1[0])}× and {_x(b0[1], pap1[1])}×; the {_wname(w2)} window moves from "
                    f"{_fv(_vals(rep, faithful, 'iae', w2))} to {_fv(_vals(rep, sv.case, 'iae', w2))})")
    ov = next(iter(_varying(rep, "omega_o")), None)
    x = _vals(rep, ov.case, "iae", w2) if ov is not None else None
    if x is not None and ref is not None:
        pap2 = paper.table2_cell("proposed", w2)[0]
        bits.append(f"the observer bandwidth (ω_o = {ov.case.omega_o:g} gives {_wname(w2)} {_fv(x)}: "
                    f"{_x(x[0], ref[0])}× and {_x(x[1], ref[1])}× the faithful run, still {_x(x[0], pap2[0])}× and "
                    f"{_x(x[1], pap2[1])}× the paper's)")
    bits.append("the window definitions (the error lives inside 10–30 s under any reading of the paper's prose)")
    return ["**Other candidates, ruled out by the table:** " + "; ".join(bits) + ".\n"]


def _physical_md(rep) -> list[str]:
    plan, a = rep.plan, rep.analysis
    mp_case, ma_case = plan.main[("physical", "proposed")], plan.main[("physical", "ADRC")]
    g0, gmax, lim = a["gravity_q0_physical"], a["gravity_max_physical"], a["torque_limit_physical"]
    mp = rep.result(mp_case)
    xi = np.abs(mp.xi[np.isfinite(mp.xi)]) if mp.xi.size else np.array([np.nan])
    L = ["### Physical two-link plant: saturation\n",
         f"The physical arm holds |G(q = 0)| = {_vec(np.abs(g0), '{:.1f}')} N·m at rest (max along the reference "
         f"{_vec(gmax, '{:.1f}')} N·m) against the ±{lim:g} N·m limit: joint 1 has {lim - abs(g0[0]):.0f} N·m left for "
         "the control action. ξ = q⁗ − α0τ holds −α0 times all of gravity, Coriolis and damping, so the GPIO tracks a "
         f"signal of median |ξ| {np.median(xi):.1e} and max {xi.max():.1e} rad/s⁴ (the faithful run), and transients "
         "saturate.\n"]
    rows = []
    for label, case in [("proposed (as Table 2)", mp_case), ("ADRC (as Table 2)", ma_case),
                        *[(v.label, v.case) for v in plan.physical_checks]]:
        res = rep.result(case)
        rows.append([label, *(_fv(_vals(rep, case, "iae", w)) for w in paper.WINDOWS),
                     *(_vec(_sat(res, *w), "{:.2f}") for w in paper.WINDOWS),
                     "ok" if _status(rep, case) == "ok" else _status(rep, case).split(";")[0]])
    L.append(_md_table(["variant", *(f"IAE {_wname(w)}" for w in paper.WINDOWS),
                        *(f"sat. {_wname(w)}" for w in paper.WINDOWS), "status"], rows) + "\n")
    nl = _variant(rep, "physical", torque_limit=None)
    nj = _variant(rep, "physical", variation="paper-no-dJ")
    w1 = paper.WINDOWS[0]
    x, b = (_vals(rep, nl.case, "iae", w1), _vals(rep, mp_case, "iae", w1)) if nl else (None, None)
    if x and b:
        early = mp.t < 2.0
        L.append(f"**{_wname(w1)} is set by saturation.** Starting from rest, the proposed scheme commands up to "
                 f"{_vec(np.max(np.abs(mp.tau_cmd[early]), axis=0), '{:.0f}')} N·m in the first 2 s; without the limit "
                 f"the {_wname(w1)} IAE is {_fv(x)} instead of {_fv(b)}."
                 + (f" Unlimited, the run then stops ({_status(rep, nl.case).split(';')[0]}): the same margin problem "
                    "as on the printed plant." if _status(rep, nl.case) != "ok" else ""))
    if nj is not None:
        shr = [f"{_wname(w)} {np.mean(np.array(_vals(rep, mp_case, 'iae', w)) / np.array(_vals(rep, nj.case, 'iae', w))):.1f}×"
               for w in paper.WINDOWS[1:] if _vals(rep, nj.case, "iae", w) and _vals(rep, mp_case, "iae", w)]
        if shr:
            L.append(f" With ΔJ removed the windows shrink by (mean over the joints) {', '.join(shr)}.\n")
    g5, g1, t = a["frozen_growth_m5_physical"], a["frozen_growth_m1_physical"], a["t"]
    ar = a["alpha_ratio_physical"]
    unst = np.interp(mp.t, t, g5) > 0 if len(mp.t) else np.zeros(0, bool)
    med = float(np.median(np.abs(mp.error[unst]).max(axis=1))) if np.any(unst) else math.nan
    L.append(f"On this plant α/α0 ranges over [{ar.min():.3f}, {ar.max():.3f}] and the frozen full-plant loop with GPIO "
             f"m = 5 is unstable on {np.count_nonzero(g5 > 0) * 0.1:.1f} s of {t[-1] + 0.1:g} s (max growth "
             f"{g5.max():.1f} 1/s at t = {t[g5.argmax()]:.1f} s; ESO m = 1: {np.count_nonzero(g1 > 0) * 0.1:.1f} s, max "
             f"{g1.max():.2f} 1/s). The linearization is about a non-equilibrium point (motion and Coriolis ignored, "
             f"{abs(g0[0]):.0f} N·m of gravity on joint 1): over the times it flags as unstable the faithful run's median "
             f"max |e| is {med:.1e} rad, so here it is not predictive; the simulations are the evidence. Windows where a "
             "loop runs saturated and unstable are sensitive to rounding-level changes (see the reference tolerances "
             "of the regression test); stable windows agree to 4 digits. The physical plant is reported as it is: it "
             f"is not the paper's plant, and the paper's gains were not designed for {abs(g0[0]):.0f} N·m of gravity.\n")
    return L


def _ablations_md(rep, abl_rows) -> list[str]:
    c = _base(rep)
    L = ["## Ablations\n",
         "Same scenario, start and discretization as Table 2, full duration. IAE [q1, q2] per window; chattering "
         "index = total variation of the applied torque per second [N·m/s] on the logged samples (every "
         f"{c.log_every} periods: a lower bound of the full-rate value, `flexjoint.metrics.chattering`).\n"]
    for p in rep.plan.plants:
        L.append(f"### {p} plant\n")
        mine = [a for a in abl_rows if a["plant"] == p]
        rows = []
        for a in mine:
            tot = sum(v for v in a["total_iae"] if v is not None)
            rows.append([a["label"], *(_fv(w["iae"]) for w in a["windows"]), _f(tot),
                         _vec(a["chattering_index"], "{:.0f}"), _vec(a["saturated_fraction"], "{:.3f}"),
                         "ok" if a["status"] == "ok" else a["status"].split(";")[0]])
        L.append(_md_table(["run", *(f"IAE {_wname(w)}" for w in paper.WINDOWS), "ΣIAE", "chattering [N·m/s]",
                            "sat. share", "status"], rows) + "\n")
        by = {(a["law"], a["m"], a["anti_windup"], a["lam"] if a["law"] == "CSMC" else None): a for a in mine}
        a1, a5 = by.get(("ADRC", 1, None, None)), by.get(("ADRC", 5, None, None))
        c5 = by.get(("CSMC", 5, None, c.lam))
        if a1 and a5 and c5:
            L.append("**Observer vs. sliding term** (per window, IAE summed over both joints): ADRC m = 1 → ADRC m = 5 "
                     "is the observer's share, ADRC m = 5 → CSMC m = 5 the sliding term's (same GPIO, same H; "
                     "unsaturated they are the same law by eq. 14).\n")
            rr = []
            for k, w in enumerate(paper.WINDOWS):
                x1, x5, xc = (a["total_iae"][k] for a in (a1, a5, c5))
                if None in (x1, x5, xc):
                    continue
                rr.append([_wname(w), _f(x1), _f(x5), _f(xc), _f(x1 - x5), _f(x5 - xc)])
            L.append(_md_table(["window", "ADRC m=1", "ADRC m=5", "CSMC m=5", "observer (m=1 → 5)", "sliding term"], rr)
                     + "\n")
            L.append("A positive entry is an improvement.\n")
        ranked = sorted((sum(v for v in a["total_iae"] if v is not None), a["label"]) for a in mine if a["status"] == "ok")
        if ranked and c5:
            L.append(f"Smallest total IAE on this plant: **{ranked[0][1]}** (ΣIAE {_f(ranked[0][0])}); the paper's "
                     f"choice CSMC m = 5 has {_f(sum(v for v in c5['total_iae'] if v is not None))}.\n")
    return L


def _metadata_md(rep, meta) -> list[str]:
    c = _base(rep)
    L = ["## Run metadata\n",
         "- Versions: " + ", ".join(f"{k} {v}" for k, v in meta["versions"].items())
         + f"; {meta['platform']}, {meta['cpu_count']} CPUs; executor: {meta['executor']}."]
    for p, rm in meta["robots"].items():
        L.append(f"- Robot `{rm['name']}` ({p}, links `{rm['links']}`): n = {rm['n']}, joints {rm['joint_names']}, "
                 f"K = {rm['K']} N·m/rad, J = {rm['J']} kg·m², B = {rm['B']} N·m·s/rad, body masses "
                 f"{rm['body_masses']} kg, G(q = 0) = {_vec(rm['gravity_at_q0_Nm'], '{:.1f}')} N·m.")
    p0 = rep.plan.plants[0]
    L.append(f"- Controllers: proposed {_scheme_text(rep.plan.main[(p0, 'proposed')])}, anti-windup none; ADRC "
             f"{_scheme_text(rep.plan.main[(p0, 'ADRC')])}. Gains: L from (s + ω_o)^(m+4), H from (s + ω_c)^4.")
    L.append(f"- Start {c.start}; GPIO {c.discretization}; dt = {c.dt:g} s; duration {rep.plan.duration:g} s; "
             f"log_every {c.log_every}; seed {c.seed} (no measurement noise: the runs are deterministic).")
    L.append(f"- Wall time: {rep.wall_time_s:.1f} s of computation; per run (one row per distinct case):\n")
    L.append(_md_table(["case", "label", "plant", "scheme", "wall [s]", "status"],
                       [[r["case_id"], r["label"], r["plant"], r["scheme"], f"{r['wall_time_s']:.1f}",
                         r["status"] if r["status"] == "ok" else "stopped"] for r in meta["runs"]]) + "\n")
    L.append("The first run in each process includes numba's compilation (cached on disk afterwards). Files: "
             + ", ".join(f"`{f}`" for f in meta["files"]) + ". Every file is written atomically.\n")
    return L


def report_markdown(rep, rows, figs: Figures, abl_rows, meta) -> str:
    """The whole ``report.md``."""
    L = _header_md(rep) + _table2_md(rep, rows) + _comparison_md(rep, rows) + _figures_md(rep, figs)
    if rep.plan.investigation and rep.analysis:
        L += _investigation_md(rep, figs)
    if rep.plan.physical_checks and rep.analysis:
        L += _physical_md(rep)
    if abl_rows:
        L += _ablations_md(rep, abl_rows)
    L += _metadata_md(rep, meta)
    return "\n".join(L) + "\n"


# ----------------------------------------------------------------------------------------------
# render everything, then write


def render(rep, *, images: bool = True) -> dict[str, bytes | str]:
    """Every output file's content (file name → text or PNG bytes), nothing written; without
    ``images`` the PNGs are left out (the text still names them)."""
    from .plots import figure_png

    out: dict[str, bytes | str] = {}
    rows = table2_rows(rep)
    out["table2.json"] = _json_text(rows)
    out["table2.csv"] = table2_csv(rep, rows)
    out["runs.csv"] = rep.runs.table.to_csv(index=False)
    figs = figures(rep)
    drawn = [item for items in figs.by_plant.values() for item in items]
    drawn += [figs.investigation] if figs.investigation is not None else []
    for name, draw, _ in drawn:
        if images:
            out[name] = figure_png(draw())
    if rep.plan.investigation or rep.plan.physical_checks:
        out["investigation.json"] = _json_text(investigation_data(rep))
    abl = ablation_rows(rep)
    if abl:
        out["ablations.json"] = _json_text(abl)
        out["ablations.csv"] = ablations_csv(abl)
    meta = metadata(rep, list(out) + [name for name, _, _ in drawn])
    out["metadata.json"] = _json_text(meta)
    out["report.md"] = report_markdown(rep, rows, figs, abl, meta)
    return out


def write(files: dict[str, bytes | str], out: str | os.PathLike) -> list[str]:
    """Write rendered files into ``out`` as one set (:class:`flexjoint._io.ResultSet`, kind
    ``"reproduce"``): staged in a hidden folder and moved into place at the end, so a failed or
    interrupted write leaves ``out`` as it was; files of an earlier reproduce set that this one
    does not write (``*_printed.png`` after a ``--plant physical`` run) are removed and named on
    stderr. Returns the names written."""
    import sys

    from ._io import ResultSet

    with ResultSet(out, argument="--out", kind="reproduce") as rs:
        for name, data in files.items():
            if isinstance(data, str):
                rs.write_text(name, data)
            else:
                rs.write_bytes(name, data)
    if rs.removed:
        print(f"flexjoint reproduce: removed {len(rs.removed)} file(s) of the earlier reproduce set "
              f"in {out} that this run does not write: {', '.join(map(str, rs.removed))}",
              file=sys.stderr)
    return list(files)
