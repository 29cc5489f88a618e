"""The studies shipped with the package (``flexjoint sweep --study NAME``) and the sweep
renderers: each takes a results table and returns text and figures; nothing here writes files.

``robustness``
    GPIO order m = 1…5 × input-gain mismatch r = α/α0 ∈ [0.5, 2.0] (a constant motor-inertia
    scale 1/r) on the printed plant, no disturbance, no torque limit: the stability boundary
    from simulation against :func:`flexjoint.design.input_gain_margin`, as a heatmap.
``montecarlo``
    The paper scenario on the printed plant with K, J and the masses drawn uniformly within
    ±20 % (N = 200), proposed (CSMC) vs ADRC: box plots of IAE per window and a table of medians
    and quantiles.
``tuning``
    An ω_o × ω_c grid on ur5, nominal and arm scenario, with the choice of
    :func:`flexjoint.design.design` marked.
"""

from __future__ import annotations

import math
from importlib import resources
from typing import Any

import numpy as np

from .. import columns
from ..design import design, input_gain_margin
from ..errors import InvalidArgument
from .case import Case
from .run import robot_for

__all__ = ["STUDIES", "FIGURES", "STUDY_KEYS", "study_path", "check_study", "render", "total_iae",
           "robustness_boundary", "stable"]

#: Shipped study names → spec file in ``flexjoint/studies/``.
STUDIES = {"robustness": "robustness.toml", "montecarlo": "montecarlo.toml", "tuning": "tuning.toml"}
#: The figures each study's renderer draws besides the generic ``iae.png`` (checked in --out
#: before a sweep runs: none of them may be a folder there).
FIGURES = {"robustness": ("robustness.png",), "montecarlo": ("montecarlo_iae.png",), "tuning": ("tuning.png",)}
#: Keys of a spec's [study] table.
STUDY_KEYS = ("name", "stable_error", "quantiles")


def study_path(name: str):
    """The packaged spec of study ``name``."""
    if name not in STUDIES:
        raise InvalidArgument("--study", f"unknown study {name!r}; valid: {', '.join(STUDIES)}")
    return resources.files("flexjoint").joinpath("studies", STUDIES[name])


def check_study(spec: dict[str, Any]) -> None:
    """The ``[study]`` table of a spec: ``name`` (optional) one of :data:`STUDIES`.

    Raises
    ------
    InvalidArgument
        Naming ``study.name``, with the valid names.
    """
    name = spec.get("study", {}).get("name")
    if name is not None and name not in STUDIES:
        raise InvalidArgument("study.name", f"unknown study {name!r}; valid: {', '.join(STUDIES)} (or leave it "
                                            "out for the generic summary)")


def total_iae(table, windows=None) -> np.ndarray:
    """Σ IAE over the joints and windows (labels, e.g. ``"0_10"``) of each row (NaN windows
    skipped; NaN if none)."""
    cols = columns.select(table.columns, "iae", windows)
    v = table[cols].to_numpy(float)
    s = np.nansum(v, axis=1)
    s[np.all(np.isnan(v), axis=1)] = np.nan
    return s


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _md(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _windows(table) -> list[str]:
    return columns.windows_of(columns.select(table.columns, "iae"))


def _joints(table) -> list[int]:
    return columns.joints_of(columns.select(table.columns, "iae"))


# ---------------------------------------------------------------------------------------------
# generic sweep


def render_generic(table) -> tuple[str, dict[str, Any]]:
    """A box plot of total IAE per scheme and a per-scheme summary (median, min, max)."""
    tot = total_iae(table)
    rows, data, labels = [], [], []
    for s in dict.fromkeys(table["scheme"]):
        m = (table["scheme"] == s).to_numpy()
        ok = (table["status"] == "ok").to_numpy() & m
        v = tot[ok]
        v = v[np.isfinite(v)]
        rows.append([s, int(m.sum()), int(ok.sum()), *(f"{f(v):.4g}" if v.size else "—" for f in (np.median, np.min, np.max))])
        if v.size:
            data.append(v)
            labels.append(s)
    text = "## Σ IAE over joints and windows (runs with status ok)\n\n" + _md(
        ["scheme", "cases", "ok", "median", "min", "max"], rows) + "\n"
    figs = {}
    if data:
        fig = _figure(6.0, 4.0)
        ax = fig.subplots()
        ax.boxplot(data, tick_labels=labels)
        ax.set_yscale("log")
        ax.set_ylabel("Σ IAE [rad·s]")
        ax.grid(True, lw=0.3)
        figs["iae.png"] = fig
    return text, figs


# ---------------------------------------------------------------------------------------------
# robustness


def stable(table, bound: float) -> np.ndarray:
    """A run counts as stable when it finished ("ok") with max |e| over its last second below
    ``bound`` [rad] on every joint."""
    cols = columns.select(table.columns, "max_abs_error_last_1s")
    err = table[cols].to_numpy(float).max(axis=1)
    return (table["status"] == "ok").to_numpy() & (err < bound)


def robustness_boundary(r: np.ndarray, ok: np.ndarray) -> tuple[float, float]:
    """The stable interval around r = 1 from a sorted grid of ratios ``r`` and flags ``ok``:
    midpoints between the last stable and the first unstable grid value on each side (±inf
    when the grid's end is still stable; NaN if r closest to 1 is unstable)."""
    i1 = int(np.argmin(np.abs(r - 1.0)))
    if not ok[i1]:
        return (math.nan, math.nan)
    lo, hi = i1, i1
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < r.size - 1 and ok[hi + 1]:
        hi += 1
    a = -math.inf if lo == 0 else 0.5 * (r[lo - 1] + r[lo])
    b = math.inf if hi == r.size - 1 else 0.5 * (r[hi] + r[hi + 1])
    return (a, b)


def render_robustness(table, study: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """Heatmap of max |e| (last second) over (r, m), the simulated stable interval per m against
    the chain model's linear margin, and whether they agree within the grid step."""
    bound = float(study.get("stable_error", 0.1))
    t = table.assign(r=1.0 / table["motor_inertia_scale"].to_numpy(float))
    rs = np.array(sorted(set(np.round(t["r"].to_numpy(), 12))))
    ms = sorted(set(int(m) for m in t["order"]))
    step = float(np.max(np.diff(rs))) if rs.size > 1 else math.nan
    err = np.full((len(ms), rs.size), np.nan)
    okm = np.zeros((len(ms), rs.size), bool)
    cols = columns.select(t.columns, "max_abs_error_last_1s")
    flags = stable(t, bound)
    for k, (_, row) in enumerate(t.iterrows()):
        i, j = ms.index(int(row["order"])), int(np.argmin(np.abs(rs - row["r"])))
        err[i, j] = np.nanmax(row[cols].to_numpy(float)) if row["status"] == "ok" else np.inf
        okm[i, j] = flags[k]
    oo, oc = float(t["omega_o"].iloc[0]), float(t["omega_c"].iloc[0])
    rows, margins = [], {}
    for i, m in enumerate(ms):
        lo, hi = robustness_boundary(rs, okm[i])
        a, b = input_gain_margin(m, oo, oc)
        margins[m] = (a, b)
        agree = all(not math.isfinite(s) and not (rs[0] < x < rs[-1]) or abs(s - x) <= step
                    for s, x in ((lo, a), (hi, b)))
        rows.append([m, f"({lo:.3f}, {hi:.3f})", f"({a:.3f}, {b:.3f})",
                     f"{max(abs(lo - a), abs(hi - b)):.3f}" if math.isfinite(lo + hi) else "—",
                     "yes" if agree else "no"])
    text = (f"## Stability boundary: simulation vs linear margin (ω_o = {oo:g}, ω_c = {oc:g})\n\n"
            f"Stable: the run finished with max |e| over its last second < {bound:g} rad. Grid step in r: "
            f"{step:.3f}.\n\n" + _md(["GPIO order m", "simulated stable r", "linear margin r",
                                      "largest difference", f"agree within {step:.3f}"], rows) + "\n")
    fig = _figure(8.0, 4.0)
    ax = fig.subplots()
    shown = np.log10(np.where(np.isfinite(err), np.maximum(err, 1e-9), np.nan))
    dr = step if math.isfinite(step) else 0.1
    im = ax.imshow(shown, aspect="auto", origin="lower", cmap="viridis",
                   extent=(rs[0] - dr / 2, rs[-1] + dr / 2, ms[0] - 0.5, ms[-1] + 0.5))
    for i, m in enumerate(ms):
        for j in np.nonzero(~np.isfinite(err[i]))[0]:
            ax.add_patch(_rect(rs[j] - dr / 2, m - 0.5, dr))
        a, b = margins[m]
        ax.plot([a, a], [m - 0.5, m + 0.5], color="white", lw=2)
        ax.plot([b, b], [m - 0.5, m + 0.5], color="white", lw=2)
    ax.plot([], [], color="white", lw=2, label="linear margin (design.input_gain_margin)")
    ax.plot([], [], color="tab:red", lw=6, alpha=0.6, label="diverged")
    ax.set_xlabel("r = α/α0 (true motor inertia J0/r)")
    ax.set_ylabel("GPIO order m")
    ax.set_yticks(ms)
    ax.legend(fontsize=7, loc="upper right", facecolor="0.6")
    fig.colorbar(im, ax=ax, label="log10 max |e| over the last second [rad]")
    return text, {"robustness.png": fig}


def _rect(x: float, y: float, w: float):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, 1.0, color="tab:red", alpha=0.6, lw=0)


# ---------------------------------------------------------------------------------------------
# Monte-Carlo


def montecarlo_summary(table, quantiles=(0.05, 0.25, 0.5, 0.75, 0.95)):
    """Quantiles of IAE per scheme, window and joint over the runs with status ok (a DataFrame)."""
    import pandas as pd

    recs = []
    for s in dict.fromkeys(table["scheme"]):
        sub = table[(table["scheme"] == s) & (table["status"] == "ok")]
        for w in _windows(table):
            for j in _joints(table):
                v = sub[columns.Column("iae", j, w).name].to_numpy(float)
                v = v[np.isfinite(v)]
                rec = {"scheme": s, "window": w.replace("_", "–"), "joint": f"q{j + 1}", "runs": int(v.size),
                       "failed": int(((table["scheme"] == s) & (table["status"] != "ok")).sum())}
                for p in quantiles:
                    rec[f"q{round(100 * p):02d}"] = float(np.quantile(v, p)) if v.size else math.nan
                recs.append(rec)
    return pd.DataFrame(recs)


def render_montecarlo(table, study: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """Box plots of IAE per window and joint, schemes side by side, and the quantile table."""
    qs = tuple(study.get("quantiles", (0.05, 0.25, 0.5, 0.75, 0.95)))
    summ = montecarlo_summary(table, qs)
    qcols = [c for c in summ.columns if c.startswith("q") and c[1:].isdigit()]
    rows = [[r.scheme, r.window, r.joint, r.runs, r.failed, *(f"{getattr(r, c):.4g}" for c in qcols)]
            for r in summ.itertuples()]
    n = int(len(table) / max(1, table["scheme"].nunique()))
    text = (f"## Monte-Carlo: IAE per window and joint over {n} draws per scheme (quantiles)\n\n"
            + _md(["scheme", "window", "joint", "runs ok", "failed", *qcols], rows) + "\n")
    ws, js = _windows(table), _joints(table)
    fig = _figure(3.2 * len(ws), 2.8 * len(js))
    axes = np.atleast_2d(fig.subplots(len(js), len(ws), squeeze=False))
    schemes = list(dict.fromkeys(table["scheme"]))
    for a, j in enumerate(js):
        for b, w in enumerate(ws):
            ax = axes[a, b]
            data = []
            for s in schemes:
                ok = table[(table["scheme"] == s) & (table["status"] == "ok")]
                v = ok[columns.Column("iae", j, w).name].to_numpy(float)
                data.append(v[np.isfinite(v)])
            ax.boxplot(data, tick_labels=schemes)
            ax.set_yscale("log")
            ax.set_title(f"IAE q{j + 1}, {w.replace('_', '–')} s", fontsize=9)
            ax.grid(True, lw=0.3)
    return text, {"montecarlo_iae.png": fig}, summ


# ---------------------------------------------------------------------------------------------
# tuning


def _design_choice(table) -> tuple[float, float]:
    """ω_o, ω_c of :func:`flexjoint.design.design` for the table's robot (its first row's)."""
    row = table.iloc[0]
    case = Case(robot=row["robot"], stiffness=_tuple(row["stiffness"]), motor_inertia=_tuple(row["motor_inertia"]),
                motor_damping=_tuple(row["motor_damping"]), lock=tuple(x for x in row["lock"].split(",") if x))
    d = design(robot_for(case))
    return float(d.omega_o), float(d.omega_c)


def _tuple(text: str):
    return tuple(float(x) for x in text.split(",")) if text else None


def render_tuning(table, study: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """Per scenario: log10 max |e| over the last second on the ω_o × ω_c grid, design marked."""
    choice = _design_choice(table)
    oos = sorted(set(table["omega_o"]))
    ocs = sorted(set(table["omega_c"]))
    scen = list(dict.fromkeys(table["scenario"]))
    fig = _figure(5.0 * len(scen), 4.0)
    axes = np.atleast_1d(fig.subplots(1, len(scen), squeeze=False)[0])
    cols = columns.select(table.columns, "max_abs_error_last_1s")
    lines = []
    for ax, s in zip(axes, scen):
        grid = np.full((len(ocs), len(oos)), np.nan)
        for _, r in table[table["scenario"] == s].iterrows():
            e = np.nanmax(r[cols].to_numpy(float)) if r["status"] == "ok" else np.nan
            grid[ocs.index(r["omega_c"]), oos.index(r["omega_o"])] = e
        im = ax.imshow(np.log10(grid), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(oos)), [f"{v:g}" for v in oos])
        ax.set_yticks(range(len(ocs)), [f"{v:g}" for v in ocs])
        ax.set_xlabel("ω_o [rad/s]")
        ax.set_ylabel("ω_c [rad/s]")
        ax.set_title(f"{s} scenario: log10 max |e| last 1 s (blank: failed)", fontsize=9)
        fig.colorbar(im, ax=ax)
        x = np.interp(choice[0], oos, range(len(oos)))
        y = np.interp(choice[1], ocs, range(len(ocs)))
        ax.plot([x], [y], marker="*", color="red", ms=14, label="design()")
        ax.legend(fontsize=7)
        i, j = np.unravel_index(np.nanargmin(grid), grid.shape) if np.isfinite(grid).any() else (None, None)
        if i is not None:
            lines.append(f"- {s}: smallest max |e| {grid[i, j]:.3g} rad at ω_o = {oos[j]:g}, ω_c = {ocs[i]:g}.")
    lines.append(f"- design(): ω_o = {choice[0]:g}, ω_c = {choice[1]:g}")
    return "## Tuning grid\n\n" + "\n".join(lines) + "\n", {"tuning.png": fig}


def render(table, study: dict[str, Any]) -> tuple[str, dict[str, Any], Any]:
    """(markdown, {file name: Figure}, extra table or None) for a sweep's results."""
    name = study.get("name")
    text, figs = render_generic(table)
    extra = None
    if name == "robustness":
        t2, f2 = render_robustness(table, study)
    elif name == "montecarlo":
        t2, f2, extra = render_montecarlo(table, study)
    elif name == "tuning":
        t2, f2 = render_tuning(table, study)
    else:
        return text, figs, None
    return text + "\n" + t2, {**figs, **f2}, extra
