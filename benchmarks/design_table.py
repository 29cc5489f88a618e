"""Does the design track on every arm? A table over the benchmark's robots under design defaults.

For each robot: :func:`flexjoint.design.design` with its defaults (CSMC, GPIO m = 5, the arm
scenario), then

- *nominal*: the arm scenario's reference with no disturbance and exact parameters
  (``arm_scenario(variation=0, d1_fraction=0, d2_fraction=0)``, URDF torque limits), 3 s: the
  largest |e| over the last second (target ≤ 1e-4 rad);
- *arm*: :func:`flexjoint.scenarios.arm_scenario` (±10 % K, J, masses, d1/d2 sized to gravity),
  10 s: status and the largest |e| over the last second (target ≤ 1e-2 rad);
- *ω_o needed*: the smallest ω_o (bisection on log ω_o, 7 steps, the other gains from the design)
  for which the nominal run meets its target; without and with ``compensation="model"``;
- *model comp.*: the compensated design (``design(robot, compensation="model")``, rule R1m in
  place of R1, at its own dt), its nominal and arm runs; its bisection starts from its ω_o;
- *why*: for every missed target, the reasons computed from the row (run status, the reference
  torque against the limits, saturated samples, the sampled margin against the α/α0 range).

Robots: the physical two-link (its URDF data), the example-robot-data arms with the scaling
benchmark's uniform spring data (``bench.ARM_SPRING``: K = 1000 N·m/rad, J = 0.5 kg·m²,
B = 1 N·m·s/rad on every joint, panda's fingers locked) and the chain family
(``planar-chain-N``, ``spatial-chain-N``: one 1.2 m, 6 kg arm cut into N links, its springs and
motors from :func:`flexjoint.chains.family_parameters`). The
same rule for every row; nothing is tuned per row. Where ``dt = 1e-4`` cannot carry the ω_o the
modes need, the runs use the design's ``dt_suggested``.

Usage: ``python benchmarks/design_table.py [--only NAME,...] [--out benchmarks/results/design_table]``;
writes ``<out>.json`` and ``<out>.md`` after every row. Rows in parallel: one process per
``--only`` list with its own ``--out``, then ``--merge A.json B.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from flexjoint import bench, chains, scenarios, simulate
from flexjoint._io import versions
from flexjoint.design import design
from flexjoint.loading import load

ROWS = (["two-link"] + [f"{k}-chain-{n}" for n in (2, 4, 8) for k in ("spatial", "planar")]
        + ["ur5", "panda", "z1", "xarm7", "ur10", "so100"]
        + [f"{k}-chain-{n}" for n in (16, 32, 64) for k in ("spatial", "planar")])
NOMINAL_TARGET = 1e-4
ARM_TARGET = 1e-2


def make_robot(name: str):
    """The row's robot (see the module docstring for the spring data)."""
    if name == "two-link" or chains.parse_family_name(name) is not None:
        return load(name)  # their own spring data
    return load(name, lock=bench.DEFAULT_ARMS.get(name, ()), **bench.ARM_SPRING)


def run(robot, controller, sc) -> dict:
    """One closed-loop run: status, max |e| over the last second, peak |τ| / limit, wall time."""
    t0 = time.perf_counter()
    res = simulate.simulate(robot, controller, sc, compute_xi=False, progress=False, log_every=10)
    last = res.t >= sc.duration - 1.0 - 1e-9
    err = float(np.abs(res.error[last]).max()) if res.ok and last.any() else math.nan
    lim = sc.torque_limits
    sat = float(np.mean(np.abs(res.tau) >= lim * (1 - 1e-12))) if res.t.size else math.nan
    return {"status": res.status, "max_abs_error_last_s": err, "saturated_fraction": sat,
            "wall_s": time.perf_counter() - t0}


def nominal(robot, dt):
    return scenarios.arm_scenario(robot, variation=0.0, d1_fraction=0.0, d2_fraction=0.0, duration=3.0, dt=dt)


def omega_o_needed(robot, d, dt, compensation=None, steps=7, known=None) -> float | None:
    """Smallest ω_o meeting the nominal target, ω_c and λ from the design ``d`` (None: not within 4×
    the design's ω_o). ``known``: ω_o → already measured pass/fail (the design-default run)."""
    from flexjoint import controllers as ctl

    cache = dict(known or {})

    def ok(wo):
        if wo not in cache:
            extra = {} if compensation is None else {"compensation": compensation}
            c = ctl.CSMC.from_bandwidth(robot.n, omega_c=d.omega_c, omega_o=wo, m=d.order, lam=d.lam, **extra)
            cache[wo] = meets_nominal(run(robot, c, nominal(robot, dt)))
        return cache[wo]

    hi = d.omega_o
    if not ok(hi):
        hi *= 4.0
        if not ok(hi):
            return None
    lo = max(1.5 * d.omega_c, 1.0)
    if ok(lo):
        return lo
    a, b = math.log(lo), math.log(hi)
    for _ in range(steps):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if ok(math.exp(mid)) else (mid, b)
    return math.exp(b)


def meets_nominal(r: dict) -> bool:
    return r["status"] == "ok" and r["max_abs_error_last_s"] <= NOMINAL_TARGET


def torque_ratio(robot, dt) -> float:
    """The torque the arm scenario's reference needs (exact flatness map) over the URDF limit, max over joints."""
    from flexjoint.design import _reference_torque_ratio

    sc = scenarios.arm_scenario(robot, dt=dt)
    return _reference_torque_ratio(robot, sc, np.linspace(0.0, sc.duration, 201))


def designed(robot, compensation=None):
    """The design at dt = 1e-4, or at its ``dt_suggested`` when 1e-4 cannot carry its ω_o."""
    d = design(robot, compensation=compensation)
    dt = d.dt if d.dt_ok else d.dt_suggested
    return (d, dt) if dt == d.dt else (design(robot, dt=dt, compensation=compensation), dt)


def row(name: str) -> dict:
    robot = make_robot(name)
    d, dt = designed(robot)
    out = {"robot": name, "n": robot.n, "design": d.to_dict(), "dt_used": dt, "load_average_start": os.getloadavg(),
           "nominal": run(robot, d.controller(), nominal(robot, dt)),
           "arm": run(robot, d.controller(), scenarios.arm_scenario(robot, dt=dt))}
    out["reference_torque_ratio"] = torque_ratio(robot, dt)
    out["omega_o_needed"] = omega_o_needed(robot, d, dt, known={d.omega_o: meets_nominal(out["nominal"])})
    dc, dtc = designed(robot, "model")
    out["design_model_compensation"] = dc.to_dict()
    out["dt_used_model_compensation"] = dtc
    out["nominal_model_compensation"] = run(robot, dc.controller(), nominal(robot, dtc))
    out["arm_model_compensation"] = run(robot, dc.controller(), scenarios.arm_scenario(robot, dt=dtc))
    out["omega_o_needed_model_compensation"] = omega_o_needed(
        robot, dc, dtc, compensation="model", known={dc.omega_o: meets_nominal(out["nominal_model_compensation"])})
    out["load_average_end"] = os.getloadavg()
    out["why"] = why(out)
    return out


def why(r: dict) -> list[str]:
    """Computed reasons for every missed target of a row (empty when all are met)."""
    out = []
    runs = (("nominal", r["nominal"], NOMINAL_TARGET), ("arm", r["arm"], ARM_TARGET),
            ("nominal, model comp.", r.get("nominal_model_compensation"), NOMINAL_TARGET),
            ("arm, model comp.", r.get("arm_model_compensation"), ARM_TARGET))
    for label, res, target in runs:
        if res is None:
            continue
        err = res["max_abs_error_last_s"]
        if res["status"] == "ok" and err is not None and math.isfinite(err) and err <= target:
            continue
        reasons = []
        if res["status"] != "ok":
            reasons.append(res["status"].split(";")[0])
        tr = r.get("reference_torque_ratio")
        if tr is not None and math.isfinite(tr) and tr > 1.0:
            reasons.append(f"the reference needs {tr:.2g}× the torque limit")
        if res.get("saturated_fraction") and res["saturated_fraction"] > 0:
            reasons.append(f"torque saturated in {100 * res['saturated_fraction']:.3g} % of the joint samples")
        d = r["design_model_compensation"] if "comp" in label else r["design"]
        if not d.get("margin_ok", True):
            reasons.append("the scenario's α/α0 range leaves the sampled margin")
        if not reasons:
            reasons.append(f"max abs(e) {fmt(err, '.2e')} rad above {target:g} without saturation "
                           "or infeasible torque")
            key = "omega_o_needed_model_compensation" if "comp" in label else "omega_o_needed"
            if label.startswith("nominal") and r.get(key) is None:
                reasons.append("no ω_o up to 4× the design's meets it")
        out.append(f"{label}: " + "; ".join(reasons))
    return out


def fmt(x, spec=".3g"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def arm_cell(res: dict | None) -> str:
    """'status, max abs(e)' of an arm run ('—' when the row has none)."""
    if not res:
        return "—"
    status = "ok" if res["status"] == "ok" else res["status"].split(":")[0]
    return f"{status}, {fmt(res['max_abs_error_last_s'], '.2e')}"


def needed(x, omega_c) -> str:
    """An ω_o-needed cell: '≤ x' when the bisection stopped at its floor (see :func:`omega_o_needed`)."""
    if x is None or omega_c is None:
        return fmt(x)
    return ("≤ " if x == max(1.5 * omega_c, 1.0) else "") + fmt(x, ".4g")


def markdown(rows: list[dict], data: dict | None = None) -> str:
    """The table (and, given the whole result, the command, machine and versions above it)."""
    pre = ""
    if data is not None:
        m, v = data.get("machine", {}), data.get("versions", {})
        pre = (f"Command: `{data.get('command')}`; machine: {m.get('cpu_model', m.get('machine', '?'))}, "
               f"{m.get('cpu_count', '?')} cores, load average {m.get('load_average', '?')} (shared); "
               f"versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ". "
               f"Targets: nominal ≤ {NOMINAL_TARGET:g} rad, arm ≤ {ARM_TARGET:g} rad (max abs(e) over the last second). "
               "Arm status 'ok' only says the run did not diverge; compare the error with the target. "
               "ω_o needed: the smallest ω_o whose nominal run meets its target (bisection on log ω_o, the other "
               "gains from the design); '≤ x' where the bisection's floor x = 1.5 ω_c already meets it, '—' where "
               "4× the design's ω_o does not. Model comp.: the compensated design (rule R1m instead of R1) at its "
               "own dt.\n\n")
    head = ("| robot | n | elastic modes [rad/s] | ω_o | ω_c | λ | dt [s] | margin (sampled) | r range | "
            "ref. torque / limit | nominal 3 s: max abs(e) last 1 s [rad] | arm 10 s: status, max abs(e) last 1 s [rad] | "
            "ω_o needed | ω_o, model comp. (design, dt) | nominal 3 s, model comp.: max abs(e) last 1 s [rad] | "
            "arm 10 s, model comp.: status, max abs(e) last 1 s [rad] | "
            "ω_o needed, model comp. | load avg (start, end) | missed targets: why |\n" + "|---" * 19 + "|")
    lines = [head]
    for r in rows:
        d = r["design"]
        dc = r.get("design_model_compensation") or {}
        nc = r.get("nominal_model_compensation") or {}
        arm = r["arm"]
        status = arm_cell(arm)
        la = [r.get("load_average_start"), r.get("load_average_end")]
        load = ", ".join(fmt(v[0], ".1f") if v else "—" for v in la)
        lines.append(
            f"| {r['robot']} | {r['n']} | {fmt(d['elastic_modes_rad_s'][0])}–{fmt(d['elastic_modes_rad_s'][1])} | "
            f"{fmt(d['omega_o'], '.4g')} | {fmt(d['omega_c'], '.3g')} | {fmt(d['lam'], '.3g')} | {r['dt_used']:g} | "
            f"({fmt(d['margin'][0])}, {fmt(d['margin'][1])}) | [{fmt(d['r_range'][0])}, {fmt(d['r_range'][1])}] | "
            f"{fmt(r.get('reference_torque_ratio'), '.2g')} | "
            f"{fmt(r['nominal']['max_abs_error_last_s'], '.2e')} ({r['nominal']['status'].split(':')[0]}) | "
            f"{status} | {needed(r['omega_o_needed'], d['omega_c'])} | "
            f"{fmt(dc.get('omega_o'), '.4g')}, {fmt(r.get('dt_used_model_compensation'), 'g')} | "
            f"{fmt(nc.get('max_abs_error_last_s'), '.2e')} ({(nc.get('status') or '—').split(':')[0]}) | "
            f"{arm_cell(r.get('arm_model_compensation'))} | "
            f"{needed(r.get('omega_o_needed_model_compensation'), dc.get('omega_c'))} | {load} | "
            f"{'; '.join(r.get('why', [])) or '—'} |")
    return pre + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", default=None, help="comma list of row names (default: all, cheap first)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/design_table"))
    p.add_argument("--backfill-torque", action="store_true",
                   help="only add reference_torque_ratio to the rows already in <out>.json and re-render")
    p.add_argument("--add-arm-compensation", action="store_true",
                   help="only add the arm run of the compensated design to the rows of <out>.json (or --only)")
    p.add_argument("--merge", nargs="+", type=Path, default=None, metavar="JSON",
                   help="only combine the rows of these result files (parallel runs with --out each) into <out>")
    args = p.parse_args(argv)
    if args.backfill_torque:
        return backfill(args.out)
    if args.merge:
        return merge(args.merge, args.out)
    if args.add_arm_compensation:
        return add_arm_compensation(args.out, args.only.split(",") if args.only else None)
    names = args.only.split(",") if args.only else list(ROWS)
    js = args.out.with_suffix(".json")
    old = json.loads(js.read_text())["rows"] if js.exists() else []
    rows = {r["robot"]: r for r in old}
    t_start = time.perf_counter()
    for name in names:
        t0 = time.perf_counter()
        rows[name] = row(name)
        rows[name]["row_wall_s"] = time.perf_counter() - t0
        r = rows[name]
        print(f"{name}: nominal {r['nominal']['status'][:40]} {fmt(r['nominal']['max_abs_error_last_s'])}, "
              f"arm {r['arm']['status'][:40]} {fmt(r['arm']['max_abs_error_last_s'])}, "
              f"ω_o needed {fmt(r['omega_o_needed'])}, model comp. {fmt(r['omega_o_needed_model_compensation'])} "
              f"({r['row_wall_s']:.0f} s)", file=sys.stderr, flush=True)
        ordered = [rows[k] for k in ROWS if k in rows] + [v for k, v in rows.items() if k not in ROWS]
        data = {"command": " ".join(["python"] + sys.argv), "machine": bench.machine_info(),
                "versions": versions(), "targets": {"nominal": NOMINAL_TARGET, "arm": ARM_TARGET},
                "wall_time_s": time.perf_counter() - t_start, "rows": ordered}
        js.parent.mkdir(parents=True, exist_ok=True)
        js.write_text(json.dumps(data, indent=1, default=lambda o: None, allow_nan=False)
                      if False else json.dumps(_clean(data), indent=1))
        args.out.with_suffix(".md").write_text(markdown(ordered, data))
    return 0


def merge(parts: list[Path], out: Path) -> int:
    """Rows of several result files (the later file wins per robot) into ``<out>.json/.md``."""
    rows, commands, walls = {}, [], []
    for part in parts:
        data = json.loads(part.read_text())
        rows.update({r["robot"]: dict(r, why=why(r)) for r in data["rows"]})
        commands.append(data["command"])
        walls.append(data["wall_time_s"])
    ordered = [rows[k] for k in ROWS if k in rows] + [v for k, v in rows.items() if k not in ROWS]
    data = {"command": " & ".join(dict.fromkeys(commands)) + " (in parallel), then " + " ".join(["python"] + sys.argv),
            "machine": bench.machine_info(), "versions": versions(),
            "targets": {"nominal": NOMINAL_TARGET, "arm": ARM_TARGET}, "wall_time_s": max(walls), "rows": ordered}
    js = out.with_suffix(".json")
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps(_clean(data), indent=1))
    out.with_suffix(".md").write_text(markdown(ordered, data))
    return 0


def add_arm_compensation(out: Path, names: list[str] | None) -> int:
    """The arm scenario under the compensated design (its own dt) for rows that lack it."""
    js = out.with_suffix(".json")
    data = json.loads(js.read_text())
    for r in data["rows"]:
        if (names and r["robot"] not in names) or r.get("arm_model_compensation"):
            continue
        robot = make_robot(r["robot"])
        dc, dtc = designed(robot, "model")
        r["arm_model_compensation"] = run(robot, dc.controller(), scenarios.arm_scenario(robot, dt=dtc))
        r["load_average_arm_model_compensation"] = os.getloadavg()
        r["why"] = why(r)
        print(f"{r['robot']}: arm, model comp. {arm_cell(r['arm_model_compensation'])}", file=sys.stderr, flush=True)
        data["command_arm_model_compensation"] = " ".join(["python"] + sys.argv)
        js.write_text(json.dumps(_clean(data), indent=1))
        out.with_suffix(".md").write_text(markdown(data["rows"], data))
    return 0


def backfill(out: Path) -> int:
    js = out.with_suffix(".json")
    data = json.loads(js.read_text())
    for r in data["rows"]:
        if r.get("reference_torque_ratio") is None:
            r["reference_torque_ratio"] = torque_ratio(make_robot(r["robot"]), r["dt_used"])
    js.write_text(json.dumps(_clean(data), indent=1))
    out.with_suffix(".md").write_text(markdown(data["rows"], data))
    return 0


def _clean(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


if __name__ == "__main__":
    sys.exit(main())
