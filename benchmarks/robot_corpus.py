"""Every robot ``flexjoint info --list`` offers, loaded as a new user would, and run from the defaults.

For each name of :func:`flexjoint.loading.available_robots` (and each URDF path given on the
command line), with one spring rule for all (:data:`flexjoint.bench.ARM_SPRING`: K = 1000 N·m/rad,
J = 0.5 kg·m², B = 1 N·m·s/rad on every joint; nothing else given, nothing tuned per row):

- *load*: ``flexjoint.load(name, **ARM_SPRING)`` with the loader's defaults (mimic joints locked,
  CAD inertias used as given with a warning): the reason when it refuses (the loader's message,
  and its class), n, the joints it locked and the warnings it gave (:class:`ModelWarning` lines);
- *design*: the case ``flexjoint simulate --robot NAME`` runs (:class:`flexjoint.experiments.Case`
  with only the spring data: the design's gains on the arm scenario, at the design's own dt,
  :func:`flexjoint.design.design_with_dt`; the paper's built-in arms, whose command-line default
  is the paper's run, get the same design and arm scenario here, ``--gains auto --scenario arm``): the
  elastic modes, ω_o, ω_c, dt, the reference torque
  against the URDF's effort limits and the sampled margin against the scenario's α/α0 range;
- *nominal 3 s*: the arm scenario's reference without disturbances and with exact parameters
  (``arm_scenario(variation=0, d1_fraction=0, d2_fraction=0)``, as ``benchmarks/design_table.py``),
  the design's controller and dt, 3 s: end status (:func:`flexjoint.metrics.end_status`) and max
  |e| over the last second (target ≤ 1e-4 rad);
- *arm 10 s*: that case itself (:func:`flexjoint.experiments.run_case`, ξ not computed): status and
  max |e| over the last second (target ≤ 1e-2 rad);
- *why*: for a row that misses a target or was not run, the reasons computed from it (refusal,
  run status, reference torque against the limits, saturated samples, the sampled margin, a run
  the budget does not cover: its periods × joints against :data:`WORK_BUDGET`);
- the wall time of the row.

Each name has a class (:data:`CLASSES`: arm, hand, legged, humanoid, mobile manipulator,
aerial, demo); the floors are counted over the fixed-base arms.

Usage: ``python benchmarks/robot_corpus.py [URDF ...] [--only NAME,...] [--part I/K]
[--out benchmarks/results/robot_corpus]``; writes ``<out>.json`` and ``<out>.md`` after every row
(rows already in ``<out>.json`` are kept unless named again). Parts in parallel: each with its own
``--out``, then ``--merge A.json B.json ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from flexjoint import _io, bench, metrics, scenarios, simulate
from flexjoint.errors import ModelWarning
from flexjoint.experiments import Case, build, run_case
from flexjoint.loading import _erd_urdf_path, _looks_like_path, available_robots, load

NOMINAL_TARGET = 1e-4
ARM_TARGET = 1e-2
NOMINAL_DURATION = 3.0
#: Largest periods × joints of one run the corpus simulates (≈ 2 min of loop on one shared core
#: at the ≈ 7 µs per joint-period measured on alex_nub_hands, load 8); beyond it the row says so.
WORK_BUDGET = 2e7
#: What each name is; the floors count the fixed-base arms ("arm").
CLASSES: dict[str, str] = {
    **{k: "arm" for k in (
        "two-link", "paper-printed", "two-link-closed-form", "ur3", "ur3_gripper", "ur3_limited", "ur5",
        "ur5_gripper", "ur5_limited", "ur10", "ur10_limited", "panda", "panda_collision", "kinova", "xarm7",
        "z1", "so100", "so101", "bravo7_gripper", "bravo7_no_ee", "talos_arm", "baxter", "finger_edu",
        "asr_twodof")},
    **{k: "hand" for k in ("allegro_left_hand", "allegro_right_hand")},
    **{k: "legged" for k in ("a1", "anymal", "anymal_c", "b1", "bolt", "go1", "go2", "hyq", "laikago",
                             "quadruped", "solo8", "solo12", "alexander", "talos_legs")},
    **{k: "humanoid" for k in ("alex_nub_hands", "alex_psyonic_hands", "alex_sake_hands", "g1", "g1_with_hands",
                               "human", "icub", "icub_reduced", "romeo", "simple_humanoid",
                               "simple_humanoid_classical", "talos", "talos_box", "talos_full", "talos_full_box",
                               "centauro")},
    **{k: "mobile manipulator" for k in ("anymal_kinova", "b1_z1", "bluevolta_bravo7_gripper",
                                         "bluevolta_bravo7_no_ee", "falcon_bravo7_gripper", "falcon_bravo7_no_ee",
                                         "pr2", "tiago", "tiago_dual", "tiago_no_hand", "tiago_pro")},
    **{k: "aerial" for k in ("hector", "iris", "borinot", "hextilt")},
    **{k: "demo" for k in ("double_pendulum", "double_pendulum_continuous", "double_pendulum_simple")},
}
#: Fragments of a refusal message → its class (the first that matches).
REFUSALS = (("no movable", "no movable joints"), ("singular", "singular M"), ("mimic", "mimic joints"),
            ("triangle", "CAD inertia"), ("continuous", "continuous joints"), ("nq", "multi-dof joints"))


def urdf_of(name: str) -> Path | None:
    """The URDF file behind a name (None for the closed-form built-ins)."""
    if _looks_like_path(name):
        return Path(name)
    if name in ("two-link", "two-link-closed-form"):
        from flexjoint.loading import TWO_LINK_URDF

        return TWO_LINK_URDF
    if name == "paper-printed":
        return None
    return _erd_urdf_path(name)


def movable_joints(name: str) -> int | None:
    """Movable 1-dof joints of the URDF (revolute, continuous, prismatic: Pinocchio's nv = 1)
    that remain after the loader's own locking of mimic joints and the joints they mimic
    (:func:`flexjoint.joints.mimic_lock_positions`); 2 for the closed-form built-in."""
    import pinocchio as pin

    from flexjoint.joints import mimic_lock_positions
    from flexjoint.urdf import mimic_relations, parse_urdf

    path = urdf_of(name)
    if path is None:
        return 2
    model = pin.buildModelFromUrdf(str(path))
    locked = mimic_lock_positions(mimic_relations(path, parse_urdf(path)), (), {}, str(path))
    return sum(1 for j, nm in zip(model.joints[1:], model.names[1:]) if j.nv == 1 and nm not in locked)


def refusal_class(message: str) -> str:
    low = message.lower()
    return next((cls for frag, cls in REFUSALS if frag in low), "other")


def loaded(name: str) -> tuple[Any, dict]:
    """The robot (or None) and the load part of the row."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        try:
            robot = load(name, **bench.ARM_SPRING)
        except Exception as exc:  # a refusal is a row, with its reason
            msg = f"{type(exc).__name__}: {exc}"
            return None, {"loads": False, "refusal": msg, "refusal_class": refusal_class(msg)}
    notes = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
    links = robot.links
    return robot, {"loads": True, "n": int(robot.n), "kinds": sorted(set(robot.joint_kinds)),
                   "continuous": int(sum(k == "continuous" for k in robot.joint_kinds)),
                   "locked": dict(getattr(links, "auto_locked", {}) or {}), "warnings": notes}


def _run(robot, controller, scenario, dt: float) -> dict:
    """One closed-loop run: end status, max |e| over the last second, saturated share, wall time."""
    t0 = time.perf_counter()
    res = simulate.simulate(robot, controller, scenario, dt=dt, compute_xi=False, progress=False, log_every=10)
    return _summary(res, scenario.torque_limits, time.perf_counter() - t0)


def _summary(res, limits, wall: float) -> dict:
    status = metrics.end_status(res)
    err = float(np.max(metrics.max_abs_error(res))) if res.t.size else math.nan
    sat = float(np.mean(metrics.saturated_fraction(res))) if res.t.size else math.nan
    return {"status": status, "max_abs_error_last_s": err if res.ok or status.startswith("not tracking") else math.nan,
            "saturated_fraction": sat, "wall_s": wall}


def _over_budget(duration: float, dt: float, n: int) -> str | None:
    work = duration / dt * n
    if work <= WORK_BUDGET:
        return None
    return (f"not run: {duration:g} s at dt = {dt:g} s is {duration / dt:.3g} periods of an n = {n} loop "
            f"({work:.3g} joint-periods, over the corpus budget of {WORK_BUDGET:.0e})")


def runs(name: str, robot) -> dict:
    """The design and the two runs of a loaded robot."""
    case = Case(robot=name, gains="design", scenario="arm", compute_xi=False, **bench.ARM_SPRING)
    with warnings.catch_warnings():  # the loader's notes are in the row already
        warnings.simplefilter("ignore", ModelWarning)
        setup = build(case)
    d, dt = setup.design, setup.dt
    out: dict[str, Any] = {"design": d.to_dict(), "dt": dt, "dt_from_design": setup.dt_from_design,
                           "reference_torque_ratio": d.torque_ratio}
    nominal = scenarios.arm_scenario(robot, variation=0.0, d1_fraction=0.0, d2_fraction=0.0,
                                     duration=NOMINAL_DURATION, dt=dt)
    skip = _over_budget(NOMINAL_DURATION, dt, robot.n)
    out["nominal"] = {"status": skip} if skip else _run(robot, setup.controller, nominal, dt)
    skip = _over_budget(case.duration, dt, robot.n)
    if skip:
        out["arm"] = {"status": skip}
    else:
        t0 = time.perf_counter()
        row, res = run_case(case, keep=True, setup=setup, errors="raise")
        out["arm"] = _summary(res, setup.scenario.torque_limits, time.perf_counter() - t0)
        out["arm"]["status"] = row["status"]
    return out


def tracks(r: dict) -> bool:
    def ok(part, target):
        e = (r.get(part) or {}).get("max_abs_error_last_s")
        return (r.get(part) or {}).get("status") == "ok" and e is not None and math.isfinite(e) and e <= target

    return ok("nominal", NOMINAL_TARGET) and ok("arm", ARM_TARGET)


def why(r: dict) -> list[str]:
    """Computed reasons for a refused row or a missed target (empty when both are met)."""
    if not r.get("loads"):
        return [f"refused ({r['refusal_class']}): {r['refusal']}"]
    if "error" in r:
        return [f"error: {r['error']}"]
    out = []
    d = r["design"]
    for label, target in (("nominal", NOMINAL_TARGET), ("arm", ARM_TARGET)):
        res = r[label]
        err = res.get("max_abs_error_last_s")
        if res["status"] == "ok" and err is not None and math.isfinite(err) and err <= target:
            continue
        reasons = [res["status"].split(";")[0]] if res["status"] != "ok" else []
        if not res["status"].startswith("not run"):
            tr = r.get("reference_torque_ratio")
            if tr is not None and math.isfinite(tr) and tr > 1.0:
                reasons.append(f"the reference needs {tr:.2g}× the torque limit")
            if res.get("saturated_fraction"):
                reasons.append(f"torque saturated in {100 * res['saturated_fraction']:.3g} % of the joint samples")
            if not d.get("margin_ok", True):
                reasons.append(f"the scenario's α/α0 range [{fmt(d['r_range'][0])}, {fmt(d['r_range'][1])}] leaves "
                               f"the sampled margin ({fmt(d['margin'][0])}, {fmt(d['margin'][1])})")
            if res["status"] == "ok":
                reasons.append(f"max |e| {fmt(err, '.2e')} rad above {target:g} rad")
        out.append(f"{label}: " + "; ".join(reasons))
    return out


def row(name: str) -> dict:
    t0 = time.perf_counter()
    robot, out = loaded(name)
    out = {"robot": name, "class": CLASSES.get(name, "arm" if _looks_like_path(name) else "other"),
           "movable_1dof_joints": movable_joints(name), **out, "load_average_start": os.getloadavg()[0]}
    if robot is not None:
        try:
            out.update(runs(name, robot))
        except Exception as exc:  # a row that fails is a row with its error
            out["error"] = f"{type(exc).__name__}: {exc}"
    out["tracks"] = bool(robot is not None and "error" not in out and tracks(out))
    out["why"] = why(out)
    out["wall_s"] = time.perf_counter() - t0
    return out


def fmt(x, spec=".3g"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def summary(rows: list[dict]) -> dict:
    """The floors: loads with ≥ 2 movable joints, the fixed-base arms' tracking share, refusals by class."""
    eligible = [r for r in rows if (r.get("movable_1dof_joints") or 0) >= 2]
    arms = [r for r in rows if r["class"] == "arm"]
    refusals: dict[str, int] = {}
    for r in rows:
        if not r.get("loads"):
            refusals[r["refusal_class"]] = refusals.get(r["refusal_class"], 0) + 1
    return {"names": len(rows), "loaded": sum(bool(r.get("loads")) for r in rows),
            "eligible": len(eligible), "eligible_loaded": sum(bool(r.get("loads")) for r in eligible),
            "eligible_refused": [r["robot"] for r in eligible if not r.get("loads")],
            "refusals_by_class": refusals, "arms": len(arms), "arms_tracking": sum(r["tracks"] for r in arms),
            "arms_not_tracking": [r["robot"] for r in arms if not r["tracks"]],
            "tracking_all": sum(r["tracks"] for r in rows)}


def _cell(res: dict | None) -> str:
    if not res:
        return "—"
    st = res["status"]
    word = "ok" if st == "ok" else st.split(":")[0].split(" at ")[0]
    return f"{fmt(res.get('max_abs_error_last_s'), '.2e')} ({word})"


def markdown(rows: list[dict], data: dict) -> str:
    m, s = data.get("machine", {}), data["summary"]
    pre = (f"Command: `{data.get('command')}`; machine: {m.get('cpu_model', m.get('machine', '?'))}, "
           f"{m.get('cpu_count', '?')} cores (shared with other work); versions: "
           + ", ".join(f"{k} {v}" for k, v in data.get("versions", {}).items()) + ". "
           f"Spring rule for every row: K = {bench.ARM_SPRING['stiffness']:g} N·m/rad, J = "
           f"{bench.ARM_SPRING['motor_inertia']:g} kg·m², B = {bench.ARM_SPRING['motor_damping']:g} N·m·s/rad. "
           f"Targets (max |e| over the last second): nominal {NOMINAL_DURATION:g} s ≤ {NOMINAL_TARGET:g} rad, "
           f"arm scenario 10 s ≤ {ARM_TARGET:g} rad.\n\n"
           f"{s['loaded']} of {s['names']} names load; of the {s['eligible']} with ≥ 2 movable 1-dof joints "
           f"{s['eligible_loaded']} load; refusals by class: "
           + (", ".join(f"{k} {v}" for k, v in s["refusals_by_class"].items()) or "none") + ". "
           f"Fixed-base arms tracking both targets: {s['arms_tracking']} of {s['arms']}"
           + (f" (not: {', '.join(s['arms_not_tracking'])})" if s["arms_not_tracking"] else "") + ".\n\n")
    head = ("| robot | class | loads | n | locked / warned | elastic modes [rad/s] | ω_o [rad/s] | ω_c [rad/s] | "
            "dt [s] | ref. torque / limit | nominal 3 s: max abs(e) last 1 s [rad] | arm 10 s: max abs(e) last 1 s [rad] | "
            "tracks | wall [s] | why |\n" + "|---" * 15 + "|")
    lines = [head]
    for r in rows:
        lw = []
        if r.get("locked"):
            names = list(r["locked"])
            lw.append(f"locked {len(names)}: " + ", ".join(names[:3]) + (", …" if len(names) > 3 else ""))
        if r.get("warnings"):
            lw.append(f"{len(r['warnings'])} warning(s)")
        if r.get("continuous"):
            lw.append(f"{r['continuous']} continuous")
        d = r.get("design") or {}
        modes = d.get("elastic_modes_rad_s") or [None, None]
        lines.append(
            f"| {r['robot']} | {r['class']} | {'yes' if r.get('loads') else 'no'} | {r.get('n', '—')} | "
            f"{'; '.join(lw) or '—'} | {fmt(modes[0])}–{fmt(modes[1])} | {fmt(d.get('omega_o'), '.4g')} | "
            f"{fmt(d.get('omega_c'), '.3g')} | {fmt(r.get('dt'), 'g')} | {fmt(r.get('reference_torque_ratio'), '.2g')} | "
            f"{_cell(r.get('nominal'))} | {_cell(r.get('arm'))} | {'yes' if r['tracks'] else 'no'} | "
            f"{fmt(r.get('wall_s'), '.0f')} | {'; '.join(r['why']).replace('|', chr(92) + '|') or '—'} |")
    return pre + "\n".join(lines) + "\n"


def arms_markdown(rows: list[dict], data: dict) -> str:
    """The fixed-base arms only, in the README's compact form (``<out>_arms.md``)."""
    m, s = data.get("machine", {}), data["summary"]
    pre = (f"{s['arms_tracking']} of {s['arms']} fixed-base arms track both targets (nominal 3 s ≤ "
           f"{NOMINAL_TARGET:g} rad, arm scenario 10 s ≤ {ARM_TARGET:g} rad, max |e| over the last second); "
           f"{s['loaded']} of {s['names']} names load. Spring rule: K = {bench.ARM_SPRING['stiffness']:g} N·m/rad, "
           f"J = {bench.ARM_SPRING['motor_inertia']:g} kg·m², B = {bench.ARM_SPRING['motor_damping']:g} N·m·s/rad on "
           f"every joint. Command: `{data.get('command')}`; machine: {m.get('cpu_model', m.get('machine', '?'))}, "
           f"{m.get('cpu_count', '?')} cores.\n\n")
    lines = ["| arm | n | elastic modes [rad/s] | ω_o, ω_c [rad/s] | dt [s] | nominal 3 s [rad] | arm 10 s [rad] | tracks |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["class"] != "arm":
            continue
        d = r.get("design") or {}
        modes = d.get("elastic_modes_rad_s") or [None, None]
        lines.append(f"| {r['robot']} | {r.get('n', '—')} | {fmt(modes[0])}–{fmt(modes[1])} | "
                     f"{fmt(d.get('omega_o'), '.4g')}, {fmt(d.get('omega_c'), '.3g')} | {fmt(r.get('dt'), 'g')} | "
                     f"{_cell(r.get('nominal'))} | {_cell(r.get('arm'))} | {'yes' if r['tracks'] else 'no'} |")
    return pre + "\n".join(lines) + "\n"


def write(rows: dict[str, dict], order: list[str], out: Path, command: str, wall: float) -> None:
    ordered = [rows[k] for k in order if k in rows] + [v for k, v in rows.items() if k not in order]
    data = {"command": command, "machine": _io.machine(), "versions": _io.versions(),
            "spring": bench.ARM_SPRING, "targets": {"nominal": NOMINAL_TARGET, "arm": ARM_TARGET},
            "work_budget": WORK_BUDGET, "wall_time_s": wall, "summary": summary(ordered), "rows": ordered}
    out.parent.mkdir(parents=True, exist_ok=True)
    _io.atomic_write(out.with_suffix(".json"), json.dumps(_io.sanitize(data), indent=1))
    _io.atomic_write(out.with_suffix(".md"), markdown(ordered, data))
    _io.atomic_write(out.with_name(out.name + "_arms.md"), arms_markdown(ordered, data))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("urdfs", nargs="*", type=Path, help="URDF files to add to the corpus")
    p.add_argument("--only", default=None, help="comma list of names (default: all of available_robots())")
    p.add_argument("--part", default=None, metavar="I/K", help="only every K-th name from the I-th (1-based)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/robot_corpus"))
    p.add_argument("--resume", action="store_true", help="skip names whose row in <out>.json has no error")
    p.add_argument("--merge", nargs="+", type=Path, default=None, metavar="JSON",
                   help="only combine the rows of these result files into <out>")
    args = p.parse_args(argv)
    for u in args.urdfs:
        if not u.is_file():
            p.error(f"URDF {u}: not a file")
    order = available_robots() + [str(u) for u in args.urdfs]
    command = " ".join(["python"] + (sys.argv if argv is None else ["benchmarks/robot_corpus.py", *argv]))
    if args.merge:
        rows, walls, commands = {}, [], []
        for part in args.merge:
            data = json.loads(part.read_text())
            rows.update({r["robot"]: r for r in data["rows"]})
            walls.append(data["wall_time_s"])
            commands.append(data["command"])
        write(rows, order, args.out, " & ".join(dict.fromkeys(commands)) + " (in parallel), then " + command,
              max(walls))
        return 0
    names = args.only.split(",") if args.only else list(order)
    if args.part:
        i, k = (int(x) for x in args.part.split("/"))
        names = names[i - 1::k]
    js = args.out.with_suffix(".json")
    rows = {r["robot"]: r for r in json.loads(js.read_text())["rows"]} if js.exists() else {}
    t_start = time.perf_counter()
    for name in names:
        if args.resume and name in rows and "error" not in rows[name]:
            continue
        rows[name] = r = row(name)
        print(f"{name}: {'loads' if r.get('loads') else 'refused'}, nominal {_cell(r.get('nominal'))}, "
              f"arm {_cell(r.get('arm'))}, {r['wall_s']:.0f} s", file=sys.stderr, flush=True)
        write(rows, order, args.out, command, time.perf_counter() - t_start)
    return 0


if __name__ == "__main__":
    sys.exit(main())
