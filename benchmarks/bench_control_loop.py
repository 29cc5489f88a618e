"""The controller stepped from Python: the cost of one ``ControlLoop.step`` against the same
law's period inside ``simulate``'s compiled loop, measured in the same run.

Rows (per arm):

- ``step_us``: one ``ControlLoop.step(y)`` called from a Python loop (the measured y held, the
  returned torque not used): the dispatch of one compiled call plus the controller's steps
  (measurement, CRBA + Cholesky of M0, CSMC with GPIO m = 5, saturation, α0 τ, law update, GPIO
  sample); best of 5 repetitions of ``--steps`` calls.
- ``compiled_period_us``: the whole control period inside ``simulate`` (the same controller steps
  plus the RK4 plant and the log), wall time of a ``--steps``-period run divided by its periods,
  best of 5 (after one run that loads the compiled code).
- ``compiled_control_us``: the controller steps alone inside compiled code (the step's own
  compiled function, ``flexjoint.simulate._flat_period.measured_period``, called from a compiled
  loop), best of 5: the floor of what a per-period call can cost.
- ``ratio``: ``step_us / compiled_period_us`` (target ≤ 2), ``overhead_us``: ``step_us −
  compiled_control_us`` (what calling from Python adds).

Spring data: K = 1000 N·m/rad, J = 1 kg·m², B = 1 N·m·s/rad; CSMC with the design's gains on the
nominal scenario (the cost of a period does not depend on the gains). Writes
``benchmarks/results/control_loop.json`` with the machine and its load.

Run: ``python benchmarks/bench_control_loop.py [--steps N] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from numba import njit

from flexjoint import _io
from flexjoint import simulate as sim
from flexjoint.simulate._flat_period import measured_period
from flexjoint.control_loop import ControlLoop
from flexjoint.experiments import Case, build

ARMS = {"two-link": {}, "ur5": {"stiffness": (1000.0,), "motor_inertia": (1.0,), "motor_damping": (1.0,)},
        "panda": {"stiffness": (1000.0,), "motor_inertia": (1.0,), "motor_damping": (1.0,)}}


@njit(cache=True)
def _control_only(fbuf, ibuf, steps):
    """``steps`` controller periods inside compiled code (the reference's first row each time)."""
    status = 0
    for _ in range(steps):
        status = measured_period(fbuf, ibuf, 0)
    return status


def _best(fn, reps: int = 5) -> float:
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_arm(name: str, steps: int) -> dict:
    s = build(Case(robot=name, scenario="nominal", duration=steps * 1e-4, compute_xi=False, **ARMS[name]))
    loop = ControlLoop(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt,
                       chunk=steps + 1)
    y = sim.initial_state(s.robot, s.scenario, "rest")[: s.robot.n].copy()
    loop.reset(y)

    def python_steps():
        for _ in range(steps):
            loop.step(y)

    python_steps()  # load the compiled code
    loop.reset(y)
    step = _best(lambda: (loop.reset(y), python_steps())) / steps

    def run():
        sim.simulate(s.robot, s.controller, s.scenario, observer=s.observer, dt=s.dt,
                     duration=steps * s.dt, compute_xi=False, progress=False)

    run()
    period = _best(run) / steps
    _control_only(loop._fbuf, loop._ibuf, 3)
    control = _best(lambda: _control_only(loop._fbuf, loop._ibuf, steps)) / steps
    return {"robot": name, "n": s.robot.n, "steps": steps, "step_us": step * 1e6,
            "compiled_period_us": period * 1e6, "compiled_control_us": control * 1e6,
            "ratio": step / period, "overhead_us": (step - control) * 1e6}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--json", type=Path, default=Path(__file__).with_name("results") / "control_loop.json")
    args = p.parse_args(argv)
    rows = [bench_arm(name, args.steps) for name in ARMS]
    for r in rows:
        print(f"{r['robot']:9s} n={r['n']}  ControlLoop.step {r['step_us']:6.2f} µs   compiled period "
              f"{r['compiled_period_us']:6.2f} µs   ratio {r['ratio']:.2f}   controller in compiled code "
              f"{r['compiled_control_us']:6.2f} µs   Python call overhead {r['overhead_us']:5.2f} µs")
    _io.write_json(args.json, {"rows": rows, "machine": _io.machine(), "load_average": list(os.getloadavg()),
                               "versions": _io.versions(), "command": "python benchmarks/bench_control_loop.py"})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
