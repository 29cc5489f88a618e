r"""The paper's Section 4 comparison as a plan: :func:`reproduce_plan` (which runs), then
:func:`compute` (run them, plus the frozen-time analysis) → a :class:`Reproduction`, the result
object the renderers of :mod:`flexjoint.report` read.

Runs (every one a :class:`~flexjoint.experiments.case.Case`; a variant differs from its main
run in the fields it names, and is found by its case, never by a string key):

- main: per plant ("printed", "physical") the proposed scheme (GPIO m = 5 + CSMC, eqs. 6,
  12–13) and ADRC (ESO m = 1, eq. 22), the paper's gains, Section 4 scenario — Table 2;
- investigation (printed plant, the first 30 s unless a variant changes every window): the
  proposed scheme with anti-windup, without the torque limit, other GPIO discretizations, the
  other start, ω_o = 80, without d1/d2, without ΔJ; and two physical-plant checks (no torque
  limit, no ΔJ);
- ablations: GPIO order m = 1…5 under CSMC and ADRC, CSMC with anti-windup and with λ/10,
  SMC and BLSMC.

The analysis (no simulation): the chain model's input-gain margins
(:func:`flexjoint.design.input_gain_margin`), the true/nominal input gain ratio along the
reference (:func:`flexjoint.design.alpha_ratio`) and the frozen-time growth rate of the full
plant's linearization (:func:`flexjoint.design.frozen_growth_rate`), per plant.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .. import paper
from ..errors import InvalidArgument
from .case import DISCRETIZATIONS, Case, Plan
from .engine import RunSet, collect
from .executors import Executor
from .run import build

__all__ = ["Variant", "ReproducePlan", "Reproduction", "reproduce_plan", "analyse", "compute",
           "REPRO_VARIATIONS", "INVESTIGATION_SECONDS", "OMEGA_O_VARIANT"]

#: The reproduction's parameter variations (faithful, without ΔJ, none).
REPRO_VARIATIONS = ("paper", "paper-no-dJ", "none")
#: Length of the investigation runs [s]: the 10–30 s window is what they explain.
INVESTIGATION_SECONDS = 30.0
#: The faster observer of the investigation [rad/s].
OMEGA_O_VARIANT = 80.0
#: The sliding gain of the λ ablation, as a fraction of the paper's.
LAMBDA_ABLATION = 0.1


@dataclass(frozen=True)
class Variant:
    """A labelled case of the reproduction (the label is display text only)."""

    label: str
    case: Case


@dataclass(frozen=True)
class ReproducePlan:
    """Which runs the reproduction makes.

    Attributes
    ----------
    plants : tuple of str
    main : mapping (plant, row) → Case
        ``row`` is Table 2's "proposed" or "ADRC".
    investigation : tuple of Variant
        Printed plant; the first is the faithful run (a main case), the last ADRC (a main case).
    physical_checks : tuple of Variant
    ablations : mapping plant → tuple of Variant
    duration, investigation_duration : float
        [s]
    """

    plants: tuple[str, ...]
    main: Mapping[tuple[str, str], Case]
    investigation: tuple[Variant, ...] = ()
    physical_checks: tuple[Variant, ...] = ()
    ablations: Mapping[str, tuple[Variant, ...]] = field(default_factory=dict)
    duration: float = paper.SECTION4["duration"]
    investigation_duration: float = INVESTIGATION_SECONDS

    def plan(self) -> Plan:
        """Every distinct case (identical variants run once)."""
        cases = list(self.main.values()) + [v.case for v in self.investigation + self.physical_checks]
        for vs in self.ablations.values():
            cases += [v.case for v in vs]
        return Plan.of(cases, name="reproduce")

    def variant(self, group: tuple[Variant, ...], case: Case) -> Variant | None:
        return next((v for v in group if v.case == case), None)


def _check(plants, start, discretization, variation, duration) -> None:
    for p in plants:
        if p not in paper.PLANTS:
            raise InvalidArgument("plant", f"must be one of {', '.join(paper.PLANTS)}, got {p!r}")
    if start not in ("rest", "reference"):
        raise InvalidArgument("start", f"must be rest or reference, got {start!r}")
    if discretization not in DISCRETIZATIONS:
        raise InvalidArgument("discretization", f"must be one of {', '.join(DISCRETIZATIONS)}, got {discretization!r}")
    if variation not in REPRO_VARIATIONS:
        raise InvalidArgument("variation", f"must be one of {', '.join(REPRO_VARIATIONS)}, got {variation!r}")
    if duration is not None and not float(duration) > 0:
        raise InvalidArgument("duration", f"must be > 0 s, got {duration!r}")


def _ablations(base: Case) -> tuple[Variant, ...]:
    out = []
    for m in range(1, 6):
        out.append(Variant(f"CSMC m={m}", base.replace(scheme="csmc", order=m)))
    for m in range(1, 6):
        out.append(Variant(f"ADRC m={m}", base.replace(scheme="adrc", order=m)))
    csmc = base.replace(scheme="csmc", order=5)
    out.append(Variant("CSMC m=5 anti-windup clamp", csmc.replace(anti_windup="clamp")))
    lam = base.lam * LAMBDA_ABLATION
    out.append(Variant(f"CSMC m=5 λ={lam:g}", csmc.replace(lam=lam)))
    smc = base.replace(scheme="smc", order=5)
    out.append(Variant(f"SMC m=5 (η={smc.eta:g})", smc))
    bl = base.replace(scheme="blsmc", order=5)
    out.append(Variant(f"BLSMC m=5 (η={bl.eta:g}, φ={bl.phi:g})", bl))
    return tuple(out)


def reproduce_plan(plants=("printed", "physical"), *, start: str = "rest", discretization: str = "matched",
                   variation: str = "paper", ablations: bool = False, investigate: bool = True,
                   duration: float | None = None, log_every: int = 10) -> ReproducePlan:
    """The reproduction's runs (see the module docstring). ``duration`` overrides the paper's
    50 s (the investigation runs are then capped at it too)."""
    plants = tuple(dict.fromkeys(plants))
    _check(plants, start, discretization, variation, duration)
    full = float(duration) if duration is not None else float(paper.SECTION4["duration"])
    inv = min(full, INVESTIGATION_SECONDS)
    main: dict[tuple[str, str], Case] = {}
    for p in plants:
        for row, scheme in paper.PAPER_SCHEMES.items():
            main[(p, row)] = Case(robot=paper.PLANTS[p], scheme=scheme, start=start, discretization=discretization,
                                  variation=variation, duration=full, log_every=log_every)
    investigation: list[Variant] = []
    if investigate and "printed" in plants:
        faithful = main[("printed", "proposed")]
        short = faithful.replace(duration=inv)
        other = "reference" if start == "rest" else "rest"
        investigation = [
            Variant("faithful (as Table 2)", faithful),
            Variant("anti-windup clamp", short.replace(anti_windup="clamp")),
            Variant("no torque limit", short.replace(torque_limit=None)),
            # the discretization changes every window: those variants run the full length
            *[Variant(f"GPIO {d}", faithful.replace(discretization=d)) for d in DISCRETIZATIONS if d != discretization],
            Variant(f"start {other}", short.replace(start=other)),
            Variant(f"ω_o = {OMEGA_O_VARIANT:g}", short.replace(omega_o=OMEGA_O_VARIANT)),
            Variant("no d1, d2", short.replace(disturbance_scale=0.0)),
            Variant("no ΔJ (J = J0)", short.replace(variation="paper-no-dJ")),
            Variant("ADRC (as Table 2)", main[("printed", "ADRC")]),
        ]
    checks: list[Variant] = []
    if investigate and "physical" in plants:
        base = main[("physical", "proposed")]
        checks = [Variant("no torque limit", base.replace(torque_limit=None)),
                  Variant("no ΔJ (J = J0)", base.replace(variation="paper-no-dJ"))]
    abl = {p: _ablations(main[(p, "proposed")]) for p in plants} if ablations else {}
    return ReproducePlan(plants, main, tuple(investigation), tuple(checks), abl, full, inv)


@dataclass(frozen=True)
class Reproduction:
    """The computed reproduction: the plan, its run set (table + full results), the analysis and
    the run metadata. Everything the report says comes from here."""

    plan: ReproducePlan
    runs: RunSet
    analysis: Mapping[str, Any]
    wall_time_s: float
    command: str = "flexjoint reproduce"

    def row(self, case: Case):
        return self.runs.row(case)

    def result(self, case: Case):
        return self.runs.result(case)


def analyse(rp: ReproducePlan) -> dict[str, Any]:
    """Margins and frozen-time loops of the plan's plants (no simulation); arrays on a 0.1 s grid
    over the paper's 50 s."""
    from ..design import alpha_ratio, frozen_growth_rate, input_gain_margin

    g = paper.GAINS
    out: dict[str, Any] = {
        "omega_o": g["omega_o"], "omega_c": g["omega_c"],
        "input_gain_margin": {m: input_gain_margin(m, g["omega_o"], g["omega_c"]) for m in range(1, 6)},
        "input_gain_margin_m5_omega_o": {w: input_gain_margin(5, w, g["omega_c"]) for w in (40.0, 60.0, 80.0, 100.0)},
        "t": np.arange(0.0, paper.SECTION4["duration"], 0.1),
    }
    tt = out["t"]
    for p in rp.plants:
        case = rp.main[(p, "proposed")].replace(duration=paper.SECTION4["duration"])
        setup = build(case)
        robot, sc = setup.robot, setup.scenario
        out[f"alpha_ratio_{p}"] = alpha_ratio(robot, sc, tt)
        out[f"frozen_growth_m5_{p}"] = frozen_growth_rate(robot, sc, tt, m=5)
        out[f"frozen_growth_m1_{p}"] = frozen_growth_rate(robot, sc, tt, m=1)
        plant = sc.true_plant(robot)
        out[f"J_{p}"] = np.array([np.asarray(plant.parameters(float(t))[1]) for t in tt])
        out[f"J0_{p}"] = np.asarray(robot.J, float)
        qr = sc.reference(tt)
        out[f"gravity_q0_{p}"] = np.asarray(robot.gravity(np.zeros(robot.n)), float)
        out[f"gravity_max_{p}"] = np.max(np.abs([robot.gravity(q) for q in qr]), axis=0)
        out[f"torque_limit_{p}"] = float(case.torque_limit) if case.torque_limit is not None else float("inf")
    return out


def compute(rp: ReproducePlan, executor: Executor | None = None, *, progress: bool | None = None,
            on_row=None, command: str = "flexjoint reproduce") -> Reproduction:
    """Run every case of the plan (full results kept for the figures), then the analysis."""
    t0 = time.perf_counter()
    runs = collect(rp.plan(), executor, keep=True, progress=progress, on_row=on_row)
    analysis = analyse(rp) if (rp.investigation or rp.physical_checks) else {}
    return Reproduction(rp, runs, analysis, time.perf_counter() - t0, command)
