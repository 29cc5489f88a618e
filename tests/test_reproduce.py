"""``flexjoint reproduce``: the plan, the files and their schema, the report's numbers read from the
results (change a result, the text changes), and — slow — the full 50 s Table 2 of both plants
against the committed reference values and the paper's own Table 2."""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flexjoint import cli, paper, report
from flexjoint.errors import InvalidArgument
from flexjoint.experiments import LocalExecutor
from flexjoint.experiments.engine import RunSet
from flexjoint.experiments.findings import findings
from flexjoint.experiments.reproduce import compute, reproduce_plan
from flexjoint.report._format import num

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KEYS = {"plant", "scheme", "window", "iae", "itae", "paper_iae", "paper_itae"}
REFERENCE = Path(__file__).parent / "reference" / "table2.json"


@pytest.fixture(scope="module")
def rep():
    """The printed plant with its investigation, 1 s (the first window only, partly)."""
    with LocalExecutor(2) as ex:
        return compute(reproduce_plan(("printed",), duration=1.0), ex, progress=False)


@pytest.fixture(scope="module")
def out(rep, tmp_path_factory):
    d = tmp_path_factory.mktemp("repro")
    report.write(report.render(findings(rep)), d)
    return d


@pytest.fixture(scope="module")
def out_both(tmp_path_factory):
    d = tmp_path_factory.mktemp("repro_both")
    rc = cli.main(["reproduce", "--out", str(d), "--duration", "0.5", "--quiet", "--ablations",
                   "--no-investigation", "--start", "reference", "--discretization", "zoh", "--jobs", "2"])
    assert rc == 0
    return d


def test_plan_runs_each_distinct_case_once():
    rp = reproduce_plan(ablations=True)
    plan = rp.plan()
    # the faithful investigation run and the ablation's CSMC m=5 are the main proposed run
    assert rp.investigation[0].case == rp.main[("printed", "proposed")]
    assert any(v.case == rp.main[("printed", "proposed")] for v in rp.ablations["printed"])
    n_variants = len(rp.main) + len(rp.investigation) + len(rp.physical_checks) + sum(map(len, rp.ablations.values()))
    assert len(plan) == len(set(plan.case_ids)) < n_variants
    # the investigation runs are 30 s, except the discretizations, which change every window
    for v in rp.investigation:
        assert v.case.duration == (50.0 if v.case.discretization != "matched" or v.label.endswith("Table 2)") else 30.0)


def test_files_exist(out):
    names = set(os.listdir(out))
    expected = {"table2.csv", "table2.json", "report.md", "metadata.json", "investigation.json", "runs.csv",
                "investigation_printed.png"} | {
        f"fig{k}_{s}_{kind}_printed.png" for k, s, kind in
        ((3, "adrc", "tracking"), (4, "proposed", "tracking"), (5, "adrc", "estimates"), (6, "proposed", "estimates"))}
    assert expected <= names
    assert not [n for n in names if n.endswith(".tmp") or (n.startswith(".") and n != ".flexjoint-manifest.json")], names


def test_table2_json_schema(out):
    rows = json.loads((out / "table2.json").read_text())
    assert isinstance(rows, list) and len(rows) == 6  # 2 schemes × 3 windows, printed plant
    for r in rows:
        assert set(r) == KEYS
        assert r["plant"] == "printed" and r["scheme"] in ("proposed", "ADRC")
        assert tuple(r["window"]) in paper.WINDOWS
        cell = paper.TABLE2[(r["scheme"], tuple(r["window"]))]
        assert r["paper_iae"] == list(cell[0]) and r["paper_itae"] == list(cell[1])
        if r["window"][0] < 1.0:  # the 1 s run covers part of the first window only
            assert all(v > 0 and math.isfinite(v) for v in r["iae"] + r["itae"])
        else:
            assert r["iae"] is None and r["itae"] is None


def test_paper_table2_matches_the_reference_file():
    """paper.py against the paper's values kept in the reference file: any drift shows."""
    ref = json.loads(REFERENCE.read_text())["paper_table2"]["cells"]
    assert len(ref) == len(paper.TABLE2) == 6
    for (row, w), (iae, itae) in paper.TABLE2.items():
        cell = ref[f"{row}/{w[0]:g}-{w[1]:g}"]
        assert list(iae) == cell["iae"] and list(itae) == cell["itae"]


def test_table2_csv_ratios(out):
    rows = json.loads((out / "table2.json").read_text())
    with open(out / "table2.csv", newline="") as fh:
        crows = list(csv.DictReader(fh))
    assert len(crows) == len(rows)
    for r, c in zip(rows, crows):
        assert (c["plant"], c["scheme"], float(c["t0"]), float(c["t1"])) == (r["plant"], r["scheme"], *r["window"])
        assert c["start"] == "rest" and c["discretization"] == "matched" and c["variation"] == "paper"
        for metric in ("iae", "itae"):
            for j in (0, 1):
                ratio = c[f"ratio_{metric}_q{j + 1}"]
                if r[metric] is None:
                    assert ratio == ""
                    continue
                # the CSV prints 6 significant digits: rel 1e-5 covers its rounding
                assert float(c[f"{metric}_q{j + 1}"]) == pytest.approx(r[metric][j], rel=1e-5)
                assert float(ratio) == pytest.approx(r[metric][j] / r[f"paper_{metric}"][j], rel=1e-5)


def test_report_says_where_numbers_come_from(out):
    md = (out / "report.md").read_text()
    for needle in ("printed", "Initial state: **rest**", "GPIO discretization: **matched**",
                   "Table 2", "dt = 0.1 ms", "Run metadata", "numba", "pinocchio", "Investigation",
                   "fig4_proposed_tracking_printed.png", "Within 2× of the paper"):
        assert needle in md, needle
    assert "DESIGN" not in md and "shared/" not in md
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["start"] == "rest" and meta["discretization"] == "matched" and meta["seed"] == 0
    assert {"flexjoint", "numpy", "numba", "pin"} <= set(meta["versions"])
    assert meta["robots"]["printed"]["name"] == "paper-printed"
    assert all(r["wall_time_s"] >= 0 for r in meta["runs"])


def _cell(iae: float) -> str:
    return num(iae)


def test_report_numbers_follow_the_results(rep):
    """Scale one run's IAE in the results table: the report's Table 2 cell and the investigation
    row change with it (the text is rendered from results, not typed)."""
    faithful = rep.plan.main[("printed", "proposed")]
    col = "iae_0_10_q1"
    old = float(rep.row(faithful)[col])
    md = report.render(findings(rep), images=False)["report.md"]
    assert f"| proposed | 0–10 s | {_cell(old)} / 0.0839" in md
    table = rep.runs.table.copy()
    table.loc[table["case_id"] == faithful.case_id, col] = 3.0 * old
    changed = replace(rep, runs=RunSet(rep.runs.plan, table, rep.runs.results, rep.runs.executor))
    md2 = report.render(findings(changed), images=False)["report.md"]
    assert f"| proposed | 0–10 s | {_cell(3.0 * old)} / 0.0839" in md2
    assert f"| faithful (as Table 2) | csmc m=5 ω_o=40 matched start=rest var=paper τmax=100 | [{_cell(3.0 * old)}," in md2
    # the investigation's J minimum comes from the scenario: 23.6 s is where 0.2 sin(0.2 t) is lowest
    t_min = rep.analysis.t[np.argmin(rep.analysis.plants["printed"].J[:, 0])]
    assert abs(t_min - 1.5 * math.pi / 0.2) < 0.1  # sin(0.2 t) = −1 at t = 7.5π ≈ 23.56 s; 0.1 s grid
    assert f"at t = {t_min:.1f} s" in md


def test_pngs_valid(out):
    for name in os.listdir(out):
        if name.endswith(".png"):
            data = (out / name).read_bytes()
            assert data[:8] == PNG_MAGIC, name
            assert len(data) > 10_000, name


@pytest.mark.slow
def test_both_plants_ablations_options(out_both):
    rows = json.loads((out_both / "table2.json").read_text())
    assert {r["plant"] for r in rows} == {"printed", "physical"}
    for r in rows:
        assert set(r) == KEYS
        if r["plant"] == "physical":  # the paper has no numbers for this plant
            assert r["paper_iae"] is None and r["paper_itae"] is None
    md = (out_both / "report.md").read_text()
    assert "Initial state: **reference**" in md and "GPIO discretization: **zoh**" in md
    assert "physical" in md and "## Ablations" in md and "Observer vs. sliding term" in md
    abl = json.loads((out_both / "ablations.json").read_text())
    labels = {(a["plant"], a["label"]) for a in abl}
    for p in ("printed", "physical"):
        for m in range(1, 6):
            assert (p, f"CSMC m={m}") in labels and (p, f"ADRC m={m}") in labels
    assert all(len(a["chattering_index"]) == 2 for a in abl)
    assert {"SMC", "BLSMC", "CSMC", "ADRC"} == {a["law"] for a in abl}
    names = os.listdir(out_both)
    assert "ablations.csv" in names and "investigation.json" not in names
    assert not [n for n in names if n.endswith(".tmp") or (n.startswith(".") and n != ".flexjoint-manifest.json")]


def test_write_is_atomic(tmp_path, monkeypatch):
    report.write({"a.txt": "one", "c.txt": "old"}, tmp_path)
    report.write({"a.txt": "two"}, tmp_path)  # c.txt belonged to the earlier set: removed
    assert (tmp_path / "a.txt").read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == [".flexjoint-manifest.json", "a.txt"]
    before = {n: (tmp_path / n).read_bytes() for n in os.listdir(tmp_path)}

    def fail(src, dst):
        raise OSError("no")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        report.write({"a.txt": "three", "b.txt": "x"}, tmp_path)
    monkeypatch.undo()
    assert {n: (tmp_path / n).read_bytes() for n in os.listdir(tmp_path)} == before


def test_bad_arguments():
    assert cli.main(["reproduce", "--plant", "moon"]) == 1  # usage errors exit 1 (bad input)
    assert cli.main(["reproduce", "--duration", "-1"]) == 1
    with pytest.raises(InvalidArgument, match="plant"):
        reproduce_plan(("moon",))
    with pytest.raises(InvalidArgument, match="variation"):
        reproduce_plan(variation="wild")


# ---------------------------------------------------------------------------------------------
# the reproduction regression (slow: 4 runs of 50 s)


def _sig4(ref: float) -> float:
    """Half a unit in the 4th significant digit of ``ref``: agreement to 4 significant digits."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(ref))) - 3)


def _check_cell(cell: dict | None, key: str, ours: float, ref: float, run) -> tuple[bool, str]:
    """A cell against the reference by its kind (tests/reference/derive_table2.py): a stable cell
    to its tolerance (3× its measured rounding sensitivity, at least 4 significant digits); a
    chaotic one to its order of magnitude, the run's status and the window's saturated share."""
    line = f"{key}: ours {ours:.6g}, reference {ref:.6g}"
    if cell is None or cell["kind"] == "stable":
        tol = max(_sig4(ref), 0.0 if cell is None else cell["rel"] * abs(ref))
        return abs(ours - ref) <= tol, f"{line}, tol ±{tol:.2g} ({'4 digits' if cell is None else cell['why']})"
    sat_col = "sat_{}_{}_q{}".format(*key.split("/")[2].split("-"), key[-1])
    sat, (lo, hi), (slo, shi) = float(run[sat_col]), cell["band"], cell["saturated_band"]
    ok = lo <= ours <= hi and str(run["status"]) in cell["statuses"] and slo <= sat <= shi
    return ok, (f"{line}, in [{lo:g}, {hi:g}], status {run['status']!r} ({cell['statuses']}), saturated "
                f"{sat:.3f} in [{slo:g}, {shi:g}] — {cell['why']}")


@pytest.mark.slow
def test_table2_regression(tmp_path):
    """Every Table 2 cell (2 plants × 2 schemes × 3 windows × IAE/ITAE × 2 joints = 48) against the
    committed reference, each by the rule its measured rounding sensitivity gives it
    (tests/reference/derive_table2.py); the paper's cells are printed with ours so any drift is
    visible."""
    rc = cli.main(["reproduce", "--out", str(tmp_path), "--no-investigation", "--quiet"])
    assert rc == 0
    ref_file = json.loads(REFERENCE.read_text())
    ours = {(r["plant"], r["scheme"], tuple(r["window"])): r for r in json.loads((tmp_path / "table2.json").read_text())}
    runs = pd.read_csv(tmp_path / "runs.csv")
    robot = {"printed": "paper-printed", "physical": "two-link"}
    law = {"proposed": "csmc", "ADRC": "adrc"}
    cells = ref_file["tolerances"]["cells"]
    lines, bad = [], []
    for r in ref_file["rows"]:
        o = ours[(r["plant"], r["scheme"], tuple(r["window"]))]
        run = runs[(runs.robot == robot[r["plant"]]) & (runs.scheme == law[r["scheme"]])].iloc[0]
        for metric in ("iae", "itae"):
            for j in range(2):
                key = f"{r['plant']}/{r['scheme']}/{r['window'][0]:g}-{r['window'][1]:g}/{metric}/q{j + 1}"
                ok, line = _check_cell(cells.get(key), key, o[metric][j], r[metric][j], run)
                p = o[f"paper_{metric}"]
                lines.append(line + (f", paper {p[j]:g} ({o[metric][j] / p[j]:.2f}×)" if p else ""))
                if not ok:
                    bad.append(lines[-1])
    print("\n".join(lines))
    assert len(lines) == 48
    assert not bad, "cells off the reference:\n" + "\n".join(bad)
    # the paper's cells in the output are the paper's Table 2 as kept in the reference file
    for key, cell in ref_file["paper_table2"]["cells"].items():
        scheme, w = key.split("/")
        t0, t1 = (float(x) for x in w.split("-"))
        o = ours[("printed", scheme, (t0, t1))]
        assert o["paper_iae"] == cell["iae"] and o["paper_itae"] == cell["itae"]
