r"""The findings of the paper reproduction: one frozen object computed once from a
:class:`~flexjoint.experiments.reproduce.Reproduction` (its run set, plants' models and
analysis), which the renderers of :mod:`flexjoint.report` only format.

``flexjoint reproduce`` = :func:`~flexjoint.experiments.reproduce.reproduce_plan` (which runs)
→ :func:`~flexjoint.experiments.reproduce.compute` (run them; the analysis) → :func:`findings`
(this module: every number the outputs show) → :func:`flexjoint.report.render` (text, tables,
figures) → :func:`flexjoint.report.write` (one result set).

:class:`Findings` holds, in typed fields:

- :attr:`~Findings.settings` — the command, where it ran, the plan's cases and the paper's
  constants the text quotes;
- :attr:`~Findings.table2` — Table 2 side by side with the paper (:mod:`.table2`), and
  :attr:`~Findings.comparisons` / :attr:`~Findings.agreement` — what it shows;
- :attr:`~Findings.main` — the Table 2 runs summarised (saturation shares, torque peaks), and
  :attr:`~Findings.results` — their full results, which Figures 3–6 draw;
- :attr:`~Findings.checks`, :attr:`~Findings.margins`, :attr:`~Findings.investigation`
  (:mod:`.investigation`), :attr:`~Findings.physical` (:mod:`.physical`) — the variant runs, the
  chain-model margins and the two plants' investigations;
- :attr:`~Findings.ablations` (:mod:`.ablations`);
- :attr:`~Findings.metadata` — versions, machine, robots, every run's label and wall time.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import dataclass
from typing import Any, Mapping

from ... import paper
from ..._io import versions
from ..case import Case
from ..reproduce import PlantModel
from .ablations import AblationRun, PlantAblations, SplitRow, ablations
from .investigation import Investigation, InvestigationFigure, Margins, investigation, margins
from .physical import PhysicalFindings, physical
from .runs import RunSummary, Vec, Window, WindowMetrics, plant_of, summarise
from .table2 import (WITHIN_FACTOR, Agreement, PlantComparison, Table2Row, agreement, comparison,
                     table2_rows)

__all__ = ["Findings", "Settings", "Metadata", "RunRecord", "findings", "RunSummary", "WindowMetrics",
           "Table2Row", "PlantComparison", "Agreement", "Investigation", "InvestigationFigure", "Margins",
           "PhysicalFindings", "PlantAblations", "AblationRun", "SplitRow", "Vec", "Window", "WITHIN_FACTOR"]


@dataclass(frozen=True, eq=False)
class Settings:
    """What every run shares and what the text quotes.

    Attributes
    ----------
    command, executor : str
        The command line and where the runs ran.
    wall_time_s : float
        Computation time of the runs and the analysis [s].
    plants : tuple of str
    main : mapping (plant, row) → Case
        The Table 2 runs; ``base`` the first (the settings they share).
    duration, investigation_duration, paper_duration : float
        [s]
    windows : tuple of (t0, t1)
        Table 2's windows [s].
    section4 : mapping
        The paper's Section 4 constants (:data:`flexjoint.paper.SECTION4`).
    plant_text : mapping plant → str
    laws : mapping scheme → str
        Controller class per scheme name.
    """

    command: str
    executor: str
    wall_time_s: float
    plants: tuple[str, ...]
    main: Mapping[tuple[str, str], Case]
    base: Case
    duration: float
    investigation_duration: float
    paper_duration: float
    windows: tuple[Window, ...]
    section4: Mapping[str, Any]
    plant_text: Mapping[str, str]
    laws: Mapping[str, str]


@dataclass(frozen=True)
class RunRecord:
    """One distinct case of the plan: its id, label, plant, scheme, status and wall time [s]."""

    case_id: str
    label: str
    plant: str
    scheme: str
    status: str
    wall_time_s: float


@dataclass(frozen=True, eq=False)
class Metadata:
    """Where and how the reproduction ran (taken when the findings were computed)."""

    created_unix: float
    versions: Mapping[str, str]
    platform: str
    cpu_count: int | None
    robots: Mapping[str, PlantModel]
    runs: tuple[RunRecord, ...]


@dataclass(frozen=True, eq=False)
class Findings:
    """Everything the reproduction's outputs say (see the module docstring); ``runs_table`` the
    plan's results table (a pandas DataFrame, one row per case; not to be modified)."""

    settings: Settings
    table2: tuple[Table2Row, ...]
    main: Mapping[tuple[str, str], RunSummary]
    results: Mapping[tuple[str, str], Any]
    comparisons: tuple[PlantComparison, ...]
    agreement: Agreement | None
    checks: tuple[RunSummary, ...]
    margins: Margins | None
    investigation: Investigation | None
    physical: PhysicalFindings | None
    ablations: tuple[PlantAblations, ...]
    metadata: Metadata
    runs_table: Any


def _settings(rep) -> Settings:
    plan = rep.plan
    return Settings(rep.command, rep.runs.executor, rep.wall_time_s, plan.plants, dict(plan.main), plan.base,
                    plan.duration, plan.investigation_duration, float(paper.SECTION4["duration"]),
                    tuple(paper.WINDOWS), paper.SECTION4, paper.PLANT_TEXT,
                    {k: s.law for k, s in paper.SCHEMES.items()})


def _metadata(rep) -> Metadata:
    plan = rep.plan
    labels: dict[str, str] = {}
    for v in plan.investigation + plan.physical_checks:
        labels.setdefault(v.case.case_id, v.label)
    for vs in plan.ablations.values():
        for v in vs:
            labels.setdefault(v.case.case_id, v.label)
    for (p, s), case in plan.main.items():
        labels[case.case_id] = f"{p}/{s}"
    runs = tuple(RunRecord(r["case_id"], labels.get(r["case_id"], ""), plant_of(r["robot"]), r["scheme"],
                           r["status"], float(r["wall_time_s"])) for _, r in rep.runs.table.iterrows())
    return Metadata(time.time(), versions(), platform.platform(), os.cpu_count(), dict(rep.models), runs)


def findings(rep) -> Findings:
    """The :class:`Findings` of a computed reproduction (no simulation, no robot loading)."""
    plan, a = rep.plan, rep.analysis
    main = {key: summarise(rep, f"{key[0]}/{key[1]}", case) for key, case in plan.main.items()}
    rows = table2_rows(main)
    checks = tuple(summarise(rep, v.label, v.case) for v in plan.investigation + plan.physical_checks)
    inv, phys = checks[:len(plan.investigation)], checks[len(plan.investigation):]
    by_case = {s.case: s for s in checks}  # for the metrics of a case, whatever its label
    comparisons = tuple(
        comparison(rows, main, p, by_case.get(getattr(plan.variant(
            "investigation" if p == "printed" else "physical", variation="paper-no-dJ"), "case", None)))
        for p in plan.plants)
    agree = None
    if "printed" in plan.plants:
        z = plan.variant(discretization="zoh") or plan.variant(discretization="matched")
        agree = agreement(rows, by_case.get(z.case) if z is not None else None, plan.duration)
    return Findings(
        _settings(rep), rows, main, {key: rep.result(case) for key, case in plan.main.items()}, comparisons, agree,
        checks, margins(a) if a is not None else None,
        investigation(rep, inv) if plan.investigation and a is not None else None,
        physical(rep, phys) if plan.physical_checks and a is not None else None,
        ablations(rep), _metadata(rep), rep.runs.table.copy())
