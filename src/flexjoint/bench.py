"""n-link scaling benchmark: numeric vs. symbolic flatness map, and the closed loop (docs/ARCHITECTURE.md).

What is measured, per robot (generated chains from :mod:`flexjoint.chains` and example-robot-data
arms):

``numeric_us_per_sample``
    One call of :func:`flexjoint.flatness.forward` on a single jet ``(5, n)`` [µs], Python
    overhead included (the public API, as a user calls it).
``numeric_batched_us_per_sample``
    One call on a batch ``(N, 5, n)`` divided by ``N`` [µs]; ``N ≥ 64`` runs on all cores
    (numba ``prange``; the core count is in ``machine``).
``symbolic_derive_s``, ``symbolic_lambdify_s``, ``symbolic_ops``, ``symbolic_us_per_sample``
    :func:`flexjoint.symbolic.derive` wall time [s]; ``lambdify`` time [s]; the operation count
    after common-subexpression elimination (:meth:`~flexjoint.symbolic.SymbolicFlatness.operation_count`);
    one call of the lambdified evaluator on a single jet [µs] (``symbolic_batched_us_per_sample``:
    on a batch, per sample). Each derivation runs in a forked child process with a hard
    timeout, so a runaway derivation cannot stall the benchmark and its memory is its own. For the
    generated chains the n-sweep stops at the first n whose derivation (``derive`` + ``lambdify``)
    exceeds the per-n budget; that n is recorded in ``symbolic.stopped_at``. ``None`` (JSON
    ``null``) where nothing was derived within the budget.
``step_us``
    Wall time per control period of :func:`flexjoint.simulate.simulate` with CSMC (m = 5, the
    gains of :func:`flexjoint.design.design` for the robot) at dt = 1e-4 s, RK4, from the slope
    between a short and a long run (the fixed
    per-run set-up cancels; the numba compile is excluded by a warm-up run). Measured on a *hold*
    run: the same robot with gravity 0, reference ``q_r ≡ 0``, starting at rest, so the state
    stays at the equilibrium and the run never diverges; the compiled loop's work per step (CRBA,
    an n×n solve, the law, the GPIO, four ABA calls) does not depend on the values. The *tracking*
    run (gravity on, sinusoidal reference, the nominal scenario; the design with model
    compensation) is run too and reported with its status (``"ok"`` or where it diverged), its
    own µs/step, its largest tracking error and the design it ran (``track_design``; at the
    design's proposed dt where 1e-4 s is too coarse).
Memory
    ``peak_rss_mb`` is the process's peak resident set (``resource.getrusage(...).ru_maxrss``)
    after the robot's measurements. ``*_peak_mb`` are *increments* of the resident set (Linux
    ``VmHWM`` after resetting it through ``/proc/self/clear_refs``, minus ``VmRSS`` before), which
    count NumPy, numba and SymPy allocations alike; ``None`` where ``/proc`` is unavailable.

Statistics: every timing is repeated (``repeats``), each repeat runs enough loops to last at
least ``min_time`` seconds, and the median is reported with the inter-quartile range, minimum
and maximum (``timing`` in each row). Growth exponents are least-squares slopes of
``log(cost)`` against ``log(n)`` over n = 8…64 (:func:`fit_exponent`).

Entry points: :func:`run_benchmark` (→ a JSON-ready dict), :func:`write_json` (atomic),
:func:`plot_scaling` (log-log PNG), :func:`markdown_table`; the CLI is ``flexjoint bench``.

About 1000 lines, over the house's ~600: one benchmark run is measured, assembled and drawn here
because its three parts share :class:`BenchConfig`, the row format and the statistics; split by
part, each would re-read the others' keys.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import re
import resource
import shlex
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_open, versions, write_json
from ._io import machine as machine_info
from . import chains, flatness
from .chains import KINDS
from .controllers import CSMC
from .design import design
from .loading import load
from .scenarios import nominal_scenario
from .simulate import simulate

__all__ = [
    "BenchConfig",
    "Target",
    "DEFAULT_CHAIN_NS",
    "QUICK_CHAIN_NS",
    "DEFAULT_ARMS",
    "ARM_SPRING",
    "SYMBOLIC_BUDGET_S",
    "QUICK_SYMBOLIC_BUDGET_S",
    "chain_target",
    "stress_chain_recipe",
    "arm_target",
    "time_call",
    "fit_exponent",
    "machine_info",
    "versions",
    "bench_numeric",
    "bench_symbolic",
    "bench_step",
    "run_benchmark",
    "write_json",
    "plot_scaling",
    "markdown_table",
    "summary_lines",
]

#: Generated chain sizes of the full run (n = 2 … 64).
DEFAULT_CHAIN_NS: tuple[int, ...] = (2, 3, 4, 6, 8, 16, 32, 64)
#: Generated chain sizes of ``--quick``.
QUICK_CHAIN_NS: tuple[int, ...] = (2, 3, 4, 8, 16, 32, 64)
#: example-robot-data arms: name → joints to lock (every one that loads is measured).
DEFAULT_ARMS: dict[str, tuple[str, ...]] = {
    "ur5": (),
    "ur10": (),
    "panda": ("panda_finger_joint1", "panda_finger_joint2"),
    "z1": (),
    "xarm7": (),
    "so100": (),
}
#: Spring–motor layer given to the example-robot-data arms (they carry none): K [N·m/rad],
#: J [kg·m²], B [N·m·s/rad], the values of the test suite.
ARM_SPRING: dict[str, float] = {"stiffness": 1000.0, "motor_inertia": 0.5, "motor_damping": 1.0}
#: Per-n wall-clock budget [s] of a symbolic derivation (the sweep over n stops at the first n past it).
SYMBOLIC_BUDGET_S = 120.0
#: ``--quick``'s per-n budget [s].
QUICK_SYMBOLIC_BUDGET_S = 5.0
#: Fit range of the growth exponents (inclusive).
FIT_RANGE = (8, 64)
#: Fastest elastic mode [rad/s] of the generated benchmark chains (≪ 1/dt = 10⁴ rad/s, and below
#: the paper's observer bandwidth ω_o = 40 rad/s).
CHAIN_OMEGA_MAX = 15.0


# ----------------------------------------------------------------------------------------------
# configuration and targets


@dataclass
class BenchConfig:
    """What :func:`run_benchmark` measures and how hard.

    Attributes
    ----------
    quick
        The ``--quick`` preset (this dataclass's :meth:`preset` fills the rest).
    chain_ns
        Generated chain sizes.
    chain_kinds
        ``"spatial"`` and/or ``"planar"``; the first is the one the headline exponents use.
    arms
        example-robot-data names → joints to lock.
    symbolic_budget_s
        Per-n budget [s] of ``derive`` + ``lambdify``.
    symbolic_arms
        Also derive the arms symbolically (each within the budget).
    repeats, min_time
        Timing repeats and the minimum duration [s] of one repeat.
    batch
        Samples in the batched numeric call.
    step_target_s
        Wall time [s] a long closed-loop timing run should last (its step count is calibrated
        from a probe run; the short runs are a quarter of it).
    track_duration
        Simulated time [s] of the tracking run.
    track_amplitude
        Reference amplitude [rad] of the tracking run.
    dt
        Control period [s].
    """

    quick: bool = False
    chain_ns: tuple[int, ...] = DEFAULT_CHAIN_NS
    chain_kinds: tuple[str, ...] = ("spatial", "planar")
    arms: dict[str, tuple[str, ...]] = field(default_factory=lambda: dict(DEFAULT_ARMS))
    symbolic_budget_s: float = SYMBOLIC_BUDGET_S
    symbolic_arms: bool = True
    repeats: int = 7
    min_time: float = 0.02
    batch: int = 4096
    step_target_s: float = 0.5
    track_duration: float = 1.0
    track_amplitude: float = 0.1
    dt: float = 1e-4

    @classmethod
    def preset(cls, quick: bool = False, **overrides: Any) -> "BenchConfig":
        """The full run (``quick=False``) or ``--quick`` (< 1 min), with ``overrides`` applied."""
        if quick:
            base = cls(
                quick=True, chain_ns=QUICK_CHAIN_NS, chain_kinds=("spatial",),
                arms={"panda": DEFAULT_ARMS["panda"]}, symbolic_budget_s=QUICK_SYMBOLIC_BUDGET_S,
                symbolic_arms=False, repeats=5, min_time=0.005, batch=1024, step_target_s=0.1,
                track_duration=0.1,
            )
        else:
            base = cls()
        for key, value in overrides.items():
            if value is None:
                continue
            if not hasattr(base, key):
                raise ValueError(f"unknown BenchConfig field {key!r}")
            setattr(base, key, value)
        base.validate()
        return base

    def validate(self) -> None:
        """Raise ``ValueError`` naming the bad field."""
        if not self.chain_ns and not self.arms:
            raise ValueError("nothing to measure: chain_ns and arms are both empty")
        if any(int(n) != n or n < 1 for n in self.chain_ns):
            raise ValueError(f"chain_ns must be integers ≥ 1; got {self.chain_ns}")
        bad = [k for k in self.chain_kinds if k not in KINDS]
        if bad:
            raise ValueError(f"chain_kinds must be among {KINDS}; got {bad}")
        if not self.symbolic_budget_s > 0:
            raise ValueError(f"symbolic_budget_s must be positive [s]; got {self.symbolic_budget_s}")
        if self.repeats < 3:
            raise ValueError(f"repeats must be ≥ 3 (median and spread); got {self.repeats}")
        if self.batch < 64:
            raise ValueError(f"batch must be ≥ 64 (the parallel path); got {self.batch}")
        for name in ("min_time", "step_target_s", "track_duration", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive; got {getattr(self, name)}")


@dataclass
class Target:
    """One robot to measure.

    ``make(gravity)`` builds it: ``gravity=None`` the robot as benchmarked (its own gravity),
    ``gravity=0.0`` the same robot without gravity (the closed-loop hold run).
    """

    name: str
    n: int
    source: str  # "generated" or "example-robot-data"
    kind: str | None
    make: Callable[[float | None], Any]
    info: dict = field(default_factory=dict)


def stress_chain_recipe(n: int, kind: str, omega_max: float = CHAIN_OMEGA_MAX) -> dict:
    """The earlier benchmark chain, kept as a stress case (pass to :func:`flexjoint.chains.generate_urdf`).

    Links 0.3 m, 1 kg whatever ``n`` (the arm gets longer and heavier with ``n``), gravity
    9.81 m/s²; each joint's motor inertia ``J_i = M_ii(0)``, stiffness ``K_i ∝ M_ii(0)`` scaled
    so the fastest elastic mode is ``omega_max`` [rad/s]
    (:func:`flexjoint.chains.spring_mode_stiffness`), ``B_i = 0.1 √(K_i J_i)``. Soft springs
    under a growing arm: from ``n = 8`` the reference needs several times the torque a spring of
    this size can carry, and at ``n = 32, 64`` a tracking run diverges. The benchmark measures
    the chain family (:func:`chain_target`) instead.
    """
    probe = chains.load_chain(n, kind)
    d = np.diag(probe.mass_matrix(np.zeros(n))).copy()
    sized = chains.load_chain(n, kind, stiffness=d, motor_inertia=d)
    K = chains.spring_mode_stiffness(sized, omega_max)
    return {"stiffness": K.tolist(), "motor_inertia": d.tolist(),
            "motor_damping": (0.1 * np.sqrt(K * d)).tolist()}


def chain_target(n: int, kind: str = "spatial") -> Target:
    """The chain family's ``n``-link arm (``"{kind}-chain-{n}"``, :func:`flexjoint.chains.family_parameters`)
    as a :class:`Target`."""
    name = chains.family_name(n, kind)

    def make(gravity: float | None) -> Any:
        return load(name, gravity=gravity)

    return Target(name, n, "generated", kind, make,
                  {"recipe": f"the chain family ({chains.FAMILY_LENGTH:g} m, {chains.FAMILY_MASS:g} kg in n links; "
                             f"J_i = 1/(M(0)^-1)_ii, K_i = ω_*² J_i/2 with ω_* = max(ω_s, max_i √(2κ G_max,i/J_i)), "
                             f"ω_s = {chains.FAMILY_MODE:g} rad/s, κ = {chains.FAMILY_GRAVITY_MARGIN:g}; "
                             "B_i = 0.1 sqrt(K_i J_i))"})


def arm_target(name: str, lock: Sequence[str] = ()) -> Target:
    """An example-robot-data arm with :data:`ARM_SPRING` (raises if it does not load)."""
    def make(gravity: float | None) -> Any:
        return load(name, lock=tuple(lock), gravity=gravity, **ARM_SPRING)

    robot = make(None)
    return Target(name, robot.n, "example-robot-data", None, make,
                  {"lock": list(lock), "spring": dict(ARM_SPRING)})


# ----------------------------------------------------------------------------------------------
# measurement helpers


def _stats(values: Sequence[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(a)),
        "p25": float(np.percentile(a, 25)),
        "p75": float(np.percentile(a, 75)),
        "min": float(a.min()),
        "max": float(a.max()),
        "repeats": int(a.size),
    }


def time_call(fn: Callable[[], Any], *, repeats: int = 7, min_time: float = 0.02,
              per: float = 1.0, warmup: int = 1) -> dict:
    """Time ``fn()``: ``warmup`` untimed calls, then ``repeats`` repeats of ``loops`` calls.

    ``loops`` is calibrated so one repeat lasts at least ``min_time`` [s]. Returns the statistics
    (``median``, ``p25``, ``p75``, ``min``, ``max`` in seconds per call divided by ``per``, e.g.
    the batch size for a per-sample time) plus ``loops``.
    """
    for _ in range(warmup):
        fn()
    loops = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(loops):
            fn()
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time or loops >= 1 << 20:
            break
        loops = max(loops * 2, int(loops * min_time / max(elapsed, 1e-9) * 1.2))
    samples = [elapsed / loops / per]
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        for _ in range(loops):
            fn()
        samples.append((time.perf_counter() - t0) / loops / per)
    out = _stats(samples)
    out["loops"] = loops
    return out


def fit_exponent(n: Sequence[float], cost: Sequence[float | None], *,
                 n_range: tuple[float, float] | None = FIT_RANGE) -> dict | None:
    """Least-squares growth exponent ``p`` in ``cost ≈ c · n^p`` (a line in log-log).

    Parameters
    ----------
    n, cost
        Sizes and costs (``None``/NaN/non-positive costs are skipped).
    n_range
        Inclusive range of ``n`` used; ``None`` uses all.

    Returns
    -------
    dict or None
        ``exponent``, ``prefactor`` (c), ``r2``, ``n`` (the sizes used), ``range``; ``None`` with
        fewer than two distinct sizes.
    """
    pts = []
    for ni, ci in zip(n, cost):
        if ci is None or not np.isfinite(ci) or ci <= 0 or ni <= 0:
            continue
        if n_range is not None and not (n_range[0] <= ni <= n_range[1]):
            continue
        pts.append((float(ni), float(ci)))
    if len({p[0] for p in pts}) < 2:
        return None
    x = np.log([p[0] for p in pts])
    y = np.log([p[1] for p in pts])
    A = np.vstack([x, np.ones_like(x)]).T
    (slope, icpt), *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - (slope * x + icpt)
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss if ss > 0 else 1.0
    return {"exponent": float(slope), "prefactor": float(math.exp(icpt)), "r2": r2,
            "n": [int(p[0]) if p[0].is_integer() else p[0] for p in pts],
            "range": list(n_range) if n_range is not None else None}


def _proc_status() -> dict[str, int] | None:
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return None
    out = {}
    for key in ("VmRSS", "VmHWM"):
        m = re.search(key + r":\s+(\d+)\s*kB", text)
        if m is None:
            return None
        out[key] = int(m.group(1))
    return out


def _reset_peak() -> int | None:
    """Reset the resident-set high-water mark; return the current RSS [kB] (None: unsupported)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return None
    st = _proc_status()
    return None if st is None else st["VmRSS"]


def _peak_increment_mb(rss0_kb: int | None) -> float | None:
    if rss0_kb is None:
        return None
    st = _proc_status()
    return None if st is None else max(0.0, (st["VmHWM"] - rss0_kb) / 1024.0)


def _maxrss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0


# ----------------------------------------------------------------------------------------------
# the three measurements


def _jets(n: int, batch: int | None = None, seed: int = 0, scale: float = 0.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = (5, n) if batch is None else (batch, 5, n)
    return scale * rng.standard_normal(shape)


def bench_numeric(robot: Any, cfg: BenchConfig) -> dict:
    """Numeric flatness map: µs per sample, single call and batched (and the batch's memory)."""
    n = robot.n
    single = _jets(n)
    batch = _jets(n, cfg.batch, seed=1)
    flatness.forward(robot, single)  # compile / load the numba cache
    flatness.forward(robot, batch)
    t_single = time_call(lambda: flatness.forward(robot, single), repeats=cfg.repeats,
                         min_time=cfg.min_time)
    t_batch = time_call(lambda: flatness.forward(robot, batch), repeats=cfg.repeats,
                        min_time=cfg.min_time, per=float(cfg.batch))
    kernel = _kernel_timing(robot, batch, cfg)
    rss0 = _reset_peak()
    flatness.forward(robot, batch)
    peak = _peak_increment_mb(rss0)
    return {
        "numeric_kernel_us_per_sample": None if kernel is None else kernel["median"],
        "numeric_us_per_sample": t_single["median"] * 1e6,
        "numeric_batched_us_per_sample": t_batch["median"] * 1e6,
        "numeric_batch": cfg.batch,
        "numeric_batched_peak_mb": peak,
        "timing_numeric": _scaled(t_single, 1e6, "us per call"),
        "timing_numeric_batched": _scaled(t_batch, 1e6, "us per sample"),
        "timing_numeric_kernel": kernel,
    }


def _kernel_timing(robot: Any, batch: np.ndarray, cfg: BenchConfig) -> dict | None:
    """Compiled serial kernel per sample (no API overhead, one core): the O(n) compute alone.

    Uses ``flatness._forward_serial`` on the validated batch; ``None`` if that private kernel is
    not available (the public-API numbers are the ones that count).
    """
    try:
        n = robot.n
        _, N, qj, d1j, d2a, Kj, Jj, B, sj = flatness._prepare(robot, "jets", batch, (5, n), None, None, None)
        km = robot.kernel_model
        st = time_call(lambda: flatness._forward_serial(km, qj, d1j, d2a, Kj, Jj, B, sj),
                       repeats=cfg.repeats, min_time=cfg.min_time, per=float(N))
    except Exception:  # pragma: no cover - private API drift
        return None
    return _scaled(st, 1e6, "us per sample (serial compiled kernel)")


def _scaled(st: dict, factor: float, unit: str) -> dict:
    out = {k: (v * factor if k in ("median", "p25", "p75", "min", "max", "from_minima") else v)
           for k, v in st.items()}
    out["unit"] = unit
    return out


def _symbolic_child(conn: Any, robot: Any, budget_s: float, repeats: int, min_time: float,
                    batch: int) -> None:
    """Runs in a forked child: derive, lambdify, count, time. Sends ``("partial", dict)`` after
    each stage (so a kill keeps what was measured) and ``("done", dict)`` at the end."""
    out: dict[str, Any] = {}
    try:
        from . import symbolic  # lazy: SymPy (≈0.4 s) only in the forked child that derives

        rss0 = _reset_peak()
        t0 = time.perf_counter()
        try:
            flat = symbolic.derive(robot, budget_s=budget_s)
        except symbolic.DerivationTimeout as exc:
            out.update(status="budget", message=str(exc), symbolic_derive_s=None,
                       elapsed_s=time.perf_counter() - t0)
            out["symbolic_peak_mb"] = _peak_increment_mb(rss0)
            conn.send(("done", out))
            return
        out["symbolic_derive_s"] = time.perf_counter() - t0
        out["aux"] = len(flat.program.defs)
        out["status"] = "derived"
        conn.send(("partial", dict(out)))
        t1 = time.perf_counter()
        evaluator = flat.numeric()
        out["symbolic_lambdify_s"] = time.perf_counter() - t1
        out["status"] = "lambdified"
        conn.send(("partial", dict(out)))
        t2 = time.perf_counter()
        out["symbolic_ops"] = int(flat.operation_count())
        out["symbolic_count_ops_s"] = time.perf_counter() - t2
        conn.send(("partial", dict(out)))
        n = robot.n
        single = _jets(n)
        nb = min(batch, 256)
        many = _jets(n, nb, seed=1)
        ts = time_call(lambda: evaluator(single), repeats=repeats, min_time=min_time)
        tb = time_call(lambda: evaluator(many), repeats=repeats, min_time=min_time, per=float(nb))
        res = evaluator(single)
        out.update(
            status="ok",
            symbolic_us_per_sample=ts["median"] * 1e6,
            symbolic_batched_us_per_sample=tb["median"] * 1e6,
            symbolic_batch=nb,
            timing_symbolic=_scaled(ts, 1e6, "us per call"),
            timing_symbolic_batched=_scaled(tb, 1e6, "us per sample"),
            check_jets=single.tolist(),
            check_tau=np.asarray(res.tau).tolist(),
            check_theta=np.asarray(res.theta).tolist(),
        )
        out["symbolic_peak_mb"] = _peak_increment_mb(rss0)
        conn.send(("done", out))
    except BaseException as exc:  # report, never hang the parent
        out.update(status="error", message=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=5))
        try:
            conn.send(("done", out))
        except Exception:
            pass
    finally:
        conn.close()


_SYMBOLIC_NULL = {
    "symbolic_derive_s": None, "symbolic_lambdify_s": None, "symbolic_ops": None,
    "symbolic_us_per_sample": None, "symbolic_batched_us_per_sample": None,
}


def bench_symbolic(robot: Any, cfg: BenchConfig, *, budget_s: float | None = None) -> dict:
    """Symbolic path in a child process: derivation time, op count, lambdified evaluation time.

    The derivation gets ``budget_s`` (:class:`flexjoint.symbolic.DerivationTimeout` past it);
    the child is killed at ``2 × budget + 30 s`` whatever it is doing. ``symbolic_status``:
    ``"ok"``, ``"over_budget"`` (derived, but ``derive`` + ``lambdify`` took longer than the
    budget; the numbers are kept), ``"budget"`` (not derived within the budget: fields ``None``),
    ``"killed"`` (past the hard limit; whatever stages finished are kept), ``"error"``.
    ``symbolic_max_rel_err`` checks τ and θ against the numeric map.
    """
    budget = float(cfg.symbolic_budget_s if budget_s is None else budget_s)
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    t0 = time.perf_counter()
    proc = ctx.Process(target=_symbolic_child,
                       args=(child, robot, budget, cfg.repeats, cfg.min_time, cfg.batch),
                       daemon=True)
    proc.start()
    child.close()
    hard = 2.0 * budget + 30.0
    msg: dict | None = None
    done = False
    while not done:
        remaining = hard - (time.perf_counter() - t0)
        if remaining <= 0 or not parent.poll(remaining):
            break
        try:
            tag, payload = parent.recv()
        except EOFError:
            break
        msg, done = payload, tag == "done"
    proc.join(5.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    wall = time.perf_counter() - t0
    row = dict(_SYMBOLIC_NULL)
    row["symbolic_budget_s"] = budget
    row["symbolic_wall_s"] = wall
    if not done:
        stage = "nothing" if msg is None else msg.get("status")
        row.update(msg or {})
        row.pop("status", None)
        row["symbolic_status"] = "killed"
        row["symbolic_message"] = (f"child killed after {wall:.1f} s (hard limit {hard:.0f} s; "
                                   f"last stage finished: {stage})")
        if row.get("symbolic_derive_s") is not None and row["symbolic_derive_s"] > budget:
            row["symbolic_status"] = "over_budget"
        return row
    assert msg is not None
    status = msg.pop("status")
    check_jets = msg.pop("check_jets", None)
    check_tau = msg.pop("check_tau", None)
    check_theta = msg.pop("check_theta", None)
    row.update(msg)
    if status == "ok":
        total = row["symbolic_derive_s"] + row["symbolic_lambdify_s"]
        status = "ok" if total <= budget else "over_budget"
        fw = flatness.forward(robot, np.asarray(check_jets))
        err = max(
            float(np.max(np.abs(np.asarray(check_tau) - fw.tau)) / max(1e-300, np.max(np.abs(fw.tau)))),
            float(np.max(np.abs(np.asarray(check_theta) - fw.theta)) / max(1e-300, np.max(np.abs(fw.theta)))),
        )
        row["symbolic_max_rel_err"] = err
    row["symbolic_status"] = status
    return row


def bench_step(target: Target, robot: Any, cfg: BenchConfig) -> dict:
    """Closed-loop cost per control step (hold run, slope of two durations) and a tracking run.

    The hold run uses the paper's law (CSMC, GPIO m = 5) with the gains of
    :func:`flexjoint.design.design` for the robot, checked at ``cfg.dt``: the cost per step does
    not depend on the gains. The tracking run uses the design with model compensation
    (``compensation="model"``, its ω_o, ω_c, λ in ``track_design``). Both are the design's
    defaults (its scenario is the arm scenario, with the URDF's torque limits), not a design for
    the unlimited tracking run itself: without limits R2's start clause has nothing to bound, and
    on the chain family's narrow mode band 0.7 ω_e,min is thousands of rad/s (planar-chain-64:
    ω_c = 3680 rad/s, diverged in the first period).
    """
    n = robot.n
    d = design(robot, dt=cfg.dt)
    dc = design(robot, dt=cfg.dt, compensation="model")

    def run(bot: Any, duration: float, amplitude: float, log_every: int = 10**9,
            dt: float = cfg.dt, gains: Any = d) -> tuple[float, Any]:
        sc = nominal_scenario(bot, amplitude=amplitude, torque_limit=None, duration=duration, dt=dt)
        ctl = gains.controller() if gains is dc else CSMC.from_bandwidth(
            n, omega_c=d.omega_c, omega_o=d.omega_o, m=d.order, lam=d.lam)
        t0 = time.perf_counter()
        res = simulate(bot, ctl, sc, compute_xi=False, progress=False, log_every=log_every)
        return time.perf_counter() - t0, res

    hold = target.make(0.0)
    run(hold, 10 * cfg.dt, 0.0)  # warm-up: numba compile / cache load
    probe_steps = 500
    t_probe, _ = run(hold, probe_steps * cfg.dt, 0.0)
    est = max(t_probe / probe_steps, 1e-7)
    steps_long = int(min(max(cfg.step_target_s / est, 2000), 500_000))
    steps_short = steps_long // 4
    slopes, per_long, shorts, longs = [], [], [], []
    rss0 = _reset_peak()
    for _ in range(cfg.repeats if not cfg.quick else 3):
        ts, rs = run(hold, steps_short * cfg.dt, 0.0)
        tl, rl = run(hold, steps_long * cfg.dt, 0.0)
        if not (rs.ok and rl.ok):  # pragma: no cover - the hold run sits at an equilibrium
            raise RuntimeError(f"{target.name}: the hold run left its equilibrium: {rl.status}")
        slopes.append((tl - ts) / (steps_long - steps_short))
        per_long.append(tl / steps_long)
        shorts.append(ts)
        longs.append(tl)
    peak = _peak_increment_mb(rss0)
    st = _stats(slopes)
    # the minimum of a difference is not robust (one interrupted short run makes it tiny or
    # negative); the slope between the fastest short and the fastest long run is
    st["from_minima"] = (min(longs) - min(shorts)) / (steps_long - steps_short)
    # tracking run: gravity on, sinusoidal reference (nominal scenario), record what happens
    # (at the design's proposed dt where cfg.dt cannot carry the ω_o the modes need)
    dt_track = cfg.dt if dc.dt_ok else float(dc.dt_suggested)
    steps_track = int(round(cfg.track_duration / dt_track))
    wall, res = run(robot, steps_track * dt_track, cfg.track_amplitude, log_every=10, dt=dt_track, gains=dc)
    done = int(res.meta["steps_done"])
    err = np.abs(res.error[np.isfinite(res.error).all(axis=1)]) if res.t.size else np.zeros((0, n))
    return {
        "step_us": st["median"] * 1e6,
        "step_us_per_long_run": float(np.median(per_long)) * 1e6,
        "timing_step": _scaled(st, 1e6, "us per control step"),
        "step_steps": [steps_short, steps_long],
        "step_peak_mb": peak,
        "track_status": res.status,
        "track_steps_done": done,
        "track_steps": steps_track,
        # wall time per step of the tracking run (set-up included; None if under 1000 steps ran)
        "track_us_per_step": wall / done * 1e6 if done >= 1000 else None,
        "track_max_abs_error_rad": float(err.max()) if err.size else None,  # every 10th step
        "track_design": {"omega_o": dc.omega_o, "omega_c": dc.omega_c, "lam": dc.lam, "order": dc.order,
                         "compensation": "model", "dt_ok": dc.dt_ok, "dt_suggested": dc.dt_suggested,
                         "dt_track": dt_track},
        "step_design": {"omega_o": d.omega_o, "omega_c": d.omega_c, "lam": d.lam, "order": d.order},
    }


# ----------------------------------------------------------------------------------------------
# the whole benchmark


def _log(msg: str, verbose: bool) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


def _round(x: Any, digits: int = 4) -> Any:
    if isinstance(x, float):
        if not math.isfinite(x):
            return None
        return float(f"{x:.{digits}g}")
    if isinstance(x, dict):
        return {k: _round(v, digits) for k, v in x.items()}
    if isinstance(x, list):
        return [_round(v, digits) for v in x]
    return x


def run_benchmark(cfg: BenchConfig | None = None, *, command: str | None = None,
                  verbose: bool = True) -> dict:
    """Run the benchmark and return the JSON-ready result.

    Keys: ``machine``, ``versions``, ``command``, ``config``, ``results`` (one row per robot),
    ``symbolic`` (the n-sweep: budget, ``stopped_at`` per chain kind, largest n within budget),
    ``exponents`` (``numeric``, ``numeric_batched``, ``step``, ``symbolic_*`` as numbers: the
    headline fits on the first chain kind over n = 8…64; symbolic over every derived n),
    ``exponent_fits`` (every fit with its range, r² and points), ``ratios`` (symbolic/numeric per
    sample), ``memory_method``, ``wall_time_s``.
    """
    cfg = cfg or BenchConfig.preset()
    cfg.validate()
    t_start = time.perf_counter()
    load_start = _loadavg()
    targets, skipped = _targets(cfg, verbose)
    rows: list[dict] = []
    sym_state: dict[str, dict] = {
        kind: {"stopped_at": None, "largest_within_budget": None, "reason": None}
        for kind in cfg.chain_kinds
    }
    for tgt in targets:
        rows.append(_measure_target(tgt, cfg, sym_state))
        _log(_progress_line(rows[-1]), verbose)
    result = _assemble(cfg, rows, sym_state, skipped, command)
    result["wall_time_s"] = time.perf_counter() - t_start
    result["machine"]["load_average_start"] = load_start
    result["contention_warning"] = _contention_warning(load_start, result["machine"].get("load_average"))
    return _round(result)


def _targets(cfg: BenchConfig, verbose: bool) -> tuple[list[Target], dict[str, str]]:
    """The generated chains (kind by kind, n ascending), then every arm that loads; the arms that
    do not load → why."""
    targets: list[Target] = []
    skipped: dict[str, str] = {}
    for kind in cfg.chain_kinds:
        for n in cfg.chain_ns:
            targets.append(chain_target(int(n), kind))
    for name, lock in cfg.arms.items():
        try:
            targets.append(arm_target(name, lock))
        except Exception as exc:  # every arm that loads is measured; say why one did not
            skipped[name] = f"{type(exc).__name__}: {exc}"
            _log(f"[bench] {name}: does not load ({exc}); skipped", verbose)
    return targets, skipped


def _measure_target(tgt: Target, cfg: BenchConfig, sym_state: dict[str, dict]) -> dict[str, Any]:
    """One result row: numeric map, symbolic map (or why not), their ratios, the closed-loop step,
    peak memory and the row's wall time."""
    t_row = time.perf_counter()
    robot = tgt.make(None)
    row: dict[str, Any] = {"robot": tgt.name, "n": tgt.n, "source": tgt.source, "kind": tgt.kind}
    row.update(bench_numeric(robot, cfg))
    row.update(_symbolic_row(tgt, robot, cfg, sym_state))
    num, sym = row["numeric_us_per_sample"], row.get("symbolic_us_per_sample")
    row["symbolic_over_numeric"] = (sym / num) if sym else None
    symb, numb = row.get("symbolic_batched_us_per_sample"), row["numeric_batched_us_per_sample"]
    row["symbolic_over_numeric_batched"] = (symb / numb) if symb else None
    row.update(bench_step(tgt, robot, cfg))
    row["peak_rss_mb"] = _maxrss_mb()
    row["row_wall_s"] = time.perf_counter() - t_row
    if tgt.info:
        row["info"] = tgt.info
    return row


def _symbolic_row(tgt: Target, robot: Any, cfg: BenchConfig, sym_state: dict[str, dict]) -> dict[str, Any]:
    """The symbolic columns of a row. A generated chain is derived until its kind's sweep first
    fails (budget or error), and skipped after that (``sym_state`` records where it stopped and
    the largest n derived); an arm is derived if ``cfg.symbolic_arms``."""
    if tgt.source == "generated":
        state = sym_state[tgt.kind]  # type: ignore[index]
        if state["stopped_at"] is not None:
            return dict(_SYMBOLIC_NULL, symbolic_status="skipped",
                        symbolic_message=f"sweep stopped at n = {state['stopped_at']}")
        out = bench_symbolic(robot, cfg)
        if out["symbolic_status"] == "ok":
            state["largest_within_budget"] = tgt.n
        else:
            state["stopped_at"] = tgt.n
            state["reason"] = out["symbolic_status"]
        return out
    if cfg.symbolic_arms:
        return bench_symbolic(robot, cfg)
    return dict(_SYMBOLIC_NULL, symbolic_status="not_run",
                symbolic_message="arms are not derived symbolically in this configuration")


def _contention_warning(load_start: list[float] | None, load_end: list[float] | None) -> str | None:
    """A warning when the 1-minute load average says other processes shared the CPUs (the
    benchmark itself accounts for about 1), else ``None``."""
    busy_start = load_start is not None and load_start[0] > 0.8
    busy_end = load_end is not None and load_end[0] > 1.5
    if not (busy_start or busy_end):
        return None
    return (
        f"1-minute load average {load_start[0] if load_start else '?'} before and "
        f"{load_end[0] if load_end else '?'} after the run on {os.cpu_count()} CPUs: other processes "
        "shared the CPUs for part of it, so some medians are inflated (compare each timing's min "
        "and exponents_from_min)"
    )


def _loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (OSError, AttributeError):  # pragma: no cover
        return None


def _progress_line(r: dict) -> str:
    def f(x: Any, fmt: str) -> str:
        return "—" if x is None else format(x, fmt)

    return (f"[bench] {r['robot']:<18} n={r['n']:<3} numeric {r['numeric_us_per_sample']:8.2f} µs, "
            f"batched {r['numeric_batched_us_per_sample']:7.2f} µs/sample, symbolic "
            f"{f(r.get('symbolic_derive_s'), '.2f')} s / {f(r.get('symbolic_us_per_sample'), '.0f')} µs "
            f"({r.get('symbolic_status')}), step {r['step_us']:8.2f} µs, track: {r['track_status'][:40]}"
            f" [{r['row_wall_s']:.1f} s]")


def _assemble(cfg: BenchConfig, rows: list[dict], sym_state: dict, skipped: dict,
              command: str | None) -> dict:
    fits: dict[str, Any] = {}
    for kind in cfg.chain_kinds:
        ch = [r for r in rows if r["kind"] == kind]
        ns = [r["n"] for r in ch]
        for key, field_ in (("numeric", "numeric_us_per_sample"),
                            ("numeric_batched", "numeric_batched_us_per_sample"),
                            ("numeric_kernel", "numeric_kernel_us_per_sample"),
                            ("step", "step_us")):
            fits[f"{key}/{kind}"] = fit_exponent(ns, [r[field_] for r in ch])
        for key, tkey, stat in (("numeric", "timing_numeric", "min"),
                                ("numeric_batched", "timing_numeric_batched", "min"),
                                ("numeric_kernel", "timing_numeric_kernel", "min"),
                                ("step", "timing_step", "from_minima")):
            fits[f"{key}_min/{kind}"] = fit_exponent(ns, [(r.get(tkey) or {}).get(stat) for r in ch])
        derived = [r for r in ch if r.get("symbolic_derive_s") is not None]
        dn = [r["n"] for r in derived]
        for key, field_ in (("symbolic_derive", "symbolic_derive_s"), ("symbolic_ops", "symbolic_ops"),
                            ("symbolic_eval", "symbolic_us_per_sample")):
            fits[f"{key}/{kind}"] = fit_exponent(dn, [r.get(field_) for r in derived], n_range=None)
    head = cfg.chain_kinds[0] if cfg.chain_kinds else None

    def exp(key: str) -> float | None:
        f = fits.get(f"{key}/{head}") if head else None
        return None if f is None else f["exponent"]

    exponents = {k: exp(k) for k in ("numeric", "numeric_batched", "numeric_kernel", "step", "symbolic_derive",
                                     "symbolic_ops", "symbolic_eval")}
    exponents_min = {k: exp(k + "_min") for k in ("numeric", "numeric_batched", "numeric_kernel", "step")}
    ratios = [r["symbolic_over_numeric"] for r in rows if r.get("symbolic_over_numeric") and r["n"] >= 4]
    ratios_b = [r["symbolic_over_numeric_batched"] for r in rows
                if r.get("symbolic_over_numeric_batched") and r["n"] >= 4]
    return {
        "schema": "flexjoint-bench/1",
        "machine": machine_info(),
        "versions": versions(),
        "command": command if command is not None else " ".join(shlex.quote(a) for a in sys.argv),
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "results": rows,
        "skipped_robots": skipped,
        "symbolic": {
            "budget_s": cfg.symbolic_budget_s,
            "budget_covers": "symbolic.derive + lambdify (operation count and evaluation timing excluded)",
            "chains": sym_state,
        },
        "exponents": exponents,
        "exponents_from_min": exponents_min,
        "exponent_fits": fits,
        "exponent_kind": head,
        "ratios": {
            "symbolic_over_numeric_min_n_ge_4": min(ratios) if ratios else None,
            "symbolic_over_numeric_batched_min_n_ge_4": min(ratios_b) if ratios_b else None,
        },
        "memory_method": (
            "peak_rss_mb: resource.getrusage(RUSAGE_SELF).ru_maxrss of the benchmark process after "
            "the row; *_peak_mb: increase of the resident set during the measured call (Linux VmHWM "
            "after clear_refs=5 minus VmRSS before), symbolic in its own forked child"
        ),
        "step_method": (
            "simulate() with CSMC.from_bandwidth(n) at the design's gains (step_design; m = 5), "
            f"dt = {cfg.dt:g} s, RK4, one substep; step_us = median over repeats of "
            "(t_long - t_short) / (steps_long - steps_short) on a hold run (gravity 0, q_r = 0, at rest: "
            "the state stays at the equilibrium); track_* = nominal scenario with gravity, amplitude "
            f"{cfg.track_amplitude:g} rad, no torque limit, {cfg.track_duration:g} s, the design with "
            "model compensation (track_design)"
        ),
    }


# ----------------------------------------------------------------------------------------------
# output


def plot_scaling(data: dict, path: str | os.PathLike[str]) -> Path:
    """Log-log plot of each cost against n (chains as lines, arms as markers) → PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullFormatter

    rows = data["results"]
    kinds = [k for k in dict.fromkeys(r["kind"] for r in rows) if k]
    arms = [r for r in rows if r["source"] != "generated"]
    panels = [
        ("numeric_us_per_sample", "numeric map, single [µs/sample]"),
        ("numeric_batched_us_per_sample", "numeric map, batched [µs/sample]"),
        ("numeric_kernel_us_per_sample", "numeric kernel only (serial, compiled) [µs/sample]"),
        ("symbolic_us_per_sample", "lambdified symbolic, single [µs/sample]"),
        ("step_us", "closed-loop step (GPIO + CSMC, RK4) [µs]"),
        ("symbolic_derive_s", "symbolic derivation [s]"),
        ("symbolic_ops", "symbolic operation count (after CSE)"),
    ]
    fig, axes = plt.subplots(2, 4, figsize=(18, 8.5))
    fits = data.get("exponent_fits", {})
    fit_key = {"numeric_us_per_sample": "numeric", "numeric_batched_us_per_sample": "numeric_batched",
               "numeric_kernel_us_per_sample": "numeric_kernel",
               "step_us": "step", "symbolic_derive_s": "symbolic_derive", "symbolic_ops": "symbolic_ops",
               "symbolic_us_per_sample": "symbolic_eval"}
    axes.ravel()[-1].axis("off")
    for ax, (key, title) in zip(axes.ravel(), panels):
        for kind, style in zip(kinds, ("o-", "s--")):
            pts = [(r["n"], r[key]) for r in rows if r["kind"] == kind and r.get(key)]
            if pts:
                f = fits.get(f"{fit_key[key]}/{kind}")
                label = kind + (f" (slope {f['exponent']:.2f})" if f else "")
                ax.plot(*zip(*pts), style, label=f"{label} chain")
                if f:
                    x = np.array([min(f["n"]), max(f["n"])], float)
                    ax.plot(x, f["prefactor"] * x ** f["exponent"], ":", color="gray")
        apts = [(r["n"], r[key], r["robot"]) for r in arms if r.get(key)]
        if apts:
            ax.plot([p[0] for p in apts], [p[1] for p in apts], "k^", label="example-robot-data")
            for x, y, name in apts:
                ax.annotate(name, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        if key == "symbolic_derive_s":
            b = data.get("symbolic", {}).get("budget_s")
            if b:
                ax.axhline(b, color="r", lw=0.8, ls="--", label=f"budget {b:g} s")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ticks = sorted({r["n"] for r in rows})
        ax.set_xlim(min(ticks) / 1.15, max(ticks) * 1.15)
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.xaxis.set_major_formatter(FixedFormatter([str(t) for t in ticks]))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.tick_params(axis="x", labelsize=7)
        ax.set_xlabel("n (joints)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    m = data.get("machine", {})
    fig.suptitle(f"flexjoint scaling — {m.get('cpu_model', m.get('machine', ''))}, "
                 f"{m.get('cpus_usable', '?')} cores", fontsize=11)
    fig.tight_layout()
    try:
        with atomic_open(path) as fh:
            fig.savefig(fh, format="png", dpi=110)
    finally:
        plt.close(fig)
    return Path(path)


def _fmt(x: Any, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def markdown_table(data: dict) -> str:
    """The results as a Markdown table (one row per robot)."""
    head = ("| robot | n | numeric µs | batched µs/sample | sym. derive s | sym. ops | sym. µs | "
            f"sym./num. | step µs | tracking run ({data['config']['track_duration']:g} s) |")
    lines = [head, "|" + "---|" * 10]
    for r in data["results"]:
        track = "finished" if r["track_status"] == "ok" else "diverged" + (
            f" at {r['track_steps_done'] * data['config']['dt']:.3g} s")
        if r["track_status"] == "ok" and r.get("track_max_abs_error_rad") is not None:
            track += f", max abs(e) {r['track_max_abs_error_rad']:.2g} rad"
        sym_status = r.get("symbolic_status")
        derive = _fmt(r.get("symbolic_derive_s"), ".3g")
        if sym_status == "killed" and r.get("symbolic_derive_s") is not None:
            derive += " (then killed)"
        elif sym_status in ("budget", "killed"):
            derive = f"> {data['symbolic']['budget_s']:g} (budget)"
        elif sym_status == "over_budget":
            derive += " (over budget)"
        elif sym_status in ("skipped", "not_run"):
            derive = "not run"
        lines.append(
            f"| {r['robot']} | {r['n']} | {_fmt(r['numeric_us_per_sample'], '.3g')} | "
            f"{_fmt(r['numeric_batched_us_per_sample'], '.3g')} | {derive} | "
            f"{_fmt(r.get('symbolic_ops'), 'd')} | {_fmt(r.get('symbolic_us_per_sample'), '.4g')} | "
            f"{_fmt(r.get('symbolic_over_numeric'), '.0f')} | {_fmt(r['step_us'], '.3g')} | {track} |"
        )
    return "\n".join(lines)


def summary_lines(data: dict) -> list[str]:
    """Headline numbers: exponents, panda, ratio, symbolic stop, run time."""
    ex = data["exponents"]
    kind = data.get("exponent_kind")
    out = [
        f"exponents ({kind} chains, n = 8…64): numeric {_fmt(ex['numeric'], '.2f')}, "
        f"numeric batched {_fmt(ex['numeric_batched'], '.2f')}, step {_fmt(ex['step'], '.2f')}; "
        f"symbolic (all derived n): derive {_fmt(ex['symbolic_derive'], '.2f')}, ops "
        f"{_fmt(ex['symbolic_ops'], '.2f')}, eval {_fmt(ex['symbolic_eval'], '.2f')}",
    ]
    for r in data["results"]:
        if r["robot"] == "panda":
            out.append(f"panda (n = {r['n']}, fingers locked): numeric {r['numeric_us_per_sample']:.3g} µs "
                       f"single, {r['numeric_batched_us_per_sample']:.3g} µs/sample batched "
                       f"({data['machine'].get('cpus_usable')} cores)")
    rat = data["ratios"]
    out.append(f"symbolic / numeric per sample, n ≥ 4: at least {_fmt(rat['symbolic_over_numeric_min_n_ge_4'], '.0f')}× "
               f"single, {_fmt(rat['symbolic_over_numeric_batched_min_n_ge_4'], '.0f')}× batched")
    for kind_, st in data["symbolic"]["chains"].items():
        out.append(f"symbolic ({kind_} chains, budget {data['symbolic']['budget_s']:g} s): largest n within "
                   f"budget {st['largest_within_budget']}, stopped at n = {st['stopped_at']} ({st['reason']})")
    out.append(f"wall time {data['wall_time_s']:.1f} s")
    if data.get("contention_warning"):
        out.append("WARNING: " + data["contention_warning"])
    return out
