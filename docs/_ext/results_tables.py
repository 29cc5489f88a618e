"""Render the committed results (``benchmarks/results/*.json``, Table 2's reference) as Markdown tables.

At ``builder-inited`` each renderer reads one results file and writes
``docs/_generated/<name>.md``, which the pages include (MyST ``{include}``); a file is rewritten
only when its text changed, so an unchanged result does not rebuild the pages. Nothing here is
typed by hand: each table carries the command, date, machine and versions of the run that
produced it, read from the same file. The scaling table is the benchmark's own renderer
(:func:`flexjoint.bench.markdown_table`), the others are defined below.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sphinx.application import Sphinx

from flexjoint import bench


def _fmt(x: Any, spec: str = ".3g") -> str:
    """``x`` formatted, or an em dash for a missing or non-finite value."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return format(x, spec)


def _cell(text: str) -> str:
    """Text made safe for a Markdown table cell (a literal ``|`` would split the cell)."""
    return text.replace("|", "\\|")


def _versions(v: dict) -> str:
    return ", ".join(f"{k} {val}" for k, val in v.items() if k != "flexjoint_kernels")


def _load(la: Any) -> str:
    return ", ".join(f"{x:.2g}" for x in la[:1]) if la else "?"


def scaling(data: dict) -> str:
    """The scaling benchmark (``bench.json``): one row per robot, the benchmark's own table."""
    m = data["machine"]
    head = (f"From `benchmarks/results/bench.json`: `{data['command']}`, {data['wall_time_s'] / 60:.0f} min "
            f"wall; {m.get('cpu_model', '?')}, {m.get('cpu_count', '?')} cores; "
            f"{_versions(data['versions'])}.")
    return head + "\n\n" + bench.markdown_table(data) + "\n"


def _track(r: dict) -> str:
    if r["track_status"] == "ok":
        return f"finished, max abs(e) {r['track_max_abs_error_rad']:.2g} rad"
    return _cell(r["track_status"].split("; kept")[0])


def design_omega(data: dict) -> str:
    """The observer bandwidth the design chose for each robot of ``bench.json`` and its 1 s run."""
    dur = data["config"]["track_duration"]
    lines = [(f"| robot | n | design ω_o [rad/s] | {dur:g} s tracking run (0.1 rad sinusoids, gravity, "
              "no torque limit; the design with model compensation where the run used it) |"), "|---|---|---|---|"]
    for r in data["results"]:
        lines.append(f"| {r['robot']} | {r['n']} | {_fmt(r['track_design']['omega_o'], '.4g')} | {_track(r)} |")
    return "\n".join(lines) + "\n"


def _short(res: dict | None) -> str:
    """A run's max |e| over the last second, or what ended it ('lost', 'diverged')."""
    if not res:
        return "—"
    status = res["status"]
    if status.startswith("tracking lost"):
        return "lost"
    if status.startswith("diverged"):
        return "diverged"
    return _fmt(res["max_abs_error_last_s"], ".1e")


def _needed(x: float | None, omega_c: float | None) -> str:
    """An 'ω_o needed' cell: '≤ x' where the bisection's floor 1.5 ω_c already met the target."""
    if x is None or omega_c is None:
        return "—"
    return ("≤ " if x == max(1.5 * omega_c, 1.0) else "") + _fmt(x, ".4g")


def design_table(data: dict) -> str:
    """The design on every arm (``design_table.json``): plain and model-compensated side by side."""
    m = data["machine"]
    la = m.get("load_average") or []
    head = (f"From `benchmarks/results/design_table.json` ({data['wall_time_s'] / 60:.0f} min of rows; "
            f"{m.get('cpu_model', '?')}, {m.get('cpu_count', '?')} cores, load average "
            f"{', '.join(f'{x:.3g}' for x in la)} at the start; {_versions(data['versions'])}).")
    cols = ("robot", "n", "elastic modes [rad/s]", "ω_o plain / comp. [rad/s]", "ω_c [rad/s]",
            "dt [s] plain / comp.", "nominal 3 s, max \\|e\\| last 1 s [rad]: plain / comp.",
            "arm 10 s, max \\|e\\| last 1 s [rad]: plain / comp.", "ω_o needed [rad/s]: plain / comp.",
            "ref. torque / limit")
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in data["rows"]:
        d, dc = r["design"], r.get("design_model_compensation") or {}
        lo, hi = d["elastic_modes_rad_s"]
        lines.append(
            f"| {r['robot']} | {r['n']} | {_fmt(lo)}–{_fmt(hi, '.4g')} | "
            f"{_fmt(d['omega_o'], '.4g')} / {_fmt(dc.get('omega_o'), '.4g')} | {_fmt(d['omega_c'])} | "
            f"{_fmt(r['dt_used'], 'g')} / {_fmt(r.get('dt_used_model_compensation'), 'g')} | "
            f"{_short(r['nominal'])} / {_short(r.get('nominal_model_compensation'))} | "
            f"{_short(r['arm'])} / {_short(r.get('arm_model_compensation'))} | "
            f"{_needed(r['omega_o_needed'], d['omega_c'])} / "
            f"{_needed(r.get('omega_o_needed_model_compensation'), dc.get('omega_c'))} | "
            f"{_fmt(r.get('reference_torque_ratio'), '.2g')} |")
    return head + "\n\n" + "\n".join(lines) + "\n"


def simulate_speed(data: dict) -> str:
    """The closed loop's cost per period against Pinocchio's ABA (``simulate.json``)."""
    m = data["machine"]
    head = (f"From `benchmarks/results/simulate.json`: `{data['command']}`, {data['date']}; "
            f"{m.get('cpu', '?')}, {m.get('cpu_count', '?')} cores, load average "
            f"{_load(m.get('load_average_at_start'))} at the start and {_load(m.get('load_average_at_end'))} "
            f"at the end; {_versions(data['versions'])}.")
    lines = [("| arm | n | Pinocchio ABA [µs] | RK4 plant period [µs] (× ABA) | whole control period [µs] "
              "(× ABA) | CPU time: RK4 / period (× ABA) |"), "|---|---|---|---|---|---|"]
    for a in data["arms"]:
        lines.append(
            f"| {a['robot']} | {a['n']} | {_fmt(a['aba_ref_us'])} | {_fmt(a['plant_rk4_us'])} "
            f"({a['plant_rk4_over_aba']:.2f}×) | {_fmt(a['control_period_us'])} "
            f"({a['control_period_over_aba']:.2f}×) | {a['plant_rk4_cpu_over_aba']:.2f}× / "
            f"{a['control_period_cpu_over_aba']:.2f}× |")
    return head + "\n\n" + "\n".join(lines) + "\n"


def kernels(data: dict) -> str:
    """Each compiled kernel against Pinocchio's ABA (``kernels.json``)."""
    m = data["machine_before"]
    head = (f"From `benchmarks/results/kernels.json` (`python benchmarks/bench_kernels.py --statistic "
            f"{data['statistic']}`: the {data['statistic']} of {data['repeats']} repeats, batch "
            f"{data['batch']}, {data['threads']} thread; {m.get('cpu_model', '?')}, {m.get('cpu_count', '?')} "
            f"cores, load average {_load(m.get('load_average'))} at the start; "
            f"{_versions(data['versions'])}). Times in µs per call, ratios against `pin.abaInParallel`.")
    lines = [("| robot | n | Pinocchio ABA | ABA (× Pinocchio) | CRBA | RNEA (into) | RK4 step | "
              "`flatness.forward`: kernel + overhead |"), "|---|---|---|---|---|---|---|---|"]
    for name, r in data["robots"].items():
        fwd = (f"{_fmt(r.get('forward_kernel_us'))} + {_fmt(r.get('forward_overhead_us'))}"
               if r.get("forward_kernel_us") is not None else "—")
        lines.append(
            f"| {name} | {r['n']} | {_fmt(r['pin_aba_us'])} | {_fmt(r['aba_us'])} ({r['aba_ratio']:.2f}×) | "
            f"{_fmt(r.get('crba_us'))} | {_fmt(r.get('rnea_into_us'))} | {_fmt(r.get('rk4_us'))} | {fwd} |")
    return head + "\n\n" + "\n".join(lines) + "\n"


def alpha0(data: dict) -> str:
    """The control period with the α0 products dense and by recursions (``alpha0.json``)."""
    m = data["machine"]
    fits = data["exponents"]
    lo, hi = data["fit_range"]
    head = (f"From `benchmarks/results/alpha0.json` (`{data['command']}`; {m.get('cpu_model', '?')}, "
            f"{m.get('cpu_count', '?')} cores, load average {_load(data['load_average'][0])} at the start; "
            f"{_versions(data['versions'])}). Spatial chains, CSMC + GPIO m = 5 + RK4 at dt = "
            f"{data['dt']:g} s, µs per control period; the library takes the recursions from "
            f"{data['threshold']} joints. Growth over n = {lo}…{hi}: dense n^{fits['dense']['exponent']:.2f}, "
            f"recursions n^{fits['recursive']['exponent']:.2f}.")
    lines = ["| n | dense (CRBA + Cholesky) | recursions (RNEA + ABA) | recursions / dense | the library runs |",
             "|---|---|---|---|---|"]
    for r in data["rows"]:
        lines.append(f"| {r['n']} | {_fmt(r['dense_us'])} | {_fmt(r['recursive_us'])} | {r['ratio']:.2f} | "
                     f"{r['library_path']} |")
    return head + "\n\n" + "\n".join(lines) + "\n"


def _ratio_cell(ours: float, paper: float) -> str:
    return f"{ours:.4g} / {paper:.4g} ({ours / paper:.2f}×)"


def table2(data: dict) -> str:
    """Table 2 of the reproduction on the printed plant, ours / paper (ratio), from the reference file.

    ``tests/reference/table2.json`` is what the slow regression test holds ``flexjoint reproduce``
    to; its rows are ours, its ``paper_table2`` the paper's cells.
    """
    prod = data["produced_by"]
    paper = data["paper_table2"]["cells"]
    head = (f"From `tests/reference/table2.json` (`{prod['command']}`, source commit {prod['source_commit']}; "
            f"{_versions(prod['versions'])}).")
    lines = ["| scheme | window | IAE q1 | IAE q2 | ITAE q1 | ITAE q2 |", "|---|---|---|---|---|---|"]
    for r in data["rows"]:
        if r["plant"] != "printed":
            continue
        t0, t1 = r["window"]
        cell = paper[f"{r['scheme']}/{t0:g}-{t1:g}"]
        cells = [_ratio_cell(r[k][j], cell[k][j]) for k in ("iae", "itae") for j in (0, 1)]
        lines.append(f"| {r['scheme']} | {t0:g}–{t1:g} s | " + " | ".join(cells) + " |")
    return head + "\n\n" + "\n".join(lines) + "\n"


#: output name → (results file, relative to the repository, renderer)
TABLES: dict[str, tuple[str, Callable[[dict], str]]] = {
    "bench_scaling": ("benchmarks/results/bench.json", scaling),
    "bench_design_omega": ("benchmarks/results/bench.json", design_omega),
    "design_table": ("benchmarks/results/design_table.json", design_table),
    "simulate_speed": ("benchmarks/results/simulate.json", simulate_speed),
    "kernels": ("benchmarks/results/kernels.json", kernels),
    "alpha0": ("benchmarks/results/alpha0.json", alpha0),
    "table2": ("tests/reference/table2.json", table2),
}


def render_all(root: Path, out_dir: Path) -> list[Path]:
    """Write every table of :data:`TABLES` into ``out_dir``; return the files written.

    Parameters
    ----------
    root : Path
        The repository (the results files' paths in :data:`TABLES` are relative to it).
    out_dir : Path
        Where the ``.md`` includes go (``docs/_generated``).

    Returns
    -------
    list of Path
        The files whose text changed (and so were written).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    cache: dict[str, dict] = {}
    written = []
    for name, (source, render) in TABLES.items():
        if source not in cache:
            cache[source] = json.loads((root / source).read_text(encoding="utf-8"))
        text = render(cache[source])
        path = out_dir / f"{name}.md"
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            written.append(path)
    return written


def _builder_inited(app: Sphinx) -> None:
    render_all(Path(app.config.results_root), Path(app.srcdir) / "_generated")


def setup(app: Sphinx) -> dict:
    app.add_config_value("results_root", "", "env")
    app.connect("builder-inited", _builder_inited)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
