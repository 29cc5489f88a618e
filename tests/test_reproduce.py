"""``flexjoint reproduce`` end to end on short runs: files, table2.json schema, paper values and
ratios, report contents, valid PNGs, no temporary files left (the 50 s run is in the README)."""

from __future__ import annotations

import csv
import json
import math
import os

import pytest

from flexjoint import cli, report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KEYS = {"plant", "scheme", "window", "iae", "itae", "paper_iae", "paper_itae"}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("repro")
    rc = cli.main(["reproduce", "--out", str(d), "--plant", "printed", "--duration", "2", "--quiet"])
    assert rc == 0
    return d


@pytest.fixture(scope="module")
def out_both(tmp_path_factory):
    d = tmp_path_factory.mktemp("repro_both")
    rc = cli.main(["reproduce", "--out", str(d), "--duration", "0.5", "--quiet", "--ablations",
                   "--no-investigation", "--start", "reference", "--discretization", "zoh", "--jobs", "1"])
    assert rc == 0
    return d


def test_files_exist(out):
    names = set(os.listdir(out))
    expected = {"table2.csv", "table2.json", "report.md", "metadata.json", "investigation.json",
                "investigation_printed.png"} | {
        f"fig{k}_{s}_{kind}_printed.png" for k, s, kind in
        ((3, "adrc", "tracking"), (4, "proposed", "tracking"), (5, "adrc", "estimates"), (6, "proposed", "estimates"))}
    assert expected <= names
    assert not [n for n in names if n.endswith(".tmp") or n.startswith(".")], names


def test_table2_json_schema(out):
    rows = json.loads((out / "table2.json").read_text())
    assert isinstance(rows, list) and len(rows) == 6  # 2 schemes × 3 windows, printed plant
    for r in rows:
        assert set(r) == KEYS
        assert r["plant"] == "printed" and r["scheme"] in ("proposed", "ADRC")
        assert r["window"] in ([0.0, 10.0], [10.0, 30.0], [30.0, 50.0])
        paper = report.PAPER_TABLE2[(r["scheme"], tuple(r["window"]))]
        assert r["paper_iae"] == paper[0] and r["paper_itae"] == paper[1]
        if r["window"][0] < 2.0:  # the 2 s run covers part of the first window only
            assert len(r["iae"]) == 2 and len(r["itae"]) == 2
            assert all(v > 0 and math.isfinite(v) for v in r["iae"] + r["itae"])
        else:
            assert r["iae"] is None and r["itae"] is None


def test_table2_paper_values_are_the_papers():
    assert report.PAPER_TABLE2[("proposed", (10.0, 30.0))] == ([0.0075, 0.0754], [0.0789, 1.0548])
    assert report.PAPER_TABLE2[("ADRC", (0.0, 10.0))] == ([0.4808, 0.5389], [2.2037, 2.1948])
    assert len(report.PAPER_TABLE2) == 6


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
                assert float(c[f"{metric}_q{j + 1}"]) == pytest.approx(r[metric][j], rel=1e-5)
                assert float(ratio) == pytest.approx(r[metric][j] / r[f"paper_{metric}"][j], rel=1e-5)


def test_report_says_where_numbers_come_from(out):
    md = (out / "report.md").read_text()
    for needle in ("printed", "Initial state: **rest**", "GPIO discretization: **matched**",
                   "Table 2", "dt = 0.1 ms", "Run metadata", "numba", "pinocchio", "Investigation",
                   "fig4_proposed_tracking_printed.png", "Within 2× of the paper"):
        assert needle in md, needle
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["start"] == "rest" and meta["discretization"] == "matched" and meta["seed"] == 0
    assert {"flexjoint", "numpy", "numba", "pin"} <= set(meta["versions"])
    assert meta["robots"]["printed"]["name"] == "paper-printed"
    assert all(r["wall_time_s"] >= 0 for r in meta["runs"])


def test_pngs_valid(out):
    for name in os.listdir(out):
        if name.endswith(".png"):
            data = (out / name).read_bytes()
            assert data[:8] == PNG_MAGIC, name
            assert len(data) > 10_000, name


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
    assert {"SMC", "BLSMC"} <= {a["law"] for a in abl}
    names = os.listdir(out_both)
    assert "ablations.csv" in names and "investigation.json" not in names
    assert not [n for n in names if n.endswith(".tmp") or n.startswith(".")]


def test_atomic_write_replaces_and_cleans(tmp_path, monkeypatch):
    p = report.atomic_write(tmp_path / "a.txt", "one")
    report.atomic_write(p, "two")
    assert p.read_text() == "two" and os.listdir(tmp_path) == ["a.txt"]

    def fail(src, dst):
        raise OSError("no")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        report.atomic_write(tmp_path / "b.txt", "x")
    assert os.listdir(tmp_path) == ["a.txt"]


def test_bad_arguments():
    assert cli.main(["reproduce", "--plant", "moon"]) == 1  # usage errors exit 1 (bad input)
    assert cli.main(["reproduce", "--duration", "-1"]) == 1
    with pytest.raises(ValueError, match="plant"):
        report.RunSpec("moon", "proposed")
    with pytest.raises(ValueError, match="variation"):
        report.RunSpec("printed", "proposed", variation="lots")


def test_input_gain_margin_shrinks_with_order():
    lo1, hi1 = report.input_gain_margin(1)
    lo5, hi5 = report.input_gain_margin(5)
    assert lo1 < lo5 < 1.0 < hi5 < hi1
    assert hi5 == pytest.approx(1.234, abs=0.01) and lo5 == pytest.approx(0.870, abs=0.01)
