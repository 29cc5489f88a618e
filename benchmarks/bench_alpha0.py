"""The control period's α0 products: dense (CRBA, Cholesky of M0(y), two triangular products)
against O(n) recursions (an RNEA for M0·, an ABA for M0⁻¹·), in the same run, on the generated
spatial chains.

For each n, the whole closed-loop period of :func:`flexjoint.simulate.simulate` (CSMC, GPIO
m = 5, RK4, dt = 1e-4 s) is timed twice in the same process, once with each path (the run-time
switch ``flexjoint._kernels.RECURSIVE_ALPHA0_MIN``: 1 for the recursions, 10⁹ for the dense
path; the compiled code is the same). Cost per period = the slope between a short and a long
*hold* run (the robot with gravity 0, reference ≡ 0, at rest: the work per period does not
depend on the values and the run cannot diverge), median of 5 repetitions. The growth exponent
is the least-squares slope of log(cost) against log(n) over n = 16…64
(:func:`flexjoint.bench.fit_exponent`). The library switches to the recursions from
``RECURSIVE_ALPHA0_MIN`` joints (20), where the two cross: below it the dense path is faster
and keeps the smaller arms' runs bit-identical to what they were.

Writes ``benchmarks/results/alpha0.json`` with the machine and its load.

Run: ``python benchmarks/bench_alpha0.py [--n 4 8 …] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from flexjoint import _io, bench
from flexjoint import _kernels as _k
from flexjoint.controllers import CSMC
from flexjoint.scenarios import nominal_scenario
from flexjoint.simulate import simulate

DT = 1e-4
SIZES = (4, 6, 8, 12, 16, 24, 32, 48, 64)
FIT = (16, 64)


def period_us(robot, threshold: int, target_s: float = 0.6, repeats: int = 5) -> float:
    """Closed-loop wall time per control period [µs] with ``RECURSIVE_ALPHA0_MIN = threshold``."""
    saved = _k.RECURSIVE_ALPHA0_MIN
    _k.RECURSIVE_ALPHA0_MIN = threshold  # read when a run is prepared
    try:
        ctl = CSMC.from_bandwidth(robot.n, omega_c=10.0, omega_o=100.0, m=5, lam=1.0)

        def run(steps: int) -> float:
            sc = nominal_scenario(robot, amplitude=0.0, torque_limit=None, duration=steps * DT, dt=DT)
            t0 = time.perf_counter()
            res = simulate(robot, ctl, sc, compute_xi=False, progress=False, log_every=10**9)
            wall = time.perf_counter() - t0
            if not res.ok:  # pragma: no cover - a hold run sits at its equilibrium
                raise RuntimeError(f"the hold run left its equilibrium: {res.status}")
            return wall

        run(10)  # compile or load the compiled code
        est = max(run(500) / 500, 1e-7)
        long_ = int(min(max(target_s / est, 2000), 200_000))
        short = long_ // 4
        slopes = [(run(long_) - run(short)) / (long_ - short) for _ in range(repeats)]
        return float(np.median(slopes)) * 1e6
    finally:
        _k.RECURSIVE_ALPHA0_MIN = saved


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--json", type=Path, default=Path(__file__).with_name("results") / "alpha0.json")
    args = p.parse_args(argv)
    load_start = list(os.getloadavg())
    rows = []
    for n in args.n:
        robot = bench.chain_target(n, "spatial").make(0.0)
        dense, recursive = period_us(robot, 10**9), period_us(robot, 1)
        rows.append({"n": n, "dense_us": dense, "recursive_us": recursive, "ratio": recursive / dense,
                     "library_path": "recursive" if n >= _k.RECURSIVE_ALPHA0_MIN else "dense"})
        print(f"spatial n={n:3d}  dense {dense:8.2f} µs  recursive {recursive:8.2f} µs  "
              f"recursive/dense {recursive / dense:.2f}", flush=True)
    ns = [r["n"] for r in rows]
    fits = {path: bench.fit_exponent(ns, [r[f"{path}_us"] for r in rows], n_range=FIT)
            for path in ("dense", "recursive")}
    for path, f in fits.items():
        if f is not None:
            print(f"{path}: period ∝ n^{f['exponent']:.3f} over n = {FIT[0]}…{FIT[1]} (r² {f['r2']:.4f})")
    _io.write_json(args.json, {"rows": rows, "exponents": fits, "fit_range": list(FIT),
                               "threshold": _k.RECURSIVE_ALPHA0_MIN, "dt": DT,
                               "machine": _io.machine(), "load_average": [load_start, list(os.getloadavg())],
                               "versions": _io.versions(), "command": "python benchmarks/bench_alpha0.py"})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
