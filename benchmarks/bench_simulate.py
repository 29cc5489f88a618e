"""Wall time of the compiled closed loop (``flexjoint.simulate``) on the paper's scenario.

Run::

    /work/venv/bin/python benchmarks/bench_simulate.py [--repeats 3] [--duration 50]
        [--python-seconds 2] [--skip-ur5] [--out benchmarks/results/simulate.json]

What is measured (all on the paper scenario, ``scenarios.paper_scenario``: Table 1 parameters
varying, d1/d2 windows, τ ∈ [−100, 100], dt = 0.1 ms, start at rest, ``log_every = 10``):

- ``two-link``: the Pinocchio-URDF two-link (``flexjoint.load()``, physical), 50 s = 500 000
  steps, per controller (CSMC, ADRC on the ESO, SMC, BLSMC; the paper's gains, ``from_bandwidth``).
- ``ur5``: example-robot-data UR5, K = 1000 N·m/rad, J = 1 kg·m², B = 1 N·m·s/rad, CSMC with
  ω_c = 15, ω_o = 1000 rad/s, m = 5, λ = 2500, τ_max = (150, 150, 150, 28, 28, 28) N·m,
  reference amplitude 0.3 rad, ``variation="relative"`` (the gains the tests use).

Per case: one warm-up run (numba compile or on-disk cache load; reported separately, short
duration), then the median of ``--repeats`` timed runs. Two times are reported: ``loop`` (the
simulator's own ``meta["wall_time_s"]``: the compiled loop, the chunked signal evaluation and
logging) and ``total`` (``simulate(...)`` call including the post-run reverse flatness map for ξ).

Also: a plain Python/NumPy loop doing the same per-step work with Pinocchio (``pin.aba`` in RK4,
``pin.crba`` for α0, NumPy law and GPIO) over ``--python-seconds`` simulated seconds, extrapolated
to the run length; and a per-step breakdown of the compiled loop (plant RK4 step, α0, law,
observer) from tight numba loops over each piece.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import flexjoint

from flexjoint import controllers as ctl
from flexjoint import scenarios
from flexjoint._io import versions, write_json
from flexjoint.simulate import simulate

HERE = Path(__file__).resolve().parent
UR5_SPRING = {"stiffness": 1000.0, "motor_inertia": 1.0, "motor_damping": 1.0}
UR5_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
TARGET_S = {"two-link": 10.0, "ur5": 30.0}


def make_controller(name: str, n: int, **kw):
    cls = {"csmc": ctl.CSMC, "adrc": ctl.ADRC, "smc": ctl.SMC, "blsmc": ctl.BLSMC}[name]
    return cls.from_bandwidth(n, **kw)


def cases(skip_ur5: bool):
    two = flexjoint.load()
    for name in ("csmc", "adrc", "smc", "blsmc"):
        yield "two-link", name, two, make_controller(name, 2), scenarios.paper_scenario
    if not skip_ur5:
        ur5 = flexjoint.load("ur5", **UR5_SPRING)

        def ur5_scenario(robot, duration, **kw):
            return scenarios.paper_scenario(robot, duration=duration, amplitude=0.3, variation="relative",
                                            torque_limit=np.array(UR5_LIMITS), **kw)

        yield "ur5", "csmc", ur5, make_controller("csmc", 6, omega_c=15.0, omega_o=1000.0), ur5_scenario


def time_case(robot, controller, make_scenario, duration: float, repeats: int, log_every: int):
    t = time.perf_counter()
    warm = simulate(robot, controller, make_scenario(robot, duration=0.05), log_every=log_every,
                    progress=False)
    warm_s = time.perf_counter() - t
    loops, totals, status = [], [], None
    for _ in range(repeats):
        t = time.perf_counter()
        res = simulate(robot, controller, make_scenario(robot, duration=duration), log_every=log_every,
                       progress=False)
        totals.append(time.perf_counter() - t)
        loops.append(res.meta["wall_time_s"])
        status = res.status
    e_last = np.abs(res.error[res.t >= res.t[-1] - 1.0]).max(axis=0)
    return {
        "warmup_s": warm_s,
        "warmup_status": warm.status,
        "loop_s": statistics.median(loops),
        "total_s": statistics.median(totals),
        "loop_runs_s": loops,
        "total_runs_s": totals,
        "status": status,
        "steps": int(round(duration / 1e-4)),
        "max_abs_error_last_1s": e_last.tolist(),
    }


# ----------------------------------------------------------------------------------------------
# plain Python/NumPy loop with Pinocchio


def python_loop(robot, controller, scenario, seconds: float) -> dict:
    """Same per-step work as the compiled loop, written with NumPy and ``pin.aba``/``pin.crba``."""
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
    plant = scenario.true_plant(robot)
    from flexjoint.simulate import initial_state

    x = initial_state(robot, scenario, "rest")
    z = obs.initial_state(x[:n])
    tau_v = np.zeros(n)
    lim = scenario.torque_limits
    tg = (dt / 2) * np.arange(2 * steps + 1)
    ref = np.moveaxis(scenario.reference.jets(dt * np.arange(steps), 4), 0, 1)
    Kg = plant.stiffness(tg)
    Jg = plant.motor_inertia(tg)
    sg = plant.mass_scale(tg)
    d1g = scenario.d1(tg)
    d2g = scenario.d2(tg)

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
    return {"simulated_s": seconds, "steps": steps, "wall_s": wall, "per_step_us": wall / steps * 1e6,
            "final_q": x[:n].tolist()}


# ----------------------------------------------------------------------------------------------
# per-step breakdown of the compiled loop


def breakdown(robot, controller, reps: int = 200_000) -> dict:
    from numba import njit

    from flexjoint import observers as _obs
    from flexjoint import simulate as sim

    @njit
    def plant_loop(km, x, tau, B, Kg, Jg, sg, d1g, d2g, reps, h):
        ws = sim._rk4_workspace(tau.shape[0])
        for _ in range(reps):
            sim._rk4_period(km, x, tau, B, Kg, Jg, sg, d1g, d2g, 0, 1, h, ws)
            x[0] = 0.0 * x[0] + 0.1  # keep the state bounded and the call live
        return x[1]

    @njit
    def alpha_loop(km, K0, J0, y, ones, reps):
        acc = 0.0
        for _ in range(reps):
            acc += sim._alpha0(km, K0, J0, y, ones)[0, 0]
        return acc

    @njit
    def law_loop(code, params, y, ref, z, alpha0, state, lim, reps, dt):
        tau = np.empty(y.shape[0])
        acc = 0.0
        for _ in range(reps):
            cmd = ctl.law_command(code, params, y, ref, z, alpha0, state)
            sim._saturate(cmd, lim, tau)
            ctl.law_update(code, params, dt, y, ref, z, alpha0, cmd, tau, state)
            acc += tau[0]
        return acc

    @njit
    def obs_loop(Ad, Bd, z, u, y, reps):
        out = np.empty_like(z)
        for _ in range(reps):
            _obs.gpio_step(Ad, Bd, z, u, y, out)
        return out[0, 0]

    n = robot.n
    km = robot.kernel_model
    nb = robot.links.n_bodies
    K0, J0, B = (np.ascontiguousarray(a, float) for a in (robot.K, robot.J, robot.B))
    x = np.zeros(4 * n)
    x[:n] = 0.1
    tau = np.ones(n)
    Kg = np.tile(K0, (3, 1))
    Jg = np.tile(J0, (3, 1))
    sg = np.ones((3, nb))
    d = np.zeros((3, n))
    y = np.full(n, 0.1)
    obs = controller.make_observer(n, 1e-4)
    z = obs.initial_state(y)
    ref = np.zeros((5, n))
    alpha0 = sim._alpha0(km, K0, J0, y, np.ones(nb))
    state = controller.reset(n)
    lim = np.full(n, 100.0)
    params = np.ascontiguousarray(controller.params)
    out = {}
    for label, fn, args in (
        ("plant_rk4", plant_loop, (km, x, tau, B, Kg, Jg, sg, d, d)),
        ("alpha0", alpha_loop, (km, K0, J0, y, np.ones(nb))),
        ("law", law_loop, (int(controller.law_code), params, y, ref, z, alpha0, state, lim)),
        ("observer", obs_loop, (np.ascontiguousarray(obs.Ad), np.ascontiguousarray(obs.Bd), z, np.zeros(n), y)),
    ):
        tail = (reps, 1e-4) if label in ("plant_rk4", "law") else (reps,)
        fn(*args, 10, *tail[1:])  # compile
        t = time.perf_counter()
        fn(*args, *tail)
        out[label + "_us"] = (time.perf_counter() - t) / reps * 1e6
    return out


# ----------------------------------------------------------------------------------------------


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
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=50.0, help="simulated seconds per run")
    ap.add_argument("--log-every", type=int, default=10)
    ap.add_argument("--python-seconds", type=float, default=2.0, help="simulated seconds of the Python loop")
    ap.add_argument("--skip-ur5", action="store_true")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "simulate.json")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")

    report = {
        "benchmark": "simulate",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "cpu": _cpu(), "cpu_count": os.cpu_count(),
                    "numba_threads": int(__import__("numba").config.NUMBA_NUM_THREADS),
                    "load_average_at_start": list(os.getloadavg())},
        "versions": versions(),
        "settings": {"duration_s": args.duration, "dt_s": 1e-4, "log_every": args.log_every,
                     "repeats": args.repeats, "scenario": "paper", "start": "rest",
                     "ur5": {**UR5_SPRING, "torque_limit": UR5_LIMITS, "amplitude": 0.3,
                             "variation": "relative", "omega_c": 15.0, "omega_o": 1000.0}},
        "targets_s": TARGET_S,
        "runs": [],
    }
    print(f"{'robot':9s} {'law':6s} {'warm-up s':>9s} {'loop s':>8s} {'total s':>8s} {'µs/step':>8s} "
          f"{'target':>7s}  status")
    for robot_name, law, robot, controller, make in cases(args.skip_ur5):
        r = time_case(robot, controller, make, args.duration, args.repeats, args.log_every)
        r.update({"robot": robot_name, "controller": law, "target_s": TARGET_S[robot_name] * args.duration / 50.0})
        r["meets_target"] = r["loop_s"] <= r["target_s"]
        report["runs"].append(r)
        print(f"{robot_name:9s} {law:6s} {r['warmup_s']:9.2f} {r['loop_s']:8.2f} {r['total_s']:8.2f} "
              f"{r['loop_s'] / r['steps'] * 1e6:8.2f} {r['target_s']:7.1f}  {r['status']}", flush=True)

    two = flexjoint.load()
    csmc = make_controller("csmc", 2)
    if args.python_seconds > 0:
        py = python_loop(two, csmc, scenarios.paper_scenario(two), args.python_seconds)
        py["extrapolated_s"] = py["wall_s"] * args.duration / args.python_seconds
        compiled = next(r for r in report["runs"] if r["robot"] == "two-link" and r["controller"] == "csmc")
        py["speedup_of_compiled"] = py["extrapolated_s"] / compiled["loop_s"]
        report["python_loop"] = {"robot": "two-link", "controller": "csmc", **py}
        print(f"\nplain Python/NumPy + pin.aba loop (two-link, CSMC): {py['wall_s']:.2f} s for "
              f"{args.python_seconds:g} s simulated ({py['per_step_us']:.1f} µs/step) → "
              f"{py['extrapolated_s']:.0f} s for {args.duration:g} s; compiled loop is "
              f"{py['speedup_of_compiled']:.0f}× faster")

    report["breakdown_us_per_step"] = {}
    print("\nper-step breakdown of the compiled loop [µs] (tight numba loops over each piece):")
    bd_cases = [("two-link", two, csmc)]
    if not args.skip_ur5:
        bd_cases.append(("ur5", flexjoint.load("ur5", **UR5_SPRING),
                         make_controller("csmc", 6, omega_c=15.0, omega_o=1000.0)))
    for name, robot, controller in bd_cases:
        bd = breakdown(robot, controller)
        bd["sum_us"] = sum(bd.values())
        run = next(r for r in report["runs"] if r["robot"] == name and r["controller"] == "csmc")
        bd["measured_loop_us"] = run["loop_s"] / run["steps"] * 1e6
        report["breakdown_us_per_step"][name] = bd
        print(f"  {name:9s} " + ", ".join(f"{k[:-3]} {v:.2f}" for k, v in bd.items()))

    report["machine"]["load_average_at_end"] = list(os.getloadavg())
    write_json(args.out, report)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
