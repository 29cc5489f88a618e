r"""The paper's Section 4 comparison as a plan: :func:`reproduce_plan` (which runs), then
:func:`compute` (run them, plus the plants' models and the frozen-time analysis) → a
:class:`Reproduction`, from which :func:`flexjoint.experiments.findings.findings` computes the
findings that the renderers of :mod:`flexjoint.report` format.

Runs (every one a :class:`~flexjoint.experiments.case.Case`; a variant differs from its main
run in the fields it names, and is found by its case, never by a string key):

- main: per plant ("printed", "physical") the proposed scheme (GPIO m = 5 + CSMC, eqs. 6,
  12–13) and ADRC (ESO m = 1, eq. 22), the paper's gains, Section 4 scenario — Table 2;
- investigation (printed plant, the first 30 s unless a variant changes every window): the
  proposed scheme with anti-windup, without the torque limit, other GPIO discretizations, the
  other start, ω_o = 80, without d1/d2, without ΔJ; and two physical-plant checks (no torque
  limit, no ΔJ); these runs skip the true ξ (``compute_xi=False``: the report reads the main
  runs' ξ only, and the reverse map over every logged row was most of a run's time after the loop);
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
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from .. import paper
from ..design import alpha_ratio, frozen_growth_rate, input_gain_margin
from ..errors import InvalidArgument
from .case import DISCRETIZATIONS, Case, Plan
from .engine import RunSet, collect
from .executors import Executor
from .run import build

__all__ = ["Variant", "ReproducePlan", "PlantModel", "PlantAnalysis", "Analysis", "Reproduction",
           "reproduce_plan", "analyse", "compute", "REPRO_VARIATIONS", "INVESTIGATION_SECONDS",
           "OMEGA_O_VARIANT", "ANALYSIS_STEP"]

#: The reproduction's parameter variations (faithful, without ΔJ, none).
REPRO_VARIATIONS = ("paper", "paper-no-dJ", "none")
#: Length of the investigation runs [s]: the 10–30 s window is what they explain.
INVESTIGATION_SECONDS = 30.0
#: The faster observer of the investigation [rad/s].
OMEGA_O_VARIANT = 80.0
#: The sliding gain of the λ ablation, as a fraction of the paper's.
LAMBDA_ABLATION = 0.1
#: Time step [s] of the frozen-time analysis grid over the paper's 50 s.
ANALYSIS_STEP = 0.1
#: The GPIO orders and the m = 5 observer bandwidths [rad/s] whose chain-model margins are reported.
MARGIN_ORDERS = (1, 2, 3, 4, 5)
MARGIN_OMEGA_O = (40.0, 60.0, 80.0, 100.0)


@dataclass(frozen=True)
class Variant:
    """A labelled case of the reproduction (the label is display text only)."""

    label: str
    case: Case


_GROUPS = {"investigation": "printed", "physical": "physical"}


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

    @property
    def base(self) -> Case:
        """The first main case (the first plant's proposed run): the settings every run shares."""
        return next(iter(self.main.values()))

    def variant(self, group: str = "investigation", **changes: Any) -> Variant | None:
        """The variant of ``group`` ("investigation": the printed plant's; "physical": its
        checks) whose case is the plant's proposed main run with exactly ``changes`` (and any
        duration); no changes: the main run itself. None if the plan has no such run."""
        if group not in _GROUPS:
            raise InvalidArgument("group", f"must be one of {', '.join(_GROUPS)}, got {group!r}")
        variants = self.investigation if group == "investigation" else self.physical_checks
        base = self.main.get((_GROUPS[group], "proposed"))
        if base is None:
            return None
        want = base.replace(**changes)
        return next((v for v in variants if _as_main(v.case, base) == want), None)

    def varying(self, field_name: str) -> tuple[Variant, ...]:
        """The investigation variants that change only ``field_name`` of the faithful run."""
        base = self.main[("printed", "proposed")]
        keep = getattr(base, field_name)
        return tuple(v for v in self.investigation if getattr(v.case, field_name) != keep
                     and _as_main(v.case, base).replace(**{field_name: keep}) == base)


def _as_main(case: Case, base: Case) -> Case:
    """``case`` with the main run's length and ξ setting (what a variant does not vary)."""
    return case.replace(duration=base.duration, compute_xi=base.compute_xi)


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


def _investigation(main: Mapping[tuple[str, str], Case], start: str, discretization: str,
                   duration: float) -> list[Variant]:
    """The printed plant's variants, each changing one thing of the faithful run."""
    faithful = main[("printed", "proposed")]
    # no ξ (the reverse flatness map over every logged row): the report reads ξ of the main runs only
    short = faithful.replace(duration=duration, compute_xi=False)
    other = "reference" if start == "rest" else "rest"
    return [
        Variant("faithful (as Table 2)", faithful),
        Variant("anti-windup clamp", short.replace(anti_windup="clamp")),
        Variant("no torque limit", short.replace(torque_limit=None)),
        # the discretization changes every window: those variants run the full length
        *[Variant(f"GPIO {d}", faithful.replace(discretization=d, compute_xi=False))
          for d in DISCRETIZATIONS if d != discretization],
        Variant(f"start {other}", short.replace(start=other)),
        Variant(f"ω_o = {OMEGA_O_VARIANT:g}", short.replace(omega_o=OMEGA_O_VARIANT)),
        Variant("no d1, d2", short.replace(disturbance_scale=0.0)),
        Variant("no ΔJ (J = J0)", short.replace(variation="paper-no-dJ")),
        Variant("ADRC (as Table 2)", main[("printed", "ADRC")]),
    ]


def reproduce_plan(plants=("printed", "physical"), *, start: str = "rest", discretization: str = "matched",
                   variation: str = "paper", ablations: bool = False, investigate: bool = True,
                   duration: float | None = None, log_every: int = 10) -> ReproducePlan:
    """The reproduction's runs (see the module docstring). ``duration`` [s] overrides the paper's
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
        investigation = _investigation(main, start, discretization, inv)
    checks: list[Variant] = []
    if investigate and "physical" in plants:
        base = main[("physical", "proposed")].replace(compute_xi=False)
        checks = [Variant("no torque limit", base.replace(torque_limit=None)),
                  Variant("no ΔJ (J = J0)", base.replace(variation="paper-no-dJ"))]
    abl = {p: _ablations(main[(p, "proposed")]) for p in plants} if ablations else {}
    return ReproducePlan(plants, main, tuple(investigation), tuple(checks), abl, full, inv)


# ----------------------------------------------------------------------------------------------
# the plants' models and the frozen-time analysis (no simulation)


def _readonly(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class PlantModel:
    """The nominal robot of a plant, as the reproduction describes it.

    Attributes
    ----------
    plant, name, links : str
        Plant name ("printed", "physical"), the robot's name, its link backend's kind.
    joint_names : tuple of str
    K, J, B : ndarray (n,)
        Joint stiffness [N·m/rad], motor inertia [kg·m²], motor damping [N·m·s/rad].
    body_masses : ndarray (n_bodies,)
        [kg]
    gravity_q0 : ndarray (n,)
        G(q = 0) [N·m].
    closed_form_params : mapping or None
        The closed-form backend's parameters (m1, m2, l1, l2, g); None for a URDF.
    """

    plant: str
    name: str
    links: str
    joint_names: tuple[str, ...]
    K: np.ndarray
    J: np.ndarray
    B: np.ndarray
    body_masses: np.ndarray
    gravity_q0: np.ndarray
    closed_form_params: Mapping[str, float] | None

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    @classmethod
    def of(cls, plant: str, robot) -> "PlantModel":
        """The description of ``robot`` (a :class:`flexjoint.FlexibleJointRobot`)."""
        params = getattr(robot.links, "params", None)
        return cls(plant, robot.name, robot.links.kind, tuple(robot.joint_names), _readonly(robot.K),
                   _readonly(robot.J), _readonly(robot.B), _readonly(robot.links.body_masses),
                   _readonly(robot.gravity(np.zeros(robot.n))),
                   MappingProxyType(dict(params)) if params else None)


@dataclass(frozen=True, eq=False)
class PlantAnalysis:
    """One plant's frozen-time analysis along the reference, on :attr:`Analysis.t`.

    Attributes
    ----------
    alpha_ratio : ndarray (T, n)
        Sorted eigenvalues (real parts) of α(t) α0⁻¹, α = M⁻¹KJ⁻¹ (eq. 4) with the true parameters.
    growth_m5, growth_m1 : ndarray (T,)
        Largest real part [1/s] of the frozen full-plant loop with GPIO m = 5 / the ESO (m = 1).
    J : ndarray (T, n)
        The true motor inertia J(t) [kg·m²]; ``J0`` (n,) the nominal one.
    gravity_max : ndarray (n,)
        max |G(q_r(t))| along the reference [N·m].
    torque_limit : float
        |τ| bound [N·m] (inf without one).
    """

    alpha_ratio: np.ndarray
    growth_m5: np.ndarray
    growth_m1: np.ndarray
    J: np.ndarray
    J0: np.ndarray
    gravity_max: np.ndarray
    torque_limit: float


@dataclass(frozen=True, eq=False)
class Analysis:
    """The chain model's margins and the plants' frozen-time analysis (no simulation).

    Attributes
    ----------
    omega_o, omega_c : float
        The paper's observer and tracking bandwidths [rad/s].
    margins : mapping m → (lo, hi)
        Stable α/α0 interval of the GPIO(m) + eq. (13) loop on the chain Λ⁗ = ατ.
    margins_m5_omega_o : mapping ω_o → (lo, hi)
        The same for m = 5 and other observer bandwidths.
    t : ndarray (T,)
        The analysis grid [s], step :attr:`step`, over the paper's 50 s.
    plants : mapping plant → PlantAnalysis
    """

    omega_o: float
    omega_c: float
    margins: Mapping[int, tuple[float, float]]
    margins_m5_omega_o: Mapping[float, tuple[float, float]]
    t: np.ndarray
    step: float
    plants: Mapping[str, PlantAnalysis]


def _nominal(rp: ReproducePlan, plant: str):
    """(case, robot, scenario) of a plant's proposed run over the paper's 50 s."""
    case = rp.main[(plant, "proposed")].replace(duration=paper.SECTION4["duration"])
    setup = build(case)
    return case, setup.robot, setup.scenario


def _plant_analysis(case: Case, robot, scenario, t: np.ndarray) -> PlantAnalysis:
    plant = scenario.true_plant(robot)
    qr = scenario.reference(t)
    return PlantAnalysis(
        alpha_ratio=_readonly(alpha_ratio(robot, scenario, t)),
        growth_m5=_readonly(frozen_growth_rate(robot, scenario, t, m=5)),
        growth_m1=_readonly(frozen_growth_rate(robot, scenario, t, m=1)),
        J=_readonly([np.asarray(plant.parameters(float(ti))[1]) for ti in t]),
        J0=_readonly(robot.J),
        gravity_max=_readonly(np.max(np.abs([robot.gravity(q) for q in qr]), axis=0)),
        torque_limit=float(case.torque_limit) if case.torque_limit is not None else float("inf"))


def models(rp: ReproducePlan) -> dict[str, PlantModel]:
    """The nominal robot of each plant of the plan."""
    out = {}
    for p in rp.plants:
        _, robot, _ = _nominal(rp, p)
        out[p] = PlantModel.of(p, robot)
    return out


def analyse(rp: ReproducePlan) -> Analysis:
    """Margins and frozen-time loops of the plan's plants (no simulation); arrays on a
    :data:`ANALYSIS_STEP` grid over the paper's 50 s."""
    g = paper.GAINS
    t = _readonly(np.arange(0.0, paper.SECTION4["duration"], ANALYSIS_STEP))
    plants = {p: _plant_analysis(*_nominal(rp, p), t) for p in rp.plants}
    return Analysis(
        omega_o=g["omega_o"], omega_c=g["omega_c"],
        margins=MappingProxyType({m: input_gain_margin(m, g["omega_o"], g["omega_c"]) for m in MARGIN_ORDERS}),
        margins_m5_omega_o=MappingProxyType({w: input_gain_margin(5, w, g["omega_c"]) for w in MARGIN_OMEGA_O}),
        t=t, step=ANALYSIS_STEP, plants=MappingProxyType(plants))


@dataclass(frozen=True)
class Reproduction:
    """The computed reproduction: the plan, its run set (table + full results), the plants'
    models, the analysis (None without investigation runs) and the run metadata. The findings
    (:func:`flexjoint.experiments.findings.findings`) are computed from it."""

    plan: ReproducePlan
    runs: RunSet
    models: Mapping[str, PlantModel]
    analysis: Analysis | None
    wall_time_s: float
    command: str = "flexjoint reproduce"

    def row(self, case: Case):
        """The results-table row (a pandas Series) of ``case``."""
        return self.runs.row(case)

    def result(self, case: Case):
        """The kept :class:`~flexjoint.simulate.SimulationResult` of ``case``."""
        return self.runs.result(case)


def compute(rp: ReproducePlan, executor: Executor | None = None, *, progress: bool | None = None,
            on_row=None, command: str = "flexjoint reproduce") -> Reproduction:
    """The analysis, then every case of the plan (full results kept for the figures).

    The analysis needs no run and no compiled code, so it comes first: on a first run it takes
    the time the runs would otherwise spend waiting for the compile helper (the flatness map of
    the investigation's start on the reference)."""
    t0 = time.perf_counter()
    analysis = analyse(rp) if (rp.investigation or rp.physical_checks) else None
    runs = collect(rp.plan(), executor, keep=True, progress=progress, on_row=on_row)
    wall = time.perf_counter() - t0
    return Reproduction(rp, runs, MappingProxyType(models(rp)), analysis, wall, command)
