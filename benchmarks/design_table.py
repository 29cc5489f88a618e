"""Does the design track on every arm? A table over the benchmark's robots under design defaults.

For each robot: :func:`flexjoint.design.design` with its defaults (CSMC, GPIO m = 5, the arm
scenario), then

- *nominal*: the arm scenario's reference with no disturbance and exact parameters
  (``arm_scenario(variation=0, d1_fraction=0, d2_fraction=0)``, URDF torque limits), 3 s: the
  largest |e| over the last second (target ≤ 1e-4 rad);
- *arm*: :func:`flexjoint.scenarios.arm_scenario` (±10 % K, J, masses, d1/d2 sized to gravity),
  10 s: status and the largest |e| over the last second (target ≤ 1e-2 rad);
- *ω_o needed*: the smallest ω_o (bisection on log ω_o, 7 steps, the other gains from the design)
  for which the nominal run meets its target; without and with ``compensation="model"`` (the
  latter only where the controllers accept it).

Robots: the physical two-link (its URDF data), the example-robot-data arms with the scaling
benchmark's uniform spring data (``bench.ARM_SPRING``: K = 1000 N·m/rad, J = 0.5 kg·m²,
B = 1 N·m·s/rad on every joint, panda's fingers locked) and the generated spatial/planar chains
with ``bench.chain_recipe`` (J_i = M_ii(0), K_i ∝ M_ii(0) for a fastest mode of 15 rad/s). The
same rule for every row; nothing is tuned per row. Where ``dt = 1e-4`` cannot carry the ω_o the
modes need, the runs use the design's ``dt_suggested``.

Usage: ``python benchmarks/design_table.py [--only NAME,...] [--out benchmarks/results/design_table]``;
writes ``<out>.json`` after every row and ``<out>.md`` at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from flexjoint import bench, scenarios, simulate
from flexjoint._io import versions
from flexjoint.design import design
from flexjoint.loading import load

ROWS = (["two-link"] + [f"{k}_chain_{n}" for n in (2, 4, 8) for k in ("spatial", "planar")]
        + ["ur5", "panda", "z1", "xarm7", "ur10", "so100"]
        + [f"{k}_chain_{n}" for n in (16, 32) for k in ("spatial", "planar")])
NOMINAL_TARGET = 1e-4
ARM_TARGET = 1e-2


def make_robot(name: str):
    """The row's robot (see the module docstring for the spring data)."""
    if "_chain_" in name:
        kind, _, n = name.split("_")
        return bench.chain_target(int(n), kind).make(None)
    if name == "two-link":
        return load("two-link")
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


def omega_o_needed(robot, d, dt, compensation=None, steps=7) -> float | None:
    """Smallest ω_o meeting the nominal target, ω_c and λ from the design (None: not within 4× the design's)."""
    from flexjoint import controllers as ctl

    def ok(wo):
        extra = {} if compensation is None else {"compensation": compensation}
        c = ctl.CSMC.from_bandwidth(robot.n, omega_c=d.omega_c, omega_o=wo, m=d.order, lam=d.lam, **extra)
        r = run(robot, c, nominal(robot, dt))
        return r["status"] == "ok" and r["max_abs_error_last_s"] <= NOMINAL_TARGET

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


def torque_ratio(robot, dt) -> float:
    """The torque the arm scenario's reference needs (exact flatness map) over the URDF limit, max over joints."""
    from flexjoint.design import _reference_torque_ratio

    sc = scenarios.arm_scenario(robot, dt=dt)
    return _reference_torque_ratio(robot, sc, np.linspace(0.0, sc.duration, 201))


def row(name: str) -> dict:
    robot = make_robot(name)
    d = design(robot)
    dt = d.dt if d.dt_ok else d.dt_suggested
    if dt != d.dt:
        d = design(robot, dt=dt)
    out = {"robot": name, "n": robot.n, "design": d.to_dict(), "dt_used": dt,
           "nominal": run(robot, d.controller(), nominal(robot, dt)),
           "arm": run(robot, d.controller(), scenarios.arm_scenario(robot, dt=dt))}
    out["reference_torque_ratio"] = torque_ratio(robot, dt)
    out["omega_o_needed"] = omega_o_needed(robot, d, dt)
    try:
        out["omega_o_needed_model_compensation"] = omega_o_needed(robot, d, dt, compensation="model")
    except TypeError as exc:  # the laws do not take compensation= yet
        out["omega_o_needed_model_compensation"] = None
        out["model_compensation_note"] = f"not available: {exc}"
    return out


def fmt(x, spec=".3g"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def markdown(rows: list[dict], data: dict | None = None) -> str:
    """The table (and, given the whole result, the command, machine and versions above it)."""
    pre = ""
    if data is not None:
        m, v = data.get("machine", {}), data.get("versions", {})
        pre = (f"Command: `{data.get('command')}`; machine: {m.get('cpu_model', m.get('machine', '?'))}, "
               f"{m.get('cpu_count', '?')} cores, load average {m.get('load_average', '?')} (shared); "
               f"versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ". "
               f"Targets: nominal ≤ {NOMINAL_TARGET:g} rad, arm ≤ {ARM_TARGET:g} rad (max abs(e) over the last second). "
               "Arm status 'ok' only says the run did not diverge; compare the error with the target.\n\n")
    head = ("| robot | n | elastic modes [rad/s] | ω_o | ω_c | λ | dt [s] | margin (sampled) | r range | "
            "ref. torque / limit | nominal 3 s: max abs(e) last 1 s [rad] | arm 10 s: status, max abs(e) last 1 s [rad] | "
            "ω_o needed | ω_o needed, model comp. |\n" + "|---" * 14 + "|")
    lines = [head]
    for r in rows:
        d = r["design"]
        arm = r["arm"]
        status = "ok" if arm["status"] == "ok" else arm["status"].split(":")[0]
        lines.append(
            f"| {r['robot']} | {r['n']} | {fmt(d['elastic_modes_rad_s'][0])}–{fmt(d['elastic_modes_rad_s'][1])} | "
            f"{fmt(d['omega_o'], '.4g')} | {fmt(d['omega_c'], '.3g')} | {fmt(d['lam'], '.3g')} | {r['dt_used']:g} | "
            f"({fmt(d['margin'][0])}, {fmt(d['margin'][1])}) | [{fmt(d['r_range'][0])}, {fmt(d['r_range'][1])}] | "
            f"{fmt(r.get('reference_torque_ratio'), '.2g')} | "
            f"{fmt(r['nominal']['max_abs_error_last_s'], '.2e')} ({r['nominal']['status'].split(':')[0]}) | "
            f"{status}, {fmt(arm['max_abs_error_last_s'], '.2e')} | {fmt(r['omega_o_needed'], '.4g')} | "
            f"{fmt(r.get('omega_o_needed_model_compensation'), '.4g')} |")
    return pre + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", default=None, help="comma list of row names (default: all, cheap first)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/design_table"))
    p.add_argument("--backfill-torque", action="store_true",
                   help="only add reference_torque_ratio to the rows already in <out>.json and re-render")
    args = p.parse_args(argv)
    if args.backfill_torque:
        return backfill(args.out)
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
              f"ω_o needed {fmt(r['omega_o_needed'])} ({r['row_wall_s']:.0f} s)", file=sys.stderr, flush=True)
        ordered = [rows[k] for k in ROWS if k in rows] + [v for k, v in rows.items() if k not in ROWS]
        data = {"command": " ".join(["python"] + sys.argv), "machine": bench.machine_info(),
                "versions": versions(), "targets": {"nominal": NOMINAL_TARGET, "arm": ARM_TARGET},
                "wall_time_s": time.perf_counter() - t_start, "rows": ordered}
        js.parent.mkdir(parents=True, exist_ok=True)
        js.write_text(json.dumps(data, indent=1, default=lambda o: None, allow_nan=False)
                      if False else json.dumps(_clean(data), indent=1))
        args.out.with_suffix(".md").write_text(markdown(ordered, data))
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
