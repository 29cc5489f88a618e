"""The investigation section of ``report.md``: why the proposed scheme's 10–30 s window departs
from the paper, every claim next to the number that supports it — formatted from
:class:`flexjoint.experiments.findings.Investigation`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._format import joined_times, md_table, nums, seg_text, short_status, vec, wname

if TYPE_CHECKING:  # type hints only: the renderers never import the computing side
    from ..experiments.case import Case
    from ..experiments.findings import Findings, Investigation

__all__ = ["investigation_md", "describe"]


def describe(case: "Case", base: "Case") -> str:
    """The variant's scheme and the fields in which it differs from its base run."""
    bits = [f"{case.scheme} m={case.order} ω_o={case.omega_o:g}"]
    for k, text in (("anti_windup", "aw={}"), ("discretization", "{}"), ("start", "start={}"),
                    ("variation", "var={}"), ("disturbance_scale", "d×{:g}")):
        v = getattr(case, k)
        if v != getattr(base, k) or k in ("discretization", "start", "variation"):
            bits.append(text.format(v))
    bits.append("τmax=" + ("∞" if case.torque_limit is None else f"{case.torque_limit:g}"))
    return " ".join(bits)


def _rows_md(inv: "Investigation") -> list[str]:
    sa, sb = inv.stretch
    rows = [[r.run.label, describe(r.run.case, inv.faithful), *(nums(m.iae) for m in r.run.windows),
             vec(r.saturated_in_stretch, "{:.2f}"), short_status(r.run.status)] for r in inv.rows]
    return [md_table(["variant", "spec", *(f"IAE {wname(w)}" for w in inv.windows),
                      f"sat. share {sa:.1f}–{sb:.1f} s", "status"], rows) + "\n"]


def _not_md(inv: "Investigation") -> list[str]:
    """Where the error is, and what it is not: the disturbances, saturation."""
    sa, sb = inv.stretch
    w2 = inv.windows[1]
    L = []
    loc = inv.location
    if loc is not None:
        L.append(f"**Where the error is.** α/α0 leaves the GPIO(m = 5) loop's margin on {sa:.1f}–{sb:.1f} s (analysis "
                 f"below); {loc.iae_share_percent:.1f} % of the faithful run's {wname(w2)} IAE falls there "
                 f"(figure below, panel b). Elsewhere in the window max |e| stays within "
                 f"{loc.outside_min:.1e}–{loc.outside_max:.1e} rad. In {sa:.1f}–{sb:.1f} s the commanded torque "
                 f"reaches {loc.tau_peak:.0f} N·m, {loc.tau_over_limit:.1f}× the ±{loc.torque_limit:g} N·m limit "
                 f"(panel c), and the torque is saturated on {vec(loc.saturated, '{:.2f}')} of the samples.\n")
    nd = inv.no_disturbance
    if nd is not None:
        L.append(f"**It is not the time-varying d1.** With d1 = d2 = 0 the window is still {nums(nd.iae)} (faithful "
                 f"{nums(nd.ref)}, {joined_times(nd.ratios)} of it).\n")
    sat = inv.saturation
    if sat is not None:
        txt = ("**It is not caused by saturation either: saturation bounds it.** Without the torque limit the same run "
               + (f"diverges: {sat.no_limit_status.split(';')[0]}." if sat.no_limit_status != "ok" else "stays bounded."))
        if sat.anti_windup is not None:
            txt += (f" Anti-windup (clamp) gives {nums(sat.anti_windup.iae)} ({joined_times(sat.anti_windup.ratios)} "
                    "the faithful run).")
        txt += (" Unsaturated, S = −τ_v (eq. 14) and τ_v only chatters by ±λ·dt, so the sliding term plays no part; "
                "under saturation τ_v winds up")
        if sat.lam is not None:
            txt += f" (λ = {sat.lam:g} instead of {sat.faithful_lam:g}: {wname(w2)} {nums(sat.lam_iae)}, ablations)"
        L.append(txt + ".\n")
    return L


def _margin_md(f: "Findings") -> list[str]:
    mg = f.margins
    L = ["**It is the input-gain error α/α0 exceeding the GPIO(m = 5) loop's margin.** The controller uses "
         "α0 = M0⁻¹K0J0⁻¹; the lumped disturbance ξ = q⁗ − α0τ then contains (α − α0)τ, so the observer feeds "
         f"back on the law's own torque. On the chain Λ⁗ = α τ with the paper's gains (ω_o = {mg.omega_o:g}, "
         f"ω_c = {mg.omega_c:g}), the loop GPIO(m) + eq. (13) (unsaturated, τ_v = 0) is stable only for α/α0 in:\n",
         md_table(["GPIO order", "stable α/α0 interval"],
                  [[f"m={m}", f"({x:.3f}, {y:.3f})"] for m, (x, y) in mg.by_order.items()]) + "\n",
         f"The higher the order, the narrower: the interval is {mg.widths[1]:.3f} wide for m = 1 and "
         f"{mg.widths[5]:.3f} for m = 5 (the higher-order GPIO's ξ-estimate has more phase lead and a resonant peak "
         "near ω_o). Raising ω_o hardly widens it for m = 5: "
         + ", ".join(f"ω_o={w:g} ({x:.3f}, {y:.3f})" for w, (x, y) in mg.m5_by_omega_o.items()) + ".\n"]
    return L


def _drift_md(f: "Findings") -> list[str]:
    inv, mg = f.investigation, f.margins
    d = inv.drift
    sa, sb = inv.stretch
    lo1, hi1 = mg.by_order[1]
    w2 = inv.windows[1]
    L = [f"Along the reference, the paper's own variations give α/α0 ∈ [{d.min:.3f}, {d.max:.3f}]; in "
         f"{sa:.1f}–{sb:.1f} s it reaches [{d.stretch_min:.3f}, {d.stretch_max:.3f}] — ΔJ has its minimum "
         f"J = {d.J_min:.3g} kg·m² (J0/J = {d.J0_over_J:.3f}) at t = {d.t_J_min:.1f} s, and ΔK, Δm add "
         f"{d.others_percent:.0f} % on top. That is beyond the m = 5 upper bound {mg.by_order[5][1]:.3f} and inside "
         f"the ESO's ({lo1:.2f}, {hi1:.2f}). The frozen-time linearization of the full flexible plant (true M, K, J, "
         f"B, gravity stiffness) with GPIO m = 5 has its largest growth rate {d.growth_m5_max:.1f} 1/s (at t = "
         f"{d.t_growth_m5_max:.1f} s; unstable on {seg_text(d.unstable_m5)}); with the ESO the maximum is "
         f"{d.growth_m1_max:.2f} 1/s."]
    nj = inv.no_dj
    L.append("The run confirms it: with ΔJ removed "
             + (f"the {wname(w2)} window drops to {nums(nj.iae)}, {joined_times(nj.paper_ratios)} the "
                f"paper's, and the torque saturates on {vec(nj.saturated, '{:.2f}')} of the "
                f"samples in {sa:.1f}–{sb:.1f} s." if nj.iae else
                "(not run)." if not nj.run else f"(the run does not reach {wname(w2)}).") + "\n")
    return L


def _ruled_out_md(inv: "Investigation") -> list[str]:
    w1, w2, w3 = inv.windows
    bits = []
    dc = inv.discretization
    if dc is not None:
        fd = dc.faithful
        per = "; ".join(f"{r.discretization}: {wname(w1)} {nums(r.iae_first)}, {wname(w3)} {nums(r.iae_last)}"
                        for r in dc.runs)
        bits.append(f"the GPIO discretization (the {wname(w2)} IAE differs from the {fd.discretization} one "
                    f"by at most {dc.max_change_percent:.0f} %; {per}, against {fd.discretization} "
                    f"{nums(fd.iae_first)} and {nums(fd.iae_last)})")
    st = inv.start
    if st is not None:
        bits.append(f"the start (it changes {wname(w1)}: from {st.start} {nums(st.iae_first)}, "
                    f"{joined_times(st.paper_ratios)} the paper's; from {st.other_start} {nums(st.other_iae_first)}, "
                    f"{joined_times(st.other_paper_ratios)}; the {wname(w2)} window moves from "
                    f"{nums(st.iae_second)} to {nums(st.other_iae_second)})")
    bw = inv.bandwidth
    if bw is not None:
        bits.append(f"the observer bandwidth (ω_o = {bw.omega_o:g} gives {wname(w2)} {nums(bw.iae)}: "
                    f"{joined_times(bw.faithful_ratios)} the faithful run, still {joined_times(bw.paper_ratios)} "
                    "the paper's)")
    bits.append("the window definitions (the error lives inside 10–30 s under any reading of the paper's prose)")
    return ["**Other candidates, ruled out by the table:** " + "; ".join(bits) + ".\n"]


def investigation_md(f: "Findings", figure: tuple | None) -> list[str]:
    """The investigation section; ``figure`` the investigation figure's (name, draw, caption)."""
    inv = f.investigation
    w1, w2 = inv.windows[:2]
    sa, sb = inv.stretch
    fa = inv.faithful
    L = ["## Investigation: why the proposed scheme's 10–30 s window departs from the paper\n",
         f"Each variant changes one thing from the faithful run (printed plant, {inv.duration:g} s, "
         f"start {fa.start}, GPIO {fa.discretization}); IAE [q1, q2]. The paper's proposed scheme: "
         f"{wname(w1)} {nums(inv.paper_first)}, {wname(w2)} {nums(inv.paper_second)}.\n"]
    L += _rows_md(inv) + _not_md(inv) + _margin_md(f) + _drift_md(f)
    if figure is not None:
        name, _, caption = figure
        L.append(f"![investigation]({name})\n\n*{caption}*\n")
    L += _ruled_out_md(inv)
    L.append(f"**Conclusion.** Our faithful implementation, with the paper's ΔJ acting on the plant's motor inertia and "
             f"the nominal α0 in the law, leaves the stability region of the m = 5 GPIO loop during {sa:.1f}–{sb:.1f} s; "
             "the torque limit turns the divergence into a bounded, saturated oscillation that ends when J(t) "
             f"recovers. The paper's {wname(w2)} numbers {nums(inv.paper_second)} are those of a loop that stayed "
             "stable there. The simplest explanation consistent with them is that the input gain the paper's controller "
             f"saw did not drift by {inv.drift.excess_percent:+.0f} % — e.g. ΔJ not acting on the plant's J θ̈ term, or "
             "the true α used in the law. We cannot tell which from the paper. The faithful law and scenario stay the "
             "default; `--variation paper-no-dJ` is the explanatory option (every other choice unchanged), and both "
             "are reported here.\n")
    return L
