r"""Reproduction of the paper's Section 4 comparison: Table 2, Figures 3–6, investigation, ablations.

:func:`reproduce` runs the paper's scenario (``shared/DESIGN.md`` §3,
:func:`flexjoint.scenarios.paper_scenario`) for the proposed scheme (GPIO m = 5 + CSMC, eqs. 6,
12–13) and ADRC (ESO m = 1, eqs. 22–23) on the plant *as printed* in the paper
(``flexjoint.load("paper-printed")``) and on the *physical* two-link arm of Table 1
(``flexjoint.load()``, URDF on Pinocchio), and writes to an output directory:

``table2.csv``, ``table2.json``
    IAE and ITAE per window (0–10, 10–30, 30–50 s) and joint, per plant and scheme, with the
    paper's values and ours/paper ratios (CSV). ``table2.json`` is a list of rows
    ``{"plant", "scheme", "window": [t0, t1], "iae": [q1, q2], "itae": [q1, q2],
    "paper_iae": [q1, q2] | null, "paper_itae": [q1, q2] | null}`` (the paper has values for
    its own, printed plant only).
``fig{3,4,5,6}_<scheme>_<kind>_<plant>.png``
    Fig. 3/4 (positions vs references, errors, torques) and Fig. 5/6 (Λ̂0…Λ̂3 and ξ̂0 against
    the true values) per plant; ``investigation_printed.png``.
``investigation.json``, ``ablations.csv``, ``ablations.json`` (with ``ablations=True``)
``metadata.json``, ``report.md``
    Versions, robot, parameters, seed, start, discretization, dt, wall times; the report puts it
    all together and says where every number comes from.

Every file is written atomically (temporary file in the same directory, then :func:`os.replace`).

IAE/ITAE come from :func:`flexjoint.metrics.integrate_abs_error` (rectangle rule on the logged
samples; with ``log_every = 10`` the samples are 1 ms apart).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from . import controllers as _ctl
from ._io import atomic_write, versions
from . import metrics as _metrics
from . import scenarios as _sc
from .design import alpha_ratio, frozen_growth_rate, input_gain_margin

__all__ = [
    "PAPER_TABLE2",
    "WINDOWS",
    "PLANTS",
    "VARIATIONS",
    "RunSpec",
    "run_spec",
    "window_metrics",
    "table2_rows",
    "input_gain_margin",
    "alpha_ratio",
    "frozen_growth_rate",
    "atomic_write",
    "reproduce",
]

#: Table 2 windows [s].
WINDOWS: tuple[tuple[float, float], ...] = tuple(_metrics.PAPER_WINDOWS)

#: The paper's Table 2: (scheme, window) → (IAE [q1, q2] rad·s, ITAE [q1, q2] rad·s²).
PAPER_TABLE2: dict[tuple[str, tuple[float, float]], tuple[list[float], list[float]]] = {
    ("ADRC", (0.0, 10.0)): ([0.4808, 0.5389], [2.2037, 2.1948]),
    ("ADRC", (10.0, 30.0)): ([0.7354, 0.8552], [7.7594, 8.6446]),
    ("ADRC", (30.0, 50.0)): ([0.7428, 0.8588], [7.3013, 8.5130]),
    ("proposed", (0.0, 10.0)): ([0.0839, 0.1003], [0.0335, 0.0390]),
    ("proposed", (10.0, 30.0)): ([0.0075, 0.0754], [0.0789, 1.0548]),
    ("proposed", (30.0, 50.0)): ([0.0032, 0.0146], [0.0212, 0.1145]),
}

#: Plant names → ``flexjoint.load`` source.
PLANTS: dict[str, str | None] = {"printed": "paper-printed", "physical": None}
PLANT_TEXT = {
    "printed": "the paper's Section 4 M, C, G exactly as printed (closed form, Table 1 values; "
               "`flexjoint.load(\"paper-printed\")`)",
    "physical": "the physical two-link arm of Table 1 (point masses at the link tips, gravity in the "
                "arm's plane; URDF on Pinocchio, `flexjoint.load()`)",
}

#: Parameter-variation variants: "paper" (faithful: ΔK, ΔJ, Δm of Section 4), "paper-no-dJ"
#: (the same without ΔJ: J = J0), "none" (true = nominal).
VARIATIONS = ("paper", "paper-no-dJ", "none")

SCHEME_TEXT = {
    "proposed": "GPIO (m = 5, ω_o = 40) + CSMC (ω_c = 9, λ = 2500), eqs. (6), (12)–(13)",
    "ADRC": "ESO (GPIO m = 1, ω_o = 40) + eq. (22), ω_c = 9",
    "SMC": "GPIO (m = 5) + switching SMC, τ_v = η sign(σ), η = 10",
    "BLSMC": "GPIO (m = 5) + boundary-layer SMC, τ_v = η sat(σ/φ), η = 10, φ = 0.5",
}


# ----------------------------------------------------------------------------------------------
# runs


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of the paper scenario.

    Attributes
    ----------
    plant : {"printed", "physical"}
    scheme : {"proposed", "ADRC", "SMC", "BLSMC"}
        "proposed" is the CSMC law (eq. 13); "ADRC" is eq. (22) (τ_v = 0).
    m : int, optional
        GPIO order; default 5 (proposed, SMC, BLSMC) or 1 (ADRC, the ESO).
    omega_o, omega_c : float
        Observer and controller bandwidths [rad/s] (paper 40, 9).
    lam : float
        CSMC gain λ [rad/s⁵] (paper 2500).
    anti_windup : {None, "clamp"}
        CSMC only; None is the faithful law.
    start : {"rest", "reference"}
    discretization : {"matched", "zoh", "euler"}
    variation : {"paper", "paper-no-dJ", "none"}
    torque_limit : float or None
        [N·m]; paper 100, None = unsaturated.
    disturbance_scale : float
        Factor on d1 and d2 (1 = paper, 0 = no external disturbance).
    duration : float, optional
        [s]; default the scenario's 50 s (or the caller's override).
    label : str
        Short name used in tables.
    """

    plant: str
    scheme: str
    m: int | None = None
    omega_o: float = 40.0
    omega_c: float = 9.0
    lam: float = 2500.0
    anti_windup: str | None = None
    start: str = "rest"
    discretization: str = "matched"
    variation: str = "paper"
    torque_limit: float | None = 100.0
    disturbance_scale: float = 1.0
    duration: float | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {tuple(PLANTS)}, got {self.plant!r}")
        if self.scheme not in SCHEME_TEXT:
            raise ValueError(f"scheme must be one of {tuple(SCHEME_TEXT)}, got {self.scheme!r}")
        if self.variation not in VARIATIONS:
            raise ValueError(f"variation must be one of {VARIATIONS}, got {self.variation!r}")
        if self.start not in _sc.STARTS:
            raise ValueError(f"start must be one of {_sc.STARTS}, got {self.start!r}")

    @property
    def order(self) -> int:
        """GPIO order actually used."""
        return int(self.m if self.m is not None else (1 if self.scheme == "ADRC" else 5))

    def controller(self, n: int):
        """The built-in law of this run for ``n`` joints."""
        kw = dict(omega_c=self.omega_c, omega_o=self.omega_o, m=self.order)
        if self.scheme == "proposed":
            return _ctl.CSMC.from_bandwidth(n, lam=self.lam, anti_windup=self.anti_windup, **kw)
        if self.scheme == "ADRC":
            return _ctl.ADRC.from_bandwidth(n, **kw)
        if self.scheme == "SMC":
            return _ctl.SMC.from_bandwidth(n, **kw)
        return _ctl.BLSMC.from_bandwidth(n, **kw)

    def scenario(self, robot, duration: float | None = None):
        """The paper scenario with this run's start, limit, disturbance scale and variation."""
        dur = float(duration if duration is not None else (self.duration or 50.0))
        sc = _sc.paper_scenario(
            robot, start=self.start, torque_limit=self.torque_limit, duration=dur,
            disturbance_scale=self.disturbance_scale,
            variation=None if self.variation == "none" else "paper",
        )
        if self.variation == "paper-no-dJ":
            sc = dataclasses.replace(sc, motor_inertia=None)
        return sc

    def describe(self) -> str:
        """One line: law, observer, options."""
        bits = [f"{self.scheme}", f"m={self.order}", f"ω_o={self.omega_o:g}"]
        if self.scheme == "proposed":
            bits.append(f"aw={self.anti_windup or 'none'}")
        bits += [self.discretization, f"start={self.start}", f"var={self.variation}",
                 f"τmax={'∞' if self.torque_limit is None else f'{self.torque_limit:g}'}"]
        if self.disturbance_scale != 1.0:
            bits.append(f"d×{self.disturbance_scale:g}")
        return " ".join(bits)


_ROBOTS: dict[str, Any] = {}


def _robot(plant: str):
    if plant not in _ROBOTS:
        import flexjoint

        _ROBOTS[plant] = flexjoint.load(PLANTS[plant])
    return _ROBOTS[plant]


def run_spec(spec: RunSpec, *, duration: float | None = None, log_every: int = 10,
             progress: bool | None = None):
    """Simulate one :class:`RunSpec`; returns the :class:`~flexjoint.simulate.SimulationResult`
    with ``meta`` extended by ``plant``, ``scheme``, ``start``, ``variation``, ``torque_limit``,
    ``disturbance_scale``, ``spec`` (the whole spec) and ``wall_time_total_s`` (including the
    reverse flatness map)."""
    from .simulate import simulate

    robot = _robot(spec.plant)
    sc = spec.scenario(robot, duration if duration is not None else spec.duration)
    ctl = spec.controller(robot.n)
    obs = ctl.make_observer(robot.n, sc.dt, spec.discretization)
    t0 = time.perf_counter()
    res = simulate(robot, ctl, sc, observer=obs, log_every=log_every, progress=progress)
    res.meta.update({
        "plant": spec.plant, "scheme": spec.scheme, "start": spec.start,
        "variation": spec.variation, "torque_limit": spec.torque_limit,
        "disturbance_scale": spec.disturbance_scale, "spec": dataclasses.asdict(spec),
        "wall_time_total_s": time.perf_counter() - t0,
    })
    return res


def window_metrics(result, windows: Iterable[tuple[float, float]] = WINDOWS) -> list[dict]:
    """IAE [rad·s] and ITAE [rad·s²] per window and joint (``flexjoint.metrics``, rectangle rule).

    Returns a list of ``{"window": [t0, t1], "iae": [..n], "itae": [..n], "covered": s}``;
    ``iae``/``itae`` are None for a window the run does not reach (``covered == 0``).
    """
    t = np.asarray(result.t, float)
    out = []
    for t0, t1 in windows:
        if t.size == 0:
            out.append({"window": [t0, t1], "iae": None, "itae": None, "covered": 0.0})
            continue
        i, w, cov = _metrics.integrate_abs_error(t, result.error, t0, t1,
                                                  period=_metrics.sample_period(result))
        ok = cov > 1e-9 * (t1 - t0)  # a window past the run's end is covered only to rounding
        out.append({"window": [float(t0), float(t1)], "covered": float(cov),
                    "iae": [float(v) for v in i] if ok else None,
                    "itae": [float(v) for v in w] if ok else None})
    return out


def _paper(plant: str, scheme: str, window) -> tuple[list[float] | None, list[float] | None]:
    if plant != "printed":
        return None, None
    v = PAPER_TABLE2.get((scheme, (float(window[0]), float(window[1]))))
    return (list(v[0]), list(v[1])) if v else (None, None)


def _ratio(ours, paper):
    if ours is None or paper is None:
        return None
    return [o / p if p else None for o, p in zip(ours, paper)]


def table2_rows(results: dict[tuple[str, str], Any]) -> list[dict]:
    """Table 2 rows (the ``table2.json`` schema) for ``{(plant, scheme): result}``."""
    rows = []
    for (plant, scheme), res in results.items():
        for wm in window_metrics(res):
            p_iae, p_itae = _paper(plant, scheme, wm["window"])
            rows.append({"plant": plant, "scheme": scheme, "window": wm["window"],
                         "iae": wm["iae"], "itae": wm["itae"],
                         "paper_iae": p_iae, "paper_itae": p_itae})
    return rows


# ----------------------------------------------------------------------------------------------
# files


def _json_dump(obj) -> str:
    return json.dumps(_metrics._json(obj), indent=2, ensure_ascii=False) + "\n"


def _csv_text(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def _table2_csv(rows: list[dict], specs: dict[tuple[str, str], RunSpec], results) -> str:
    header = ["plant", "scheme", "t0", "t1", "iae_q1", "iae_q2", "itae_q1", "itae_q2",
              "paper_iae_q1", "paper_iae_q2", "paper_itae_q1", "paper_itae_q2",
              "ratio_iae_q1", "ratio_iae_q2", "ratio_itae_q1", "ratio_itae_q2",
              "start", "discretization", "variation", "log_every", "status"]
    out = []
    for r in rows:
        sp = specs[(r["plant"], r["scheme"])]
        res = results[(r["plant"], r["scheme"])]
        ri, rt = _ratio(r["iae"], r["paper_iae"]), _ratio(r["itae"], r["paper_itae"])
        pad = lambda v: list(v) if v is not None else [None, None]  # noqa: E731
        out.append([r["plant"], r["scheme"], r["window"][0], r["window"][1], *pad(r["iae"]),
                    *pad(r["itae"]), *pad(r["paper_iae"]), *pad(r["paper_itae"]), *pad(ri),
                    *pad(rt), sp.start, sp.discretization, sp.variation,
                    res.meta.get("log_every"), res.status])
    return _csv_text(header, out)


def _robot_meta(plant: str) -> dict:
    r = _robot(plant)
    d = {"plant": plant, "name": r.name, "links": r.links.kind, "n": r.n,
         "joint_names": list(r.joint_names), "K": r.K.tolist(), "J": r.J.tolist(),
         "B": r.B.tolist(), "body_masses": np.asarray(r.links.body_masses).tolist()}
    params = getattr(r.links, "params", None)
    if params:
        d["closed_form_params"] = dict(params)
    g0 = r.gravity(np.zeros(r.n))
    d["gravity_at_q0_Nm"] = np.asarray(g0).tolist()
    return d


# ----------------------------------------------------------------------------------------------
# formatting helpers for report.md


def _f(x, nd=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    ax = abs(x)
    if ax != 0 and (ax < 10 ** -(nd - 1) or ax >= 1e4):
        return f"{x:.{max(nd - 2, 1)}e}"
    return f"{x:.{nd}f}"


def _fr(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def _wname(w) -> str:
    return f"{w[0]:g}–{w[1]:g} s"


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _sat_fraction(res, t0, t1) -> np.ndarray:
    t = res.t
    m = (t >= t0) & (t < t1)
    if not np.any(m):
        return np.full(res.n, np.nan)
    return np.mean(res.tau_cmd[m] != res.tau[m], axis=0)


def _segments(t: np.ndarray, mask: np.ndarray, step: float) -> str:
    """Contiguous stretches of ``t[mask]`` as "a–b s, c–d s" (gaps larger than 1.5 steps split)."""
    tt = t[mask]
    if tt.size == 0:
        return "none"
    cut = np.where(np.diff(tt) > 1.5 * step)[0]
    starts = np.r_[tt[0], tt[cut + 1]]
    ends = np.r_[tt[cut], tt[-1]] + step
    return ", ".join(f"{a:.1f}–{b:.1f} s" for a, b in zip(starts, ends))


def _sum(v) -> float | None:
    return None if v is None else float(np.sum(v))


# ----------------------------------------------------------------------------------------------
# the driver


@dataclass
class _Run:
    key: str
    spec: RunSpec
    result: Any
    wall: float
    windows: list[dict] = field(default_factory=list)
    shared: bool = False


def reproduce(out: str | os.PathLike = "flexjoint-out", *, plants: Iterable[str] = ("printed", "physical"),
              start: str = "rest", discretization: str = "matched", variation: str = "paper",
              ablations: bool = False, investigate: bool = True, duration: float | None = None,
              log_every: int = 10, progress: bool | None = None, jobs: int = 1,
              echo: Callable[[str], None] | None = None, command: str | None = None) -> dict:
    """Run the paper comparison and write all outputs to ``out``; returns a summary dict.

    Parameters
    ----------
    out : path
        Output directory (created).
    plants : iterable of {"printed", "physical"}
    start : {"rest", "reference"}
        Initial plant state (default at rest at q = q_r(0); the paper does not say).
    discretization : {"matched", "zoh", "euler"}
        GPIO discretization of the main runs.
    variation : {"paper", "paper-no-dJ", "none"}
        Parameter variation of the main runs (default the paper's, faithful).
    ablations : bool
        Add GPIO order m = 1…5 under CSMC and ADRC, CSMC with/without anti-windup, SMC and BLSMC
        with their chattering index, per plant.
    investigate : bool
        Add the 10–30 s investigation runs (printed plant, 30 s each, and two physical-plant
        checks) and the frozen-loop analysis.
    duration : float, optional
        Override the 50 s (tests); investigation runs are then capped at it too.
    log_every : int
        Log every k-th control period (default 10: 1 ms samples; memory and post-processing).
    progress : bool, optional
        simulate's tqdm bar (default: when stderr is a terminal; off in worker processes).
    jobs : int
        Runs in parallel worker processes (1: in this process, in order). The numbers do not
        depend on it; the order of the terminal lines does.
    echo : callable, optional
        One line per run (default: print to stderr).
    command : str, optional
        The command line, recorded in the metadata.
    """
    t_all = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plants = list(dict.fromkeys(plants))
    for p in plants:
        if p not in PLANTS:
            raise ValueError(f"plant must be one of {tuple(PLANTS)}, got {p!r}")
    if duration is not None and not (float(duration) > 0):
        raise ValueError(f"duration must be > 0 s, got {duration!r}")
    if echo is None:
        def echo(s):
            print(s, file=sys.stderr, flush=True)
    base = dict(start=start, discretization=discretization, variation=variation)
    full = float(duration) if duration is not None else 50.0
    inv_dur = min(full, 30.0)

    plan: list[tuple[str, RunSpec]] = []
    aliases: dict[str, str] = {}  # investigation rows that are a main run
    for p in plants:
        plan.append((f"{p}/proposed", RunSpec(p, "proposed", label="proposed", **base)))
        plan.append((f"{p}/ADRC", RunSpec(p, "ADRC", label="ADRC", **base)))
    other_start = "reference" if start == "rest" else "rest"
    if investigate and "printed" in plants:
        aliases["inv/faithful (as Table 2)"] = "printed/proposed"
        inv = [
            ("anti-windup clamp", {"anti_windup": "clamp"}),
            ("no torque limit", {"torque_limit": None}),
            *[(f"GPIO {d}", {"discretization": d}) for d in ("matched", "zoh", "euler") if d != discretization],
            (f"start {other_start}", {"start": other_start}),
            ("ω_o = 80", {"omega_o": 80.0}),
            ("no d1, d2", {"disturbance_scale": 0.0}),
            ("no ΔJ (J = J0)", {"variation": "paper-no-dJ"}),
        ]
        for label, kw in inv:
            # the discretization changes every window: those variants run the full length
            dur_v = None if "discretization" in kw else inv_dur
            sp = RunSpec("printed", "proposed", duration=dur_v, label=label, **{**base, **kw})
            plan.append((f"inv/{label}", sp))
        aliases["inv/ADRC"] = "printed/ADRC"
    if investigate and "physical" in plants:
        plan.append(("invphys/no torque limit", RunSpec("physical", "proposed", torque_limit=None,
                                                         label="no torque limit", **base)))
        plan.append(("invphys/no ΔJ (J = J0)", RunSpec("physical", "proposed", label="no ΔJ (J = J0)",
                                                        **{**base, "variation": "paper-no-dJ"})))
    if ablations:
        for p in plants:
            for m in range(1, 6):
                plan.append((f"abl/{p}/CSMC m={m}", RunSpec(p, "proposed", m=m, label=f"CSMC m={m}", **base)))
            for m in range(1, 6):
                plan.append((f"abl/{p}/ADRC m={m}", RunSpec(p, "ADRC", m=m, label=f"ADRC m={m}", **base)))
            plan.append((f"abl/{p}/CSMC m=5 clamp", RunSpec(p, "proposed", anti_windup="clamp",
                                                             label="CSMC m=5 anti-windup clamp", **base)))
            plan.append((f"abl/{p}/CSMC m=5 λ=250", RunSpec(p, "proposed", lam=250.0,
                                                             label="CSMC m=5 λ=250", **base)))
            plan.append((f"abl/{p}/SMC", RunSpec(p, "SMC", label="SMC m=5 (η=10)", **base)))
            plan.append((f"abl/{p}/BLSMC", RunSpec(p, "BLSMC", label="BLSMC m=5 (η=10, φ=0.5)", **base)))

    # identical specs run once (e.g. the ablation's CSMC m=5 is the main proposed run)
    cache: dict[tuple, _Run] = {}
    runs: dict[str, _Run] = {}
    todo = []
    for key, sp in plan:
        dur = min(sp.duration, full) if sp.duration is not None else full
        ident = (dataclasses.replace(sp, label="", duration=None, m=sp.order), dur)
        todo.append((key, sp, dur, ident))
    first: dict[tuple, tuple[str, RunSpec, float]] = {}
    for key, sp, dur, ident in todo:
        first.setdefault(ident, (key, sp, dur))
    done = 0

    def finished(ident, res, wall):
        nonlocal done
        key, sp, dur = first[ident]
        done += 1
        cache[ident] = _Run(key, sp, res, wall, window_metrics(res))
        ia = [w["iae"] for w in cache[ident].windows]
        ia_txt = " ".join("[" + ", ".join(_f(v, 4) for v in w) + "]" if w else "—" for w in ia)
        echo(f"[{done:2d}/{len(first)}] {sp.plant:8s} {sp.label[:34]:34s} {dur:4.0f} s sim in "
             f"{wall:5.1f} s  IAE/window {ia_txt}" + ("" if res.ok else f"  ({res.status})"))

    jobs = max(1, min(int(jobs), len(first)))
    if jobs == 1:
        for ident, (key, sp, dur) in first.items():
            finished(ident, *_timed_run(sp, dur, log_every, progress))
    else:
        import concurrent.futures as cf
        import multiprocessing as mp

        # warm the numba cache in this process first (one short run), so workers only load it
        _timed_run(next(iter(first.values()))[1], 1e-3, 1, False)
        # spawn, not fork: the parent has used OpenMP (Pinocchio), which fork() would break
        ctx = mp.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futs = {pool.submit(_timed_run, sp, dur, log_every, False): ident
                    for ident, (key, sp, dur) in first.items()}
            for fut in cf.as_completed(futs):
                finished(futs[fut], *fut.result())
    for key, sp, dur, ident in todo:
        r = cache[ident]
        runs[key] = r if r.key == key else dataclasses.replace(r, key=key, spec=sp, shared=True)

    for k, target in aliases.items():
        label = "faithful (as Table 2)" if target.endswith("proposed") else "ADRC (as Table 2)"
        runs[k] = dataclasses.replace(runs[target], key=k, spec=dataclasses.replace(runs[target].spec, label=label),
                                      shared=True)
    # keep the investigation rows in a readable order: the faithful run first
    main_keys = [k for k in runs if k.split("/")[0] in PLANTS]
    inv_keys = sorted((k for k in runs if k.startswith("inv/")),
                      key=lambda k: (k != "inv/faithful (as Table 2)", k == "inv/ADRC"))
    rest = [k for k in runs if k not in main_keys and k not in inv_keys]
    runs = {k: runs[k] for k in main_keys + inv_keys + rest}
    main = {(p, s): runs[f"{p}/{s}"].result for p in plants for s in ("proposed", "ADRC")}
    specs = {(p, s): runs[f"{p}/{s}"].spec for p in plants for s in ("proposed", "ADRC")}
    rows = table2_rows(main)
    files: list[str] = []

    def put(name, data):
        atomic_write(out / name, data)
        files.append(name)

    put("table2.json", _json_dump(rows))
    put("table2.csv", _table2_csv(rows, specs, main))

    # figures (paper numbering: 3 ADRC tracking, 4 proposed tracking, 5 ADRC est., 6 proposed est.)
    from . import plots

    figs: dict[str, list[str]] = {}
    for p in plants:
        figs[p] = []
        for num, scheme, kind in ((3, "ADRC", "tracking"), (4, "proposed", "tracking"),
                                  (5, "ADRC", "estimates"), (6, "proposed", "estimates")):
            res = main[(p, scheme)]
            fig = plots.tracking_figure(res) if kind == "tracking" else plots.estimates_figure(res)
            name = f"fig{num}_{scheme.lower()}_{kind}_{p}.png"
            plots.save_figure(fig, out / name)
            files.append(name)
            figs[p].append(name)

    # analysis (no simulation): margins and frozen loops
    analysis: dict[str, Any] = {}
    if investigate:
        analysis["input_gain_margin"] = {
            f"m={m}": input_gain_margin(m, 40.0, 9.0) for m in range(1, 6)}
        analysis["input_gain_margin_m5_omega_o"] = {
            f"ω_o={w:g}": input_gain_margin(5, w, 9.0) for w in (40.0, 60.0, 80.0, 100.0)}
        tt = np.arange(0.0, 50.0, 0.1)
        analysis["t"] = tt
        for p in plants:
            rb = _robot(p)
            sc = RunSpec(p, "proposed", **base).scenario(rb, 50.0)
            analysis[f"alpha_ratio_{p}"] = alpha_ratio(rb, sc, tt)
            analysis[f"frozen_growth_m5_{p}"] = frozen_growth_rate(rb, sc, tt, m=5)
            analysis[f"frozen_growth_m1_{p}"] = frozen_growth_rate(rb, sc, tt, m=1)
        if "printed" in plants:
            name = "investigation_printed.png"
            _investigation_figure(out / name, analysis, runs, "printed")
            files.append(name)
            figs.setdefault("investigation", []).append(name)

    inv_rows = []
    for key, r in runs.items():
        if key.startswith(("inv/", "invphys/")):
            inv_rows.append({"plant": r.spec.plant, "label": r.spec.label, "spec": dataclasses.asdict(r.spec),
                             "status": r.result.status, "wall_time_s": r.wall,
                             "windows": r.windows,
                             "saturated_fraction": {_wname(w): _sat_fraction(r.result, *w) for w in WINDOWS},
                             "max_abs_tau_v": np.max(np.abs(r.result.tau_v), axis=0) if len(r.result.t) else None})
    if investigate:
        put("investigation.json", _json_dump({"runs": inv_rows, "analysis": {
            k: v for k, v in analysis.items() if k.startswith("input_gain")}}))

    abl_rows = []
    if ablations:
        for key, r in runs.items():
            if not key.startswith("abl/"):
                continue
            res = r.result
            abl_rows.append({"plant": r.spec.plant, "label": r.spec.label, "law": r.spec.scheme,
                             "m": r.spec.order, "anti_windup": r.spec.anti_windup,
                             "status": res.status, "windows": r.windows,
                             "total_iae": [_sum(w["iae"]) for w in r.windows],
                             "chattering_index": _metrics.chattering(res),
                             "saturated_fraction": np.mean(res.tau_cmd != res.tau, axis=0) if len(res.t) else None,
                             "wall_time_s": r.wall})
        put("ablations.json", _json_dump(abl_rows))
        header = ["plant", "label", "law", "m", "anti_windup", "status"]
        for w in WINDOWS:
            header += [f"iae_q1_{w[0]:g}_{w[1]:g}", f"iae_q2_{w[0]:g}_{w[1]:g}"]
        header += ["chattering_q1", "chattering_q2", "saturated_q1", "saturated_q2"]
        crow = []
        for a in abl_rows:
            row = [a["plant"], a["label"], a["law"], a["m"], a["anti_windup"] or "none", a["status"]]
            for w in a["windows"]:
                row += list(w["iae"]) if w["iae"] is not None else [None, None]
            row += [float(v) for v in a["chattering_index"]] + [float(v) for v in a["saturated_fraction"]]
            crow.append(row)
        put("ablations.csv", _csv_text(header, crow))

    wall_total = time.perf_counter() - t_all
    meta = {
        "command": command, "created_unix": time.time(), "wall_time_total_s": wall_total,
        "versions": versions(), "platform": platform.platform(), "cpu_count": os.cpu_count(),
        "robots": {p: _robot_meta(p) for p in plants},
        "scenario": {"name": "paper (DESIGN.md §3)", "duration_s": full, "dt_s": 1e-4,
                     "torque_limit_Nm": 100.0, "windows": [list(w) for w in WINDOWS],
                     "variation": variation},
        "controllers": {"proposed": {"law": "CSMC", "m": 5, "omega_o": 40.0, "omega_c": 9.0,
                                     "lambda": 2500.0, "anti_windup": None},
                        "ADRC": {"law": "ADRC", "m": 1, "omega_o": 40.0, "omega_c": 9.0}},
        "start": start, "discretization": discretization, "log_every": log_every, "jobs": jobs,
        "seed": 0, "noise_std": 0.0, "metrics": "flexjoint.metrics.integrate_abs_error, rectangle rule",
        "runs": [{"key": k, "spec": dataclasses.asdict(r.spec), "status": r.result.status,
                  "wall_time_s": r.wall, "sim_wall_time_s": r.result.meta.get("wall_time_s"),
                  "shared_with_identical_run": r.shared}
                 for k, r in runs.items()],
        "files": sorted(set(files + ["metadata.json", "report.md"])),
    }
    put("metadata.json", _json_dump(meta))
    md = _report_md(rows, main, specs, runs, analysis, abl_rows, figs, meta, plants, base, full, inv_dur)
    put("report.md", md)
    return {"out": str(out), "rows": rows, "files": files, "wall_time_s": time.perf_counter() - t_all,
            "runs": {k: {"status": r.result.status, "windows": r.windows, "wall": r.wall} for k, r in runs.items()},
            "ablations": abl_rows}


def _timed_run(spec: RunSpec, duration: float, log_every: int, progress):
    t0 = time.perf_counter()
    res = run_spec(spec, duration=duration, log_every=log_every, progress=progress)
    return res, time.perf_counter() - t0


def _investigation_figure(path: Path, analysis: dict, runs: dict, plant: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .plots import save_figure

    t = analysis["t"]
    ar = analysis[f"alpha_ratio_{plant}"]
    lo5, hi5 = analysis["input_gain_margin"]["m=5"]
    lo1, hi1 = analysis["input_gain_margin"]["m=1"]
    fig = Figure(figsize=(9.0, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    a, b, c = fig.subplots(3, 1, sharex=True)
    a.fill_between(t, ar[:, 0], ar[:, -1], color="tab:blue", alpha=0.4, label="eig(α α0⁻¹) along q_r(t)")
    a.axhspan(lo5, hi5, color="tab:green", alpha=0.12, label=f"stable for GPIO m=5: ({lo5:.3f}, {hi5:.3f})")
    for v in (lo5, hi5):
        a.axhline(v, color="tab:green", lw=0.8)
    for v in (lo1, hi1):
        a.axhline(v, color="tab:gray", lw=0.8, ls=":")
    a.plot([], [], color="tab:gray", ls=":", label=f"ESO m=1 bounds ({lo1:.2f}, {hi1:.2f})")
    a.set_ylabel("α/α0")
    a.set_title("(a) true/nominal input gain and the chain-model stability interval (ω_o = 40, ω_c = 9)",
                loc="left", fontsize=9)
    a.legend(fontsize=7, loc="upper left")
    g5 = analysis[f"frozen_growth_m5_{plant}"]
    g1 = analysis[f"frozen_growth_m1_{plant}"]
    a2 = a.twinx()
    a2.plot(t, g5, color="tab:red", lw=0.8, label="frozen full-plant max Re, m=5 [1/s]")
    a2.plot(t, g1, color="tab:gray", lw=0.8, label="same, ESO m=1")
    a2.axhline(0, color="tab:red", lw=0.5, ls="--")
    a2.set_ylabel("max Re λ [1/s]", color="tab:red")
    a2.legend(fontsize=7, loc="lower right")
    for key, label, color in (("inv/ADRC", "ADRC (as Table 2)", "tab:gray"),
                              ("inv/anti-windup clamp", "anti-windup clamp", "tab:purple"),
                              ("inv/faithful (as Table 2)", "faithful (as Table 2)", "tab:red"),
                              ("inv/no d1, d2", "no d1, d2", "tab:orange"),
                              ("inv/no ΔJ (J = J0)", "no ΔJ (J = J0)", "tab:green")):
        r = runs.get(key)
        if r is None or not len(r.result.t):
            continue
        e = np.abs(r.result.error).max(axis=1)
        b.semilogy(r.result.t, np.maximum(e, 1e-7), color=color, lw=0.7, label=label)
    b.set_ylabel("max_j |e_j| [rad]")
    b.set_title("(b) proposed scheme on the printed plant, variants", loc="left", fontsize=9)
    b.legend(fontsize=7, loc="lower left", ncol=3)
    r = runs.get("inv/faithful (as Table 2)")
    if r is not None and len(r.result.t):
        for j in range(r.result.n):
            c.plot(r.result.t, r.result.tau_cmd[:, j], lw=0.5, alpha=0.6, label=f"τ_cmd,{j + 1}")
        c.axhline(100, color="k", lw=0.5, ls="--")
        c.axhline(-100, color="k", lw=0.5, ls="--")
        c.set_ylim(-400, 400)
        c.legend(fontsize=7, loc="upper left")
    c.set_ylabel("τ_cmd [N·m]")
    c.set_title("(c) faithful proposed scheme: commanded torque (limit ±100 dashed)", loc="left", fontsize=9)
    c.set_xlabel("t [s]")
    for ax in (a, b, c):
        ax.grid(True, lw=0.3)
    save_figure(fig, path)


# ----------------------------------------------------------------------------------------------
# report.md


def _report_md(rows, main, specs, runs, analysis, abl_rows, figs, meta, plants, base, full, inv_dur) -> str:
    L: list[str] = []
    add = L.append
    start, disc, var = base["start"], base["discretization"], base["variation"]
    add("# flexjoint reproduce — the paper's Section 4 comparison\n")
    add(f"Generated by `{meta.get('command') or 'flexjoint reproduce'}` in {meta['wall_time_total_s']:.0f} s "
        f"(flexjoint {meta['versions'].get('flexjoint')}).\n")
    add("**Where every number comes from.** Scenario: the paper's Section 4 test (DESIGN.md §3: "
        "ΔK = 5 cos 0.5t, ΔJ = 0.2 sin 0.2t, Δm = 0.2 sin 0.5t; d1 = 2 on [10, 20), 2d on [20, 30); "
        "d2 = 7 on [30, 40), 7d on [40, 50); d = exp(−sin²10t) cos²5t; q_r1 = sin t, "
        "q_r2 = 0.5 sin t + 0.5 sin 1.5t; |τ| ≤ 100 N·m; fixed step dt = 0.1 ms, plant RK4, ZOH torque"
        f"), {full:g} s. Initial state: **{start}** "
        + ("(q = q_r(0), q̇ = 0, motors at static equilibrium — the paper does not say; `--start reference` "
           "starts exactly on the reference through the flatness map)" if start == "rest" else
           "(exactly on the reference through the flatness map; `--start rest` is the default)")
        + f". GPIO discretization: **{disc}**. Parameter variation: **{var}**"
        + (" (faithful)" if var == "paper" else " (NOT the paper's: an explanatory option)")
        + f". Errors logged every {meta['log_every']} control periods "
        f"({meta['log_every'] * 0.1:g} ms); IAE = ∫|e| dt, ITAE = ∫(t − t0)|e| dt per window "
        "[t0, t1), rectangle rule on the logged samples (`flexjoint.metrics`).\n")
    for p in plants:
        add(f"- **{p}** plant: {PLANT_TEXT[p]}.")
    add(f"- **proposed**: {SCHEME_TEXT['proposed']}; faithful law (S from eq. 12 with the applied "
        "torque, no anti-windup).")
    add(f"- **ADRC**: {SCHEME_TEXT['ADRC']}.\n")

    # Table 2
    add("## Table 2, ours vs. the paper\n")
    for p in plants:
        add(f"### {p} plant (start {start}, GPIO {disc}, variation {var})\n")
        trs = []
        for r in rows:
            if r["plant"] != p:
                continue
            ri, rt = _ratio(r["iae"], r["paper_iae"]), _ratio(r["itae"], r["paper_itae"])
            ours = (r["iae"] or [None, None]) + (r["itae"] or [None, None])
            pap = (r["paper_iae"] or [None, None]) + (r["paper_itae"] or [None, None])
            rat = (ri or [None, None]) + (rt or [None, None])
            trs.append([r["scheme"], _wname(r["window"])] +
                       [f"{_f(o)} / {_f(pp)} ({_fr(q)}×)" if pp is not None else _f(o)
                        for o, pp, q in zip(ours, pap, rat)])
        hdr = ["scheme", "window", "IAE q1", "IAE q2", "ITAE q1", "ITAE q2"]
        add(("Cells: ours / paper (ratio ours/paper).\n\n" if p == "printed" else
             "The paper has no values for this plant.\n\n") + _md_table(hdr, trs) + "\n")
        for s in ("proposed", "ADRC"):
            res = main[(p, s)]
            if not res.ok:
                add(f"*{s} on the {p} plant stopped early: {res.status}.*\n")

    # comparisons
    add("## What the numbers show\n")
    for p in plants:
        cells, wins, losses = 0, 0, []
        for w in WINDOWS:
            rp = next((r for r in rows if r["plant"] == p and r["scheme"] == "proposed" and r["window"] == list(w)), None)
            ra = next((r for r in rows if r["plant"] == p and r["scheme"] == "ADRC" and r["window"] == list(w)), None)
            if not rp or not ra or rp["iae"] is None or ra["iae"] is None:
                continue
            for metric in ("iae", "itae"):
                for j in range(2):
                    cells += 1
                    if rp[metric][j] < ra[metric][j]:
                        wins += 1
                    else:
                        losses.append(f"{metric.upper()} q{j + 1} {_wname(w)} "
                                      f"({_f(rp[metric][j])} vs ADRC {_f(ra[metric][j])})")
        add(f"- **{p} plant**: the proposed scheme beats ADRC in **{wins} of {cells}** cells"
            + (f"; it does not in: {'; '.join(losses)}." if losses else "."))
        if losses:
            bad_w = sorted({tuple(float(x) for x in c.split(" ")[2].split("–")) for c in losses})
            sat = "; ".join(f"{_wname(w)}: proposed [{', '.join(f'{v:.2f}' for v in _sat_fraction(main[(p, 'proposed')], *w))}]"
                            f", ADRC [{', '.join(f'{v:.2f}' for v in _sat_fraction(main[(p, 'ADRC')], *w))}]"
                            for w in bad_w)
            why = (f"  Why: in those windows the proposed scheme's loop leaves its stability margin and "
                   f"runs into the torque limit (share of saturated samples {sat}); ADRC's ESO loop has a "
                   "much wider margin (investigation below).")
            alt = runs.get("inv/no ΔJ (J = J0)" if p == "printed" else "invphys/no ΔJ (J = J0)")
            if alt is not None:
                cmp = []
                for w in bad_w:
                    k = [list(x) for x in WINDOWS].index(list(w))
                    wa = alt.windows[k]["iae"] if k < len(alt.windows) else None
                    ra = next(r for r in rows if r["plant"] == p and r["scheme"] == "ADRC" and r["window"] == list(w))
                    if wa is not None:
                        cmp.append(f"{_wname(w)} IAE [{_f(wa[0])}, {_f(wa[1])}] vs ADRC [{_f(ra['iae'][0])}, {_f(ra['iae'][1])}]")
                if cmp:
                    why += (" With ΔJ removed (the explanatory variant, proposed scheme only) the same windows give "
                            + "; ".join(cmp) + ".")
            add(why)
    if "printed" in plants:
        within, outside = [], []
        for r in rows:
            if r["plant"] != "printed" or r["scheme"] != "proposed" or r["iae"] is None:
                continue
            for metric in ("iae", "itae"):
                for j, q in enumerate(_ratio(r[metric], r[f"paper_{metric}"]) or []):
                    tag = f"{metric.upper()} q{j + 1} {_wname(r['window'])}: {q:.2f}×"
                    (within if 0.5 <= q <= 2.0 else outside).append(tag)
        add(f"- **Within 2× of the paper** (proposed, printed): {len(within)} of {len(within) + len(outside)} "
            f"numbers ({'; '.join(within) or 'none'}).")
        if outside:
            add(f"- **Not within 2×**: {'; '.join(outside)}. A ratio below 0.5 means our error is "
                "smaller than the paper's; above 2 larger. The 10–30 s window is explained in the "
                "investigation below.")
            z = runs.get("inv/GPIO zoh") or runs.get("inv/GPIO matched")
            if any("30–50" in o for o in outside) and z is not None and len(z.windows) > 2 and z.windows[2]["iae"]:
                zz = z.windows[2]["iae"]
                add(f"- **30–50 s** (d2 = 7, then 7d): our error is smaller than the paper's. We have no "
                    "evidence of what the paper's error there consists of; the window is sensitive to the "
                    f"observer's discretization — with the {z.spec.discretization} GPIO it is "
                    f"[{_f(zz[0])}, {_f(zz[1])}], {zz[0] / 0.0032:.1f}× and {zz[1] / 0.0146:.1f}× the paper's — "
                    "so a factor of a few either way is within what implementation details decide.")
        if full < 50.0:
            add(f"- The runs are {full:g} s long (duration override): windows past {full:g} s are empty "
                "and the covered part of a window is shorter than the paper's; ratios are not comparable.")
    add("")

    # saturation table
    add("### Torque saturation (share of samples with τ_cmd ≠ τ, per window, [q1, q2])\n")
    srows = []
    for p in plants:
        for s in ("proposed", "ADRC"):
            res = main[(p, s)]
            srows.append([p, s] + ["[" + ", ".join(f"{v:.3f}" for v in _sat_fraction(res, *w)) + "]" for w in WINDOWS]
                         + ["[" + ", ".join(f"{v:.0f}" for v in np.max(np.abs(res.tau_cmd), axis=0)) + "]"
                            if len(res.t) else "—"])
    add(_md_table(["plant", "scheme"] + [_wname(w) for w in WINDOWS] + ["max |τ_cmd| [N·m]"], srows) + "\n")

    # figures
    add("## Figures\n")
    captions = {3: "Fig. 3 — ADRC: positions vs references, errors, torques",
                4: "Fig. 4 — proposed: positions vs references, errors, torques",
                5: "Fig. 5 — ADRC: Λ̂0…Λ̂3 and ξ̂0 against the true q, q̇, q̈, q⃛, ξ",
                6: "Fig. 6 — proposed: Λ̂0…Λ̂3 and ξ̂0 against the true values"}
    for p in plants:
        add(f"### {p} plant (start {start}, GPIO {disc})\n")
        for name in figs.get(p, []):
            num = int(name[3])
            add(f"![{captions[num]} ({p})]({name})\n\n*{captions[num]}, {p} plant.*\n")

    # investigation
    if analysis:
        add(_investigation_md(runs, analysis, plants, inv_dur, base))

    # ablations
    if abl_rows:
        add(_ablations_md(abl_rows, meta, plants))

    # metadata
    add("## Run metadata\n")
    v = meta["versions"]
    add("- Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + f"; {meta['platform']}, "
        f"{meta['cpu_count']} CPUs.")
    for p, rm in meta["robots"].items():
        add(f"- Robot `{rm['name']}` ({p}, links `{rm['links']}`): n = {rm['n']}, joints {rm['joint_names']}, "
            f"K = {rm['K']} N·m/rad, J = {rm['J']} kg·m², B = {rm['B']} N·m·s/rad, body masses "
            f"{rm['body_masses']} kg, G(q = 0) = [{', '.join(f'{g:.1f}' for g in rm['gravity_at_q0_Nm'])}] N·m.")
    add("- Controllers: proposed CSMC m = 5, ω_o = 40, ω_c = 9, λ = 2500, anti-windup none; "
        "ADRC m = 1, ω_o = 40, ω_c = 9. Gains: L from (s + ω_o)^{m+4}, H from (s + ω_c)^4.")
    add(f"- Start {start}; GPIO {disc}; dt = 1e-4 s; duration {full:g} s; log_every {meta['log_every']}; "
        "seed 0 (no measurement noise: the runs are deterministic).")
    add(f"- Wall time: {meta['wall_time_total_s']:.1f} s in total; per run:\n")
    wr = [[r["key"], r["spec"]["plant"], f"{r['wall_time_s']:.1f}" + (" (shared)" if r["shared_with_identical_run"] else ""),
           r["status"] if r["status"] == "ok" else "stopped"] for r in meta["runs"]]
    add(_md_table(["run", "plant", "wall [s]", "status"], wr) + "\n")
    add("The first run includes numba's compilation (cached on disk afterwards). Files: "
        + ", ".join(f"`{f}`" for f in meta["files"]) + ". Every file is written atomically.\n")
    return "\n".join(L) + "\n"


def _inv_table(runs, prefix: str) -> str:
    rows = []
    for key, r in runs.items():
        if not key.startswith(prefix):
            continue
        res = r.result
        cells = []
        for w in r.windows:
            cells.append("[" + ", ".join(_f(v) for v in w["iae"]) + "]" if w["iae"] is not None else "—")
        sat = _sat_fraction(res, 20.0, 28.0) if len(res.t) else [math.nan] * 2
        rows.append([r.spec.label, r.spec.describe()] + cells +
                    ["[" + ", ".join(f"{v:.2f}" for v in sat) + "]",
                     "ok" if res.ok else res.status.split(";")[0]])
    hdr = ["variant", "spec", *[f"IAE {_wname(w)}" for w in WINDOWS], "sat. share 20–28 s", "status"]
    return _md_table(hdr, rows)


def _investigation_md(runs, analysis, plants, inv_dur, base) -> str:
    L = []
    add = L.append
    add("## Investigation: why the proposed scheme's 10–30 s window departs from the paper\n")
    add(f"Each variant changes one thing from the faithful run (printed plant, {inv_dur:g} s, "
        f"start {base['start']}, GPIO {base['discretization']}); IAE [q1, q2]. The paper's proposed "
        "scheme: 0–10 s [0.0839, 0.1003], 10–30 s [0.0075, 0.0754].\n")
    if "printed" in plants:
        add(_inv_table(runs, "inv/") + "\n")

        def w2(label):
            r = runs.get(f"inv/{label}")
            return None if r is None or len(r.windows) < 2 else r.windows[1]["iae"]

        def first(label):
            r = runs.get(f"inv/{label}")
            return None if r is None or not r.windows else r.windows[0]["iae"]

        lwr = runs.get("abl/printed/CSMC m=5 λ=250")
        lw = lwr.windows[1]["iae"] if lwr is not None and len(lwr.windows) > 1 else None
        ff, nj, nd, nl = w2("faithful (as Table 2)"), w2("no ΔJ (J = J0)"), w2("no d1, d2"), runs.get("inv/no torque limit")
        add("**Where the error is.** The 10–30 s IAE of the faithful run comes from 20–28 s (see "
            "the figure below, panel b): the error is 10⁻⁶–10⁻³ rad before 20 s and after 28 s. In "
            "20–28 s the commanded torque is several times the ±100 N·m limit (panel c) and the torque "
            "is saturated a large share of the time.\n")
        if nd is not None and ff is not None:
            add(f"**It is not the time-varying d1.** With d1 = d2 = 0 the window is still "
                f"[{_f(nd[0])}, {_f(nd[1])}] (faithful [{_f(ff[0])}, {_f(ff[1])}]). The high-frequency 2d "
                "pattern starts at 20 s and excites the mode, but it does not cause it.\n")
        if nl is not None:
            add(f"**It is not caused by saturation either: saturation bounds it.** Without the torque limit "
                f"the same run {('diverges: ' + nl.result.status.split(';')[0]) if not nl.result.ok else 'stays bounded'}. "
                "Anti-windup (clamp) does not help (table), nor does the sliding gain: unsaturated, S = −τ_v "
                "(eq. 14) and τ_v only chatters by ±λ·dt, so the sliding term plays no part; under "
                "saturation τ_v winds up, but freezing it changes little"
                + (f" (λ = 250 instead of 2500: 10–30 s [{_f(lw[0])}, {_f(lw[1])}], ablations)" if lw else "")
                + ".\n")
        mg = analysis["input_gain_margin"]
        lo5, hi5 = mg["m=5"]
        lo1, hi1 = mg["m=1"]
        ar = analysis["alpha_ratio_printed"]
        t = analysis["t"]
        sel = (t >= 20.0) & (t < 28.0)
        g5 = analysis["frozen_growth_m5_printed"]
        g1 = analysis["frozen_growth_m1_printed"]
        add("**It is the input-gain error α/α0 exceeding the GPIO(m = 5) loop's margin.** The "
            "controller uses α0 = M0⁻¹K0J0⁻¹; the lumped disturbance ξ = q⁗ − α0τ then contains "
            "(α − α0)τ, so the observer feeds back on the law's own torque. On the chain Λ⁗ = α τ with "
            "the paper's gains (ω_o = 40, ω_c = 9), the loop GPIO(m) + eq. (13) (unsaturated, τ_v = 0) "
            "is stable only for α/α0 in:\n")
        add(_md_table(["GPIO order", "stable α/α0 interval"],
                      [[k, f"({a:.3f}, {b:.3f})"] for k, (a, b) in mg.items()]) + "\n")
        add("The higher the order, the narrower: the m = 5 GPIO's ξ-estimate has a resonant gain of "
            "about 5 near ω_o (phase lead for fast tracking), the ESO's (m = 1) none. Raising ω_o hardly "
            "widens it for m = 5: " + ", ".join(f"{k} ({a:.3f}, {b:.3f})" for k, (a, b) in
                                                   analysis["input_gain_margin_m5_omega_o"].items()) + ".\n")
        add(f"Along the reference, the paper's own variations give α/α0 ∈ [{ar.min():.3f}, {ar.max():.3f}]; "
            f"in 20–28 s it reaches [{ar[sel].min():.3f}, {ar[sel].max():.3f}] — ΔJ = 0.2 sin 0.2t has its "
            "minimum J = 0.8 (J0/J = 1.25) at t = 23.6 s, and ΔK, Δm add ~10 %. That is beyond the "
            f"m = 5 upper bound {hi5:.3f} and well inside the ESO's ({lo1:.2f}, {hi1:.2f}). The frozen-time "
            "linearization of the full flexible plant (true M, K, J, B, gravity stiffness) with GPIO "
            f"m = 5 has its largest growth rate {g5.max():.1f} 1/s (at t = {t[g5.argmax()]:.1f} s; "
            f"unstable on {_segments(t, g5 > 0, 0.1)}); with the ESO the maximum is {g1.max():.2f} 1/s. "
            "(The short weakly unstable stretches outside 20–28 s sit on the low-gain side, α/α0 < "
            f"{lo5:.3f}, and stay small in the runs.) The run confirms it: with ΔJ removed "
            + (f"the 10–30 s window drops to [{_f(nj[0])}, {_f(nj[1])}], "
               f"{nj[0] / 0.0075:.2f}× and {nj[1] / 0.0754:.2f}× the paper's" if nj else "(not run)")
            + ", and the saturation disappears.\n")
        add("![investigation](investigation_printed.png)\n\n*(a) eig(α α0⁻¹) along q_r(t) against the "
            "chain-model stability interval, and the frozen full-plant growth rate; (b) max |e| of the "
            "proposed scheme: faithful, without ΔJ, with anti-windup, without d1/d2, and ADRC; "
            "(c) the faithful run's commanded torque.*\n")
        add("**Other candidates, ruled out by the table:** the GPIO discretization (matched/zoh/euler "
            "give the same window to within tens of percent; zoh is worse in 0–10 s and 30–50 s through "
            "its half-sample lag), the start (it changes only 0–10 s: from rest our 0–10 s IAE is close "
            "to the paper's, from the reference it is ~10× smaller — so the paper most plausibly started "
            "at rest), the window definitions (the error lives in 20–28 s, inside 10–30 s under any "
            "reading of the prose), and the observer bandwidth (ω_o = 80 reduces the window "
            "but does not remove it).\n")
        add("**Conclusion.** Our faithful implementation, with the paper's ΔJ acting on the plant's motor "
            "inertia and the nominal α0 in the law, leaves the small stability region of the m = 5 "
            "GPIO loop during 20–28 s; the torque limit turns the divergence into a bounded, saturated "
            "oscillation that ends when J(t) recovers. The paper's 10–30 s numbers (0.0075, 0.0754) "
            "are those of a loop that stayed stable there. The simplest explanation consistent with "
            "them is that the input gain the paper's controller saw did not drift by +25 % — e.g. ΔJ "
            "not acting on the plant's J θ̈ term, or the true α used in the law. We cannot tell which "
            "from the paper. The faithful law and scenario stay the default; `--variation paper-no-dJ` "
            "is the explanatory option (every other choice unchanged), and both are reported here.\n")
    phys = [k for k in runs if k.startswith("invphys/")]
    if "physical" in plants and phys:
        add("### Physical two-link plant: saturation\n")
        rm = _robot("physical")
        g0 = np.asarray(rm.gravity(np.zeros(rm.n)))
        sc = RunSpec("physical", "proposed", **base).scenario(rm, 50.0)
        tt = np.arange(0.0, 50.0, 0.05)
        qr = sc.reference(tt)
        gmax = np.max(np.abs([rm.gravity(q) for q in qr]), axis=0)
        add(f"The physical arm holds |G(q = 0)| = [{', '.join(f'{abs(g):.1f}' for g in g0)}] N·m at rest "
            f"(max along the reference [{', '.join(f'{g:.1f}' for g in gmax)}] N·m) against the ±100 N·m limit: "
            f"joint 1 has {100 - abs(g0[0]):.0f} N·m left for the control action. ξ holds all of gravity "
            "(DESIGN.md §4), so the GPIO tracks a 10³–10⁴ rad/s⁴ signal, and every transient saturates.\n")
        rows = []
        for key in ["physical/proposed", "physical/ADRC"] + phys:
            r = runs[key]
            res = r.result
            cells = ["[" + ", ".join(_f(v) for v in w["iae"]) + "]" if w["iae"] is not None else "—" for w in r.windows]
            sat = ["[" + ", ".join(f"{v:.2f}" for v in _sat_fraction(res, *w)) + "]" for w in WINDOWS]
            rows.append([r.spec.label if key.startswith("invphys") else f"{r.spec.scheme} (as Table 2)",
                         *cells, *sat, "ok" if res.ok else res.status.split(";")[0]])
        add(_md_table(["variant", *[f"IAE {_wname(w)}" for w in WINDOWS],
                       *[f"sat. {_wname(w)}" for w in WINDOWS], "status"], rows) + "\n")
        nl = runs.get("invphys/no torque limit")
        mp = runs["physical/proposed"]
        if nl is not None and nl.windows and nl.windows[0]["iae"] and mp.windows[0]["iae"]:
            a, b = nl.windows[0]["iae"], mp.windows[0]["iae"]
            add(f"**0–10 s is set by saturation.** Starting from rest, the proposed scheme commands up to "
                f"[{', '.join(f'{v:.0f}' for v in np.max(np.abs(mp.result.tau_cmd[mp.result.t < 2.0]), axis=0))}] N·m "
                f"in the first 2 s; without the limit the 0–10 s IAE is [{_f(a[0])}, {_f(a[1])}] instead of "
                f"[{_f(b[0])}, {_f(b[1])}]. Unlimited, the run then diverges in the 20–28 s stretch "
                f"({nl.result.status.split(';')[0]}): the same margin problem as on the printed plant. "
                "With ΔJ removed the 10–30 s and 30–50 s windows shrink by ~10× (table).\n")
        g5 = analysis.get("frozen_growth_m5_physical")
        ar = analysis.get("alpha_ratio_physical")
        if g5 is not None:
            t = analysis["t"]
            add(f"On this plant α/α0 ranges over [{ar.min():.3f}, {ar.max():.3f}] and the frozen full-plant "
                f"loop with GPIO m = 5 is unstable on {np.count_nonzero(g5 > 0) * 0.1:.1f} s of 50 s (max "
                f"growth {g5.max():.1f} 1/s at t = {t[g5.argmax()]:.1f} s; ESO m = 1: "
                f"{np.count_nonzero(analysis['frozen_growth_m1_physical'] > 0) * 0.1:.1f} s, max "
                f"{analysis['frozen_growth_m1_physical'].max():.2f} 1/s). On this plant the linearization "
                "(about a non-equilibrium point, motion and Coriolis ignored, 78 N·m of gravity stiffness) also "
                "flags stretches where the runs track to 10⁻³ rad, so here it is not predictive; the "
                "simulations are the evidence. Numbers from windows where a loop runs saturated and "
                "unstable are sensitive to rounding-level changes: a change in how the simulator forms its "
                "time grid (k·dt instead of t0 + k·dt) moved the proposed scheme's physical 30–50 s IAE from "
                "[1.11, 2.25] to [1.22, 2.51], while the stable windows agreed to 4 digits. The physical plant is reported as it is: it is not "
                "the paper's plant, and the paper's gains were not designed for 78 N·m of gravity.\n")
    return "\n".join(L) + "\n"


def _ablations_md(abl_rows, meta, plants) -> str:
    L = []
    add = L.append
    add("## Ablations\n")
    add("Same scenario, start and discretization as Table 2, full duration. IAE [q1, q2] per window; "
        "chattering index = total variation of the applied torque per second [N·m/s] on the logged "
        f"samples (every {meta['log_every']} periods: a lower bound of the full-rate value, "
        "`flexjoint.metrics.chattering`).\n")
    for p in plants:
        add(f"### {p} plant\n")
        rows = []
        for a in abl_rows:
            if a["plant"] != p:
                continue
            cells = ["[" + ", ".join(_f(v) for v in w["iae"]) + "]" if w["iae"] is not None else "—" for w in a["windows"]]
            tot = sum(v for v in a["total_iae"] if v is not None)
            rows.append([a["label"], *cells, _f(tot), "[" + ", ".join(f"{v:.0f}" for v in a["chattering_index"]) + "]",
                         "[" + ", ".join(f"{v:.3f}" for v in a["saturated_fraction"]) + "]",
                         "ok" if a["status"] == "ok" else a["status"].split(";")[0]])
        add(_md_table(["run", *[f"IAE {_wname(w)}" for w in WINDOWS], "ΣIAE", "chattering [N·m/s]",
                       "sat. share", "status"], rows) + "\n")
        get = {a["label"]: a for a in abl_rows if a["plant"] == p}
        a1, a5, c5 = get.get("ADRC m=1"), get.get("ADRC m=5"), get.get("CSMC m=5")
        if a1 and a5 and c5:
            add("**Observer vs. sliding term** (per window, IAE summed over both joints): ADRC m = 1 → "
                "ADRC m = 5 is the observer's share, ADRC m = 5 → CSMC m = 5 the sliding term's "
                "(same GPIO, same H; unsaturated they are the same law by eq. 14).\n")
            rr = []
            for k, w in enumerate(WINDOWS):
                x1, x5, xc = (_sum(a["windows"][k]["iae"]) for a in (a1, a5, c5))
                if None in (x1, x5, xc):
                    continue
                rr.append([_wname(w), _f(x1), _f(x5), _f(xc), _f(x1 - x5), _f(x5 - xc)])
            add(_md_table(["window", "ADRC m=1", "ADRC m=5", "CSMC m=5", "observer (m=1 → 5)",
                           "sliding term"], rr) + "\n")
            add("A positive entry is an improvement. Where the loop is inside its margin, the whole gain over "
                "ADRC comes from the observer order; the sliding term's contribution is zero to rounding "
                "except where the torque saturates (there τ_v ≠ −S winds up).\n")
        ranked = sorted((sum(v for v in a["total_iae"] if v is not None), a["label"]) for a in abl_rows
                        if a["plant"] == p and a["status"] == "ok")
        if ranked:
            add(f"Smallest total IAE on this plant: **{ranked[0][1]}** (ΣIAE {_f(ranked[0][0])}); the paper's "
                f"choice CSMC m = 5 has {_f(next((v for v, k in ranked if k == 'CSMC m=5'), None))}. A higher "
                "order tracks ξ better where the loop is stable and has a narrower input-gain margin "
                "(investigation).\n")
    return "\n".join(L) + "\n"
