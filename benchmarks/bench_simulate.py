"""Speed of the compiled closed loop (``flexjoint.simulate``) as ratios to Pinocchio's own C++ ABA.

Run::

    PYTHONPATH=src /work/venv/bin/python benchmarks/bench_simulate.py [--quick]
        [--paper-duration 50] [--many-duration 10] [--chains 8 16 32 64]
        [--out benchmarks/results/simulate.json]

Every target is a ratio against a reference measured in the same run, so a shared or slow
machine moves both sides together (absolute times are reported too, with the machine and its load):

- ``aba_ref_us``: Pinocchio's C++ ABA per state, ``pin.abaInParallel`` with 1 thread on a batch of
  4096 random states (best of 5).
- ``plant_rk4_us``: one RK4 plant period of the loop (four link-side ABAs with the spring–motor
  layer, true parameters from the signal grid): the loop's plant phase alone
  (``simulate.loop._run_periods`` with ``PH_PLANT`` over a chunk, the held torque zero); target
  ≤ 4.5 × ABA.
- ``control_period_us``: the whole control period (``simulate.loop._run_periods`` with
  ``PH_ALL``, the body ``_run_chunk`` runs, ``loop.body_for``: measurement,
  tracking check, CRBA + in-place Cholesky of M0, CSMC with GPIO m = 5, α0 τ by one Cholesky
  solve, GPIO sample, RK4 plant period, state check, logging every period) over a chunk of
  periods on a sampled nominal scenario; target ≤ 7 × ABA, on the two-link (physical, URDF), ur5,
  panda (fingers locked) and generated spatial chains (``chains.load_chain``); the step exponent
  (least-squares log-log slope of the control period over the chains n = 16…64, ``STEP_FIT``)
  ≤ 1.05, and the slope over every chain run beside it (``step_exponent_fit``). The split reports the time of
  each piece, the loop's own phases run alone over a chunk (``PIECES``: ``begin_us`` measurement,
  tracking check, CRBA + Cholesky of M0; ``law_us`` CSMC command through α0⁻¹, saturation,
  variation, the α0 τ solve, logging and the CSMC update; ``observer_us``; ``plant_rk4_us``) and
  ``overhead_us`` = the period minus their sum (the period's end: counter and state check, and
  what the phases cost together beyond their sum).
  ``control_period_cpu_us``, ``plant_rk4_cpu_us`` (and their ``*_cpu_over_aba`` ratios,
  ``overhead_cpu_us``) are the same in CPU time of the thread: on a shared machine the wall
  time also counts the time the thread waited for a core; ``paper.*.cpu_s`` likewise.
- ``paper``: the paper's 50 s scenario (``scenarios.paper_scenario``, CSMC with the paper's gains,
  from rest, ``log_every = 10``), two-link physical (URDF) and the printed plant: wall time of
  ``simulate`` (target ≤ 1.5 s on a quiet machine) and the speed-up over a plain NumPy +
  ``pin.aba`` loop doing the same per-step work, timed over ``--python-seconds`` and
  extrapolated (target ≥ 40×; physical two-link only, the printed plant has no URDF).
- ``whole_loop_reference``: ``simulate`` on the printed plant (the paper's scenario, 10 s, from
  rest) against the paper's loop written inline in one compiled function
  (``benchmarks/reference_loop.py``, its :func:`measure`): ``ratio = simulate_s / reference_s``,
  target ≤ 2.5.
- ``ensemble``: ``simulate_many`` of 16 paper runs (physical two-link, CSMC, ``--many-duration``
  s each) against the same 16 runs one after another with ``simulate``; target throughput ratio
  ≥ 1.7 on 2 cores.

Spring data for the example-robot-data arms (they carry none): K = 1000 N·m/rad, J = 1 kg·m²,
B = 1 N·m·s/rad; the timing scenario holds a zero reference (no motion, from rest) with CSMC
ω_o = 1000, ω_c = 15 rad/s, m = 5 so that no arm diverges within the timed chunk (the paper's
ω_o = 40 does on ur5); the cost of a period does not depend on the gains. ``status_code`` 0 and
``periods_timed`` record that the chunk ran through.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import flexjoint
from flexjoint import bench, chains, scenarios
from flexjoint import controllers as ctl
from flexjoint import simulate as sim
from flexjoint._io import versions, write_json
from flexjoint.simulate import drivers, loop, prepare, structures

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the whole-loop reference, a script beside this one
import reference_loop  # noqa: E402
ARM_SPRING = {"stiffness": 1000.0, "motor_inertia": 1.0, "motor_damping": 1.0}
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
#: The chains' sizes the step exponent is fitted over (its target's range).
STEP_FIT = (16, 64)
TARGETS = {"plant_rk4_over_aba": 4.5, "control_period_over_aba": 7.0, "step_exponent": 1.05,
           "paper_50s_s": 1.5, "paper_speedup_over_plain": 40.0, "ensemble_throughput_ratio": 1.7,
           "simulate_over_whole_loop_reference": 2.5}


def aba_reference_us(robot, batch: int = 4096, repeats: int = 5) -> float:
    """Pinocchio's C++ ABA per state [µs]: ``pin.abaInParallel``, 1 thread, ``batch`` states."""
    import pinocchio as pin

    model = robot.links.model
    pool = pin.ModelPool(model, 1)
    rng = np.random.default_rng(0)
    q = np.asfortranarray(rng.uniform(-1.0, 1.0, (model.nq, batch)))
    v = np.asfortranarray(rng.normal(size=(model.nv, batch)))
    tau = np.asfortranarray(rng.normal(size=(model.nv, batch)))
    a = np.asfortranarray(np.zeros((model.nv, batch)))
    pin.abaInParallel(1, pool, q, v, tau, a)
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        pin.abaInParallel(1, pool, q, v, tau, a)
        best = min(best, time.perf_counter() - t)
    return best / batch * 1e6


def _timing_run(robot, periods: int):
    """A prepared loop (GPIO m = 5 + CSMC) on a still reference, and its sampled signal grid."""
    n = robot.n
    sc = scenarios.nominal_scenario(robot, amplitude=0.0, duration=periods * 1e-4, torque_limit=None)
    opts = prepare._options(1, 1, 0.0, 0.0, np.inf, None, "stop", periods, False, False)
    law = ctl.CSMC.from_bandwidth(n, omega_c=15.0, omega_o=1000.0)  # holds still on every arm here
    run = prepare._prepare(robot, law, sc, None, None, None, None, "rest", 0, opts)
    return run, drivers._grid(run, periods)


#: The pieces of a period, each the loop's own phases (:func:`flexjoint.simulate.loop._run_periods`)
#: run alone over a chunk: the begin (measure, tracking check, CRBA + Cholesky of M0), the law
#: (CSMC command through α0⁻¹, saturation, variation, α0 τ by one Cholesky solve, logging, CSMC
#: update), the GPIO sample and the plant's RK4 period.
PIECES = {"begin_us": loop.PH_BEGIN, "law_us": loop.PH_COMMAND | loop.PH_APPLY | loop.PH_UPDATE,
          "observer_us": loop.PH_OBSERVE, "plant_rk4_us": loop.PH_PLANT}


def _time_phases(robot, periods: int, phases: int, prime: bool) -> tuple[float, float, int, int]:
    """Best of 3 of ``phases`` over a fresh chunk of ``periods`` [s per period, wall and CPU of the
    thread], the periods done and the status; ``prime`` runs ``PH_BEGIN`` once first (y, M0's
    factor) for pieces that read them."""
    best = best_cpu = np.inf
    for _ in range(3):
        run, grid = _timing_run(robot, periods)
        args = (run.model, run.state, run.log, grid, run.ws)
        body = loop.body_for(run.model)  # the body simulate runs (the plain one here)
        if prime:
            body(*args, np.int64(0), np.int64(1), np.int64(loop.PH_BEGIN))
        t, c = time.perf_counter(), time.thread_time()
        code = body(*args, np.int64(0), np.int64(periods), np.int64(phases))
        wall, cpu = time.perf_counter() - t, time.thread_time() - c
        done = periods if phases != loop.PH_ALL else int(run.state.counters[structures.C_PERIOD])
        best = min(best, wall / max(done, 1))
        best_cpu = min(best_cpu, cpu / max(done, 1))
    return best, best_cpu, done, int(code)


def control_period(robot, periods: int = 5000) -> dict:
    """Whole control period and its split [µs] (module docstring)."""
    out = {}
    for name, phases in PIECES.items():
        wall, cpu, _, _ = _time_phases(robot, periods, phases, prime=phases != loop.PH_BEGIN)
        out[name] = wall * 1e6
        if name == "plant_rk4_us":
            out["plant_rk4_cpu_us"] = cpu * 1e6
    wall, cpu, done, code = _time_phases(robot, periods, loop.PH_ALL, prime=False)
    out["control_period_us"] = wall * 1e6
    # CPU time of the calling thread: what the period costs when the machine is shared
    out["control_period_cpu_us"] = cpu * 1e6
    out["periods_timed"] = done
    out["status_code"] = code
    parts = sum(out[name] for name in PIECES)
    out["kernels_us"] = parts
    out["overhead_us"] = out["control_period_us"] - parts
    cpu_parts = parts - out["plant_rk4_us"] + out["plant_rk4_cpu_us"]
    out["overhead_cpu_us"] = out["control_period_cpu_us"] - cpu_parts
    return out


def python_loop(robot, controller, scenario, seconds: float) -> dict:
    """Same per-step work as the compiled loop, in NumPy with ``pin.aba``/``pin.crba`` [s]."""
    import pinocchio as pin

    links = robot.links
    model, data = links.model, links.data
    n = robot.n
    dt = scenario.dt
    steps = int(round(seconds / dt))
    obs = controller.make_observer(n, dt)
    Ad, Bd = np.array(obs.Ad), np.array(obs.Bd)
    params = controller.params
    H = params[ctl.P_H0:ctl.P_H3 + 1]
    lam = params[ctl.P_LAMBDA]
    K0, J0, B = np.array(robot.K), np.array(robot.J), np.array(robot.B)
    x = sim.initial_state(robot, scenario, "rest")
    z = obs.initial_state(x[:n])
    tau_v = np.zeros(n)
    lim = scenario.torque_limits
    tg = (dt / 2) * np.arange(2 * steps + 1)
    ref = np.moveaxis(scenario.reference.jets(dt * np.arange(steps), 4), 0, 1)
    s = scenario.sample(tg, robot, reference=False, d1_order=0)
    Kg, Jg, sg, d1g, d2g = s.stiffness, s.motor_inertia, s.mass_scale, s.d1_jets[0], s.d2

    def rhs(xx, tau, a):
        q, v, th, w = xx[:n], xx[n:2 * n], xx[2 * n:3 * n], xx[3 * n:]
        spring = Kg[a] * (th - q)
        m, d = links._select(sg[a])  # the true (mass-scaled) model; Pinocchio ABA
        qdd = pin.aba(m, d, q, v, spring + d1g[a])
        return np.concatenate((v, qdd, w, (tau + d2g[a] - B * w - spring) / Jg[a]))

    t0 = time.perf_counter()
    for k in range(steps):
        y = x[:n].copy()
        M0 = pin.crba(model, data, y)
        M0 = np.triu(M0) + np.triu(M0, 1).T
        alpha0 = np.linalg.solve(M0, np.diag(K0 / J0))
        r = ref[k]
        tau_eq = r[4] + H[3] * (r[3] - z[:, 3]) + H[2] * (r[2] - z[:, 2]) + H[1] * (r[1] - z[:, 1]) \
            + H[0] * (r[0] - y) - z[:, 4]
        tau_cmd = np.linalg.solve(alpha0, tau_eq + tau_v)
        tau = np.clip(tau_cmd, -lim, lim)
        u = alpha0 @ tau
        tau_v = tau_v + dt * lam * np.sign(tau_eq - u)
        z = np.einsum("jab,jb->ja", Ad, z) + Bd[:, :, 0] * u[:, None] + Bd[:, :, 1] * y[:, None]
        a = 2 * k
        k1 = rhs(x, tau, a)
        k2 = rhs(x + 0.5 * dt * k1, tau, a + 1)
        k3 = rhs(x + 0.5 * dt * k2, tau, a + 1)
        k4 = rhs(x + dt * k3, tau, a + 2)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    wall = time.perf_counter() - t0
    return {"simulated_s": seconds, "steps": steps, "wall_s": wall, "per_step_us": wall / steps * 1e6}


def paper_runs(duration: float, python_seconds: float, repeats: int) -> dict:
    out = {}
    for name in ("two-link", "paper-printed"):
        robot = flexjoint.load() if name == "two-link" else flexjoint.load(name)
        c = ctl.CSMC.from_bandwidth(2)
        sim.simulate(robot, c, scenarios.paper_scenario(robot, duration=0.01), progress=False)  # warm
        walls, loops = [], []
        cpus = []
        for _ in range(repeats):
            t, tc = time.perf_counter(), time.process_time()
            res = sim.simulate(robot, c, scenarios.paper_scenario(robot, duration=duration), log_every=10,
                               progress=False)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - tc)
            loops.append(res.meta["wall_time_s"])
        row = {"robot": name, "duration_s": duration, "status": res.status,
               "wall_s": min(walls), "wall_runs_s": walls, "cpu_s": min(cpus), "loop_s": min(loops),
               "us_per_step": min(loops) / (duration / 1e-4) * 1e6}
        if name == "two-link" and python_seconds > 0:
            py = python_loop(robot, c, scenarios.paper_scenario(robot), python_seconds)
            py["extrapolated_s"] = py["wall_s"] * duration / python_seconds
            row["plain_loop"] = py
            row["speedup_over_plain"] = py["extrapolated_s"] / row["wall_s"]
        out[name] = row
    return out


def parallel_capacity(threads: int = 2) -> float:
    """Speed-up of a trivial CPU-bound numba ``prange`` loop on ``threads`` threads over 1: what
    the machine gives a parallel loop right now (≈ 2 on two free cores; 1 when they are taken)."""
    import numba
    from numba import njit, prange

    @njit(parallel=True)
    def spin(n):
        out = np.zeros(8)
        for i in prange(8):
            acc = 0.0
            for k in range(n):
                acc += np.sin(k * 1e-3 + i)
            out[i] = acc
        return out

    spin(10)
    times = {}
    for th in (1, threads):
        numba.set_num_threads(th)
        t = time.perf_counter()
        spin(4_000_000)
        times[th] = time.perf_counter() - t
    numba.set_num_threads(threads)
    return times[1] / times[threads]


def ensemble(duration: float, members: int = 16) -> dict:
    robot = flexjoint.load()
    c = ctl.CSMC.from_bandwidth(2)
    sc = scenarios.paper_scenario(robot, duration=duration)
    ms = [sim.Member(c, sc, seed=b) for b in range(members)]
    warm = [sim.Member(c, scenarios.paper_scenario(robot, duration=0.01))] * 2
    sim.simulate_many(robot, warm, log_every=10, compute_xi=False, progress=False)
    t = time.perf_counter()
    for m in ms:
        sim.simulate(robot, m.controller, m.scenario, seed=m.seed, log_every=10, compute_xi=False,
                     progress=False)
    sequential = time.perf_counter() - t
    t = time.perf_counter()
    res = sim.simulate_many(robot, ms, log_every=10, compute_xi=False, progress=False)
    parallel = time.perf_counter() - t
    import numba

    return {"robot": "two-link", "controller": "csmc", "members": members, "duration_s": duration,
            "numba_threads": int(numba.get_num_threads()), "sequential_s": sequential,
            "simulate_many_s": parallel, "throughput_ratio": sequential / parallel,
            "parallel_capacity": parallel_capacity(),
            "all_ok": all(r.ok for r in res)}


def arms(chain_ns) -> list:
    rows = [("two-link", lambda: flexjoint.load()),
            ("ur5", lambda: flexjoint.load("ur5", **ARM_SPRING)),
            ("panda", lambda: flexjoint.load("panda", lock=PANDA_FINGERS, **ARM_SPRING))]
    rows += [(f"spatial-{n}", (lambda n=n: chains.load_chain(n, "spatial"))) for n in chain_ns]
    out = []
    for name, make in rows:
        robot = make()
        aba = aba_reference_us(robot)
        scale = max(1, robot.n // 4)  # keep each timing at ~constant wall time
        cp = control_period(robot, periods=max(1000, 5000 // scale))
        row = {"robot": name, "n": robot.n, "aba_ref_us": aba, **cp,
               "plant_rk4_over_aba": cp["plant_rk4_us"] / aba,
               "control_period_over_aba": cp["control_period_us"] / aba,
               "plant_rk4_cpu_over_aba": cp["plant_rk4_cpu_us"] / aba,
               "control_period_cpu_over_aba": cp["control_period_cpu_us"] / aba}
        out.append(row)
        print(f"  {name:11s} n={robot.n:3d}  ABA {aba:7.3f} µs  RK4 {cp['plant_rk4_us']:8.2f} µs "
              f"({row['plant_rk4_over_aba']:5.1f}×)  period {cp['control_period_us']:8.2f} µs "
              f"({row['control_period_over_aba']:5.1f}×)  [begin {cp['begin_us']:.2f}, law {cp['law_us']:.2f}, "
              f"obs {cp['observer_us']:.2f}, overhead {cp['overhead_us']:.2f}]; CPU time: RK4 "
              f"{cp['plant_rk4_cpu_us']:.2f} µs ({row['plant_rk4_cpu_over_aba']:.1f}×), period "
              f"{cp['control_period_cpu_us']:.2f} µs ({row['control_period_cpu_over_aba']:.1f}×), "
              f"overhead {cp['overhead_cpu_us']:.2f}", flush=True)
    return out


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paper-duration", type=float, default=50.0)
    ap.add_argument("--many-duration", type=float, default=10.0)
    ap.add_argument("--python-seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--chains", type=int, nargs="*", default=[8, 16, 32, 64])
    ap.add_argument("--quick", action="store_true", help="short runs (10 s paper, 2 s ensemble, chains 8 16)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "simulate.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.paper_duration, args.many_duration, args.chains = 10.0, 2.0, [8, 16]
    import numba

    report = {
        "benchmark": "simulate",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "cpu": _cpu(), "cpu_count": os.cpu_count(),
                    "numba_threads": int(numba.get_num_threads()),
                    "load_average_at_start": list(os.getloadavg()),
                    "note": "shared machine: compare the ratios (same run), not the absolute times"},
        "versions": versions(),
        "targets": TARGETS,
    }
    print("per state / per control period (ratios to Pinocchio's C++ ABA in the same run):")
    report["arms"] = arms(args.chains)
    ch = [r for r in report["arms"] if r["robot"].startswith("spatial-")]
    ns, cost = [r["n"] for r in ch], [r["control_period_us"] for r in ch]
    fit = bench.fit_exponent(ns, cost, n_range=STEP_FIT)
    if fit is not None:
        every = bench.fit_exponent(ns, cost, n_range=None)
        report["step_exponent"] = fit["exponent"]
        report["step_exponent_fit"] = {"n": fit["n"], "r2": fit["r2"],
                                       "exponent_all_chains": every["exponent"], "n_all": every["n"]}
        print(f"  step exponent over the spatial chains n = {STEP_FIT[0]}…{STEP_FIT[1]}: "
              f"{fit['exponent']:.2f} (over n = {', '.join(map(str, every['n']))}: {every['exponent']:.2f})")
    print("paper scenario (CSMC, paper gains, from rest, log_every = 10):")
    report["paper"] = paper_runs(args.paper_duration, args.python_seconds, args.repeats)
    for name, row in report["paper"].items():
        extra = (f", {row['speedup_over_plain']:.0f}× the plain NumPy + pin.aba loop "
                 f"({row['plain_loop']['per_step_us']:.0f} µs/step)") if "speedup_over_plain" in row else ""
        print(f"  {name:14s} {row['duration_s']:g} s simulated in {row['wall_s']:.2f} s "
              f"({row['us_per_step']:.2f} µs/step){extra}  {row['status']}", flush=True)
    report["whole_loop_reference"] = reference_loop.measure(10.0)
    print("  " + reference_loop.summary(report["whole_loop_reference"]), flush=True)
    report["ensemble"] = ensemble(args.many_duration)
    e = report["ensemble"]
    print(f"ensemble: 16 × {e['duration_s']:g} s paper runs: sequential {e['sequential_s']:.2f} s, "
          f"simulate_many {e['simulate_many_s']:.2f} s on {e['numba_threads']} threads → "
          f"throughput × {e['throughput_ratio']:.2f} (a trivial prange loop gains "
          f"× {e['parallel_capacity']:.2f} on this machine now)")
    report["machine"]["load_average_at_end"] = list(os.getloadavg())
    write_json(args.out, report)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
