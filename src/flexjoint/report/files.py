"""The reproduction's data files, formatted from its findings
(:class:`flexjoint.experiments.findings.Findings`):

- ``table2.json`` — a list of rows ``{"plant", "scheme", "window": [t0, t1], "iae": [q1, q2] |
  null, "itae": [q1, q2] | null, "paper_iae": [q1, q2] | null, "paper_itae"}``;
- ``table2.csv`` — the same flattened, with ours/paper ratios and the run's settings;
- ``runs.csv`` — the plan's results table, one row per case;
- ``investigation.json`` — the variant runs and the chain-model margins;
- ``ablations.json`` / ``ablations.csv`` — one row per ablation run;
- ``metadata.json`` — command, versions, machine, robots, scenario, controllers, every run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._io import to_json
from ._format import csv_text, pad, wlabel, wname

if TYPE_CHECKING:  # type hints only: the renderers never import the computing side
    from ..experiments.findings import Findings, RunSummary

__all__ = ["table2_rows", "table2_csv", "runs_csv", "investigation_data", "ablation_rows", "ablations_csv",
           "metadata", "json_text"]


def json_text(obj: Any) -> str:
    """Strict JSON (NaN → null), indented, ending in a newline."""
    return to_json(obj)


def table2_rows(f: "Findings") -> list[dict]:
    """Table 2 rows (the ``table2.json`` schema), plants and schemes in plan order."""
    return [{"plant": r.plant, "scheme": r.scheme, "window": list(r.window),
             "iae": None if r.iae is None else list(r.iae), "itae": None if r.itae is None else list(r.itae),
             "paper_iae": None if r.paper_iae is None else list(r.paper_iae),
             "paper_itae": None if r.paper_itae is None else list(r.paper_itae)} for r in f.table2]


def table2_csv(f: "Findings") -> str:
    """``table2.csv``: Table 2 flattened, with ours/paper ratios and the run's settings."""
    header = ["plant", "scheme", "t0", "t1", "iae_q1", "iae_q2", "itae_q1", "itae_q2",
              "paper_iae_q1", "paper_iae_q2", "paper_itae_q1", "paper_itae_q2",
              "ratio_iae_q1", "ratio_iae_q2", "ratio_itae_q1", "ratio_itae_q2",
              "start", "discretization", "variation", "log_every", "status", "case_id"]
    out = []
    for r in f.table2:
        c, n = r.case, 2
        out.append([r.plant, r.scheme, r.window[0], r.window[1], *pad(r.iae, n), *pad(r.itae, n),
                    *pad(r.paper_iae, n), *pad(r.paper_itae, n), *pad(r.ratio_iae, n), *pad(r.ratio_itae, n),
                    c.start, c.discretization, c.variation, c.log_every, r.status, c.case_id])
    return csv_text(header, out)


def runs_csv(f: "Findings") -> str:
    """``runs.csv``: the plan's results table."""
    return f.runs_table.to_csv(index=False)


def _windows(run: "RunSummary") -> list[dict]:
    return [{"window": list(m.window), "iae": None if m.iae is None else list(m.iae),
             "itae": None if m.itae is None else list(m.itae)} for m in run.windows]


def investigation_data(f: "Findings") -> dict:
    """``investigation.json``: the variant runs and the chain-model margins."""
    runs = [{"plant": s.plant, "label": s.label, "case_id": s.case.case_id, "case": s.case.to_dict(),
             "status": s.status, "wall_time_s": s.wall_time_s, "windows": _windows(s),
             "saturated_fraction": {wname(m.window): sat for m, sat in zip(s.windows, s.saturated)},
             "max_abs_tau_v": s.max_abs_tau_v} for s in f.checks]
    mg = f.margins
    return {"runs": runs, "analysis": {
        "input_gain_margin": {f"m={m}": list(v) for m, v in mg.by_order.items()} if mg else {},
        "input_gain_margin_m5_omega_o": {f"ω_o={w:g}": list(v) for w, v in mg.m5_by_omega_o.items()} if mg else {},
    }}


def ablation_rows(f: "Findings") -> list[dict]:
    """One row per ablation run (``ablations.json``)."""
    return [{"plant": pa.plant, "label": a.run.label, "law": a.law, "m": a.m, "anti_windup": a.anti_windup,
             "lam": a.lam, "case_id": a.run.case.case_id, "status": a.run.status, "windows": _windows(a.run),
             "total_iae": list(a.total_iae), "chattering_index": a.chattering, "saturated_fraction": a.saturated,
             "wall_time_s": a.run.wall_time_s} for pa in f.ablations for a in pa.runs]


def ablations_csv(f: "Findings") -> str:
    """``ablations.csv``: label, law, m, IAE per window and joint, chattering and saturation."""
    header = ["plant", "label", "law", "m", "anti_windup", "status"]
    for w in f.settings.windows:
        header += [f"iae_q1_{wlabel(w)}", f"iae_q2_{wlabel(w)}"]
    header += ["chattering_q1", "chattering_q2", "saturated_q1", "saturated_q2"]
    out = []
    for pa in f.ablations:
        for a in pa.runs:
            r = [pa.plant, a.run.label, a.law, a.m, a.anti_windup or "none", a.run.status]
            for m in a.run.windows:
                r += pad(m.iae, 2)
            out.append(r + list(a.chattering) + list(a.saturated))
    return csv_text(header, out)


def _robot(model) -> dict:
    d = {"plant": model.plant, "name": model.name, "links": model.links, "n": model.n,
         "joint_names": list(model.joint_names), "K": model.K.tolist(), "J": model.J.tolist(), "B": model.B.tolist(),
         "body_masses": model.body_masses.tolist(), "gravity_at_q0_Nm": model.gravity_q0.tolist()}
    if model.closed_form_params:
        d["closed_form_params"] = dict(model.closed_form_params)
    return d


def metadata(f: "Findings", files: list[str]) -> dict:
    """``metadata.json``: command, versions, machine, robots, scenario, controllers, every run;
    ``files`` the names of the set's other files."""
    s, m = f.settings, f.metadata
    c = s.base
    return {
        "command": s.command, "created_unix": m.created_unix, "wall_time_total_s": s.wall_time_s,
        "executor": s.executor, "versions": dict(m.versions), "platform": m.platform, "cpu_count": m.cpu_count,
        "robots": {p: _robot(m.robots[p]) for p in s.plants},
        "scenario": {"name": "paper, Section 4", "duration_s": s.duration, "dt_s": c.dt,
                     "torque_limit_Nm": c.torque_limit, "windows": [list(w) for w in s.windows],
                     "variation": c.variation},
        "controllers": {row: {"law": s.laws[case.scheme], "m": case.order, "omega_o": case.omega_o,
                              "omega_c": case.omega_c, **({"lambda": case.lam, "anti_windup": None}
                                                          if case.scheme == "csmc" else {})}
                        for (p, row), case in s.main.items() if p == s.plants[0]},
        "start": c.start, "discretization": c.discretization, "log_every": c.log_every, "seed": c.seed,
        "noise_std": c.noise_std, "metrics": "flexjoint.metrics.integrate_abs_error, rectangle rule",
        "runs": [{"case_id": r.case_id, "label": r.label, "plant": r.plant, "scheme": r.scheme, "status": r.status,
                  "wall_time_s": r.wall_time_s} for r in m.runs],
        "files": sorted(set(files + ["metadata.json", "report.md"])),
    }
