"""The compiled link-side kernels against Pinocchio's own C++ ABA, timed in the same run.

Run::

    PYTHONPATH=src /work/venv/bin/python benchmarks/bench_kernels.py [--quick] [--json PATH]

(default ``PATH``: ``benchmarks/results/kernels.json``).

What is measured, per robot (the two-link URDF of ``flexjoint.load()``, example-robot-data ur5
with K = 1000 N·m/rad, J = 0.5 kg·m², B = 1 N·m·s/rad, panda with its two finger joints locked
and the same springs, generated spatial chains n = 8, 16, 32, 64 from :mod:`flexjoint.chains`):

``pin_aba_us``
    Pinocchio's C++ ABA per state: ``pin.abaInParallel(1, pool, q, v, tau, a)`` on a batch of
    ``batch`` seeded random states (1 thread, a ``pin.ModelPool``), total time / batch.
``aba_us``, ``crba_us``, ``rnea_us``
    One ``_kernels.aba_into`` / ``crba_into`` / ``rnea`` per state, called from a compiled loop over
    the same batch (``rnea`` returns a new array, as its contract says; ``rnea_into_us`` is the
    allocation-free variant when the kernels have one).
``aba4_us``
    Four ``aba_into`` calls per state (an RK4 period's worth of forward dynamics).
``rk4_us``
    One RK4 step of the flexible-joint plant (eq. 1: 4 × ABA + the spring/motor arithmetic and
    the stage combinations): the simulator's own plant period
    (:func:`flexjoint.simulate.loop._plant_rk4`), called from a compiled loop over the batch.
``*_ratio``
    Each of the above divided by ``pin_aba_us`` of the same run (the targets are ratios).

Flatness (:mod:`flexjoint.flatness`): ``forward_us`` is one ``flatness.forward(robot, jets)`` on a
single (5, n) jet from Python; ``forward_kernel_us`` is ``flatness._forward_one`` per sample in a
compiled loop; ``forward_overhead_us`` their difference. At n = 4 and 6 (spatial chains) the
lambdified SymPy map (``flexjoint.symbolic.derive(robot).numeric()``) on the same single jet gives
``symbolic_us`` and ``numeric_speedup = symbolic_us / forward_us``.

Statistics: every number is the median (``--statistic min``: the minimum) over ``repeats`` timed
repetitions (each over the whole
batch, or over ``calls`` calls for the single-call timings). The machine (CPU, cores, load
average before and after) and the package versions are recorded; the machine may be shared, so
compare ratios, not absolute times, across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

import flexjoint
from flexjoint import _kernels as _k
from flexjoint import flatness
from flexjoint._kernels import calls as _calls
from flexjoint.simulate.loop import _plant_rk4

HERE = Path(__file__).resolve().parent
ARM_SPRING = {"stiffness": 1000.0, "motor_inertia": 0.5, "motor_damping": 1.0}
PANDA_LOCK = ("panda_finger_joint1", "panda_finger_joint2")


# ----------------------------------------------------------------------------------------------
# compiled timing loops (one call per state of the batch)


@njit(cache=False)
def _loop_aba(km, Q, V, T, s, ws, out, calls):
    for k in range(Q.shape[0]):
        for _ in range(calls):
            _k.aba_into(km, Q[k], V[k], T[k], s, True, ws, out[k])


@njit(cache=False)
def _loop_crba(km, Q, s, ws, M):
    acc = 0.0
    for k in range(Q.shape[0]):
        _k.crba_into(km, Q[k], s, ws, M)
        acc += M[0, 0]
    return acc


@njit(cache=False)
def _loop_rnea(km, Q, V, A, s, out):
    for k in range(Q.shape[0]):
        out[k] = _k.rnea(km, Q[k], V[k], A[k], s, True)


@njit(cache=False)
def _loop_rk4(plant, X, T, B, K, J, S, d1, d2, h, grav, st, q, v, s, spring, link_torque, qdd, ws, table):
    """The simulator's own plant period (:func:`flexjoint.simulate.loop._plant_rk4`, one RK4
    step, inlined here as in the loop; a chain's ABA through the loop's table of its arrays,
    :mod:`flexjoint._kernels.calls`) from each state ``X[k]`` under the held torque ``T[k]``;
    the signal rows (K, J, S, d1, d2) are the grid of one period (start, middle, end)."""
    if plant.kind == _k.CHAIN:
        _calls.table_into(table, plant, q, v, link_torque, s, qdd, ws)
    address = table.ctypes.data
    for k in range(X.shape[0]):
        _plant_rk4(plant, B, K, J, S, d1, d2, 0, 1, h, T[k], grav, X[k], st, q, v, s, spring,
                   link_torque, qdd, address)


@njit(cache=False)
def _loop_forward(km, qj, d1j, d2, Kj, Jj, B, sj, out):
    for k in range(qj.shape[0]):
        flatness._forward_one(km, qj[k], d1j, d2, Kj, Jj, B, sj, out[k])


# ----------------------------------------------------------------------------------------------
# timing helpers


#: "median" or "min" of the repetitions (set by --statistic; min resists a loaded machine).
STATISTIC = "median"


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up (compile or cache load)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) if STATISTIC == "min" else statistics.median(times)


def _single_call_us(fn, repeats: int, calls: int) -> float:
    def many():
        for _ in range(calls):
            fn()

    return _median_time(many, repeats) / calls * 1e6


def _states(robot, batch: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    n = robot.n
    Q = rng.uniform(-1.0, 1.0, (batch, n))
    V = rng.normal(0.0, 1.0, (batch, n))
    T = rng.normal(0.0, 5.0, (batch, n))
    return Q, V, T


def robots(quick: bool):
    """(label, robot) pairs of the benchmark."""
    from flexjoint import chains

    out = [("two-link", flexjoint.load()),
           ("ur5", flexjoint.load("ur5", **ARM_SPRING)),
           ("panda", flexjoint.load("panda", lock=PANDA_LOCK, **ARM_SPRING))]
    for n in (8, 16) if quick else (8, 16, 32, 64):
        out.append((f"spatial_chain_{n}", chains.load_chain(n, "spatial")))
    return out


# ----------------------------------------------------------------------------------------------
# the measurements


def bench_robot(robot, batch: int, repeats: int) -> dict:
    """Kernel and Pinocchio times per state [µs] on one robot, and their ratios."""
    model = robot.links.model
    km = robot.kernel_model
    n = robot.n
    Q, V, T = _states(robot, batch)
    s = np.ones(km.mass.shape[0])
    ws = _k.aba_workspace(n)
    out = np.empty((batch, n))

    pool = pin.ModelPool(model, 1)
    Qf, Vf, Tf = (np.asfortranarray(a.T) for a in (Q, V, T))
    Af = np.asfortranarray(np.zeros((n, batch)))
    t_pin = _median_time(lambda: pin.abaInParallel(1, pool, Qf, Vf, Tf, Af), repeats) / batch
    t_aba = _median_time(lambda: _loop_aba(km, Q, V, T, s, ws, out, 1), repeats) / batch
    aba_err = float(np.abs(out - Af.T).max() / (1.0 + np.abs(Af).max()))
    t_aba4 = _median_time(lambda: _loop_aba(km, Q, V, T, s, ws, out, 4), repeats) / batch
    M = np.empty((n, n))
    t_crba = _median_time(lambda: _loop_crba(km, Q, s, ws, M), repeats) / batch
    t_rnea = _median_time(lambda: _loop_rnea(km, Q, V, T, s, out), repeats) / batch

    X = np.concatenate([Q, V, Q + 0.01, V], axis=1)
    # one period's signal grid (start, middle, end of the RK4 step): constant parameters, no
    # disturbance
    K, J = (np.tile(np.asarray(a, float), (3, 1)) for a in (robot.K, robot.J))
    B = np.asarray(robot.B, float)
    S = np.ones((3, km.mass.shape[0]))
    d1, d2 = np.zeros((3, n)), np.zeros((3, n))
    st = np.empty((6, 4 * n))
    scratch = tuple(np.empty(n) for _ in range(5))  # q, v, spring, link torque, q̈
    q_st, v_st, spring, link_torque, qdd = scratch
    Xw = X.copy()
    table = np.zeros(_calls.SLOTS, np.int64)

    def rk4():
        Xw[:] = X
        _loop_rk4(km, Xw, T, B, K, J, S, d1, d2, 1e-4, True, st, q_st, v_st, s, spring,
                  link_torque, qdd, ws, table)

    t_copy = _median_time(lambda: Xw.__setitem__(slice(None), X), repeats) / batch
    t_rk4 = _median_time(rk4, repeats) / batch - t_copy
    row = {
        "n": n,
        "pin_aba_us": t_pin * 1e6,
        "aba_us": t_aba * 1e6,
        "aba4_us": t_aba4 * 1e6,
        "rk4_us": t_rk4 * 1e6,
        "crba_us": t_crba * 1e6,
        "rnea_us": t_rnea * 1e6,
        "aba_vs_pin_max_rel_err": aba_err,
    }
    if hasattr(_k, "rnea_into"):
        t_ri = _median_time(lambda: _loop_rnea_into(km, Q, V, T, s, ws, out), repeats) / batch
        row["rnea_into_us"] = t_ri * 1e6
    for key in ("aba", "aba4", "rk4", "crba", "rnea", "rnea_into"):
        if f"{key}_us" in row:
            row[f"{key}_ratio"] = row[f"{key}_us"] / row["pin_aba_us"]
    return row


if hasattr(_k, "rnea_into"):
    @njit(cache=False)
    def _loop_rnea_into(km, Q, V, A, s, ws, out):
        for k in range(Q.shape[0]):
            _k.rnea_into(km, Q[k], V[k], A[k], s, True, ws, out[k])


def bench_flatness(robot, batch: int, repeats: int, calls: int) -> dict:
    """Single-call ``flatness.forward`` vs the compiled per-sample kernel [µs]."""
    n = robot.n
    rng = np.random.default_rng(1)
    jet = 0.5 * rng.standard_normal((5, n))
    t_fw = _single_call_us(lambda: flatness.forward(robot, jet), repeats, calls)
    p = flatness.parameters_of(robot)
    qj = 0.5 * rng.standard_normal((batch, 5, n))
    out = np.empty((batch, 5, n))
    km = robot.kernel_model
    args = (km, qj, np.zeros((3, n)), np.zeros(n), p.K, p.J, p.B, p.s, out)
    t_kernel = _median_time(lambda: _loop_forward(*args), repeats) / batch * 1e6
    return {"forward_us": t_fw, "forward_kernel_us": t_kernel,
            "forward_overhead_us": t_fw - t_kernel}


def bench_symbolic(robot, repeats: int, calls: int) -> dict:
    """Lambdified symbolic map vs ``flatness.forward`` on one jet [µs]."""
    from flexjoint import symbolic

    t0 = time.perf_counter()
    evaluator = symbolic.derive(robot).numeric()
    t_derive = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    jet = 0.5 * rng.standard_normal((5, robot.n))
    t_sym = _single_call_us(lambda: evaluator(jet), repeats, max(10, calls // 100))
    t_num = _single_call_us(lambda: flatness.forward(robot, jet), repeats, calls)
    return {"symbolic_derive_and_lambdify_s": t_derive, "symbolic_us": t_sym,
            "numeric_forward_us": t_num, "numeric_speedup": t_sym / t_num}


def machine() -> dict:
    info = {"platform": platform.platform(), "python": sys.version.split()[0],
            "cpu_count": os.cpu_count(), "load_average": list(os.getloadavg())}
    try:
        text = Path("/proc/cpuinfo").read_text()
        info["cpu_model"] = next(line.split(":", 1)[1].strip() for line in text.splitlines()
                                 if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return info


def versions() -> dict:
    import numba
    import numpy
    import sympy

    return {"pinocchio": pin.__version__, "numba": numba.__version__, "numpy": numpy.__version__,
            "sympy": sympy.__version__, "flexjoint_kernels": _k.__file__}


def run(quick: bool) -> dict:
    batch = 1024
    repeats = 7 if quick else 21
    calls = 200 if quick else 2000
    result = {"machine_before": machine(), "versions": versions(), "batch": batch,
              "repeats": repeats, "statistic": STATISTIC, "threads": 1,
              "note": "rk4 is the simulator's plant period (simulate.loop._plant_rk4: 4 aba_into + "
                      "the plant arithmetic of eq. (1)); ratios are against pin.abaInParallel "
                      "(1 thread) timed in the same run; the machine may be shared.",
              "robots": {}, "flatness": {}, "symbolic": {}}
    for label, robot in robots(quick):
        row = bench_robot(robot, batch, repeats)
        row.update(bench_flatness(robot, batch, repeats, calls))
        result["robots"][label] = row
        print(label, json.dumps({k: float(f"{v:.4g}") for k, v in row.items()}), flush=True)
    from flexjoint import chains

    for n in (4,) if quick else (4, 6):
        robot = chains.load_chain(n, "spatial")
        row = bench_symbolic(robot, repeats, calls)
        result["symbolic"][f"spatial_chain_{n}"] = row
        print(f"symbolic n={n}", json.dumps({k: float(f"{v:.4g}") for k, v in row.items()}), flush=True)
    result["machine_after"] = machine()
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=str(HERE / "results" / "kernels.json"),
                    help="where to write the JSON result (default: %(default)s)")
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats, chains n = 8, 16 only, symbolic at n = 4 only")
    ap.add_argument("--statistic", choices=("median", "min"), default="median",
                    help="statistic of the repetitions (default %(default)s; 'min' is the "
                         "least disturbed by other load on a shared machine)")
    args = ap.parse_args(argv)
    global STATISTIC
    STATISTIC = args.statistic
    result = run(args.quick)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
