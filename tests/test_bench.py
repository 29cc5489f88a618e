"""The scaling benchmark (flexjoint.bench, ``flexjoint bench``): exponent fitting, timing helper,
and a small but complete run through the CLI producing the JSON the issue asks for."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flexjoint import bench, cli


def test_fit_exponent_recovers_known_exponent():
    rng = np.random.default_rng(7)
    n = np.array([2, 3, 4, 6, 8, 16, 32, 64])
    for p in (0.5, 1.0, 1.3, 3.0):
        cost = 2.5 * n**p * np.exp(rng.normal(0.0, 0.02, n.size))  # 2 % multiplicative noise
        fit = bench.fit_exponent(n, cost)
        assert fit is not None and fit["n"] == [8, 16, 32, 64] and fit["range"] == [8, 64]
        assert abs(fit["exponent"] - p) < 0.05
        assert fit["r2"] > 0.99
        exact = bench.fit_exponent(n, 2.5 * n.astype(float) ** p, n_range=None)
        assert np.isclose(exact["exponent"], p, atol=1e-12) and np.isclose(exact["prefactor"], 2.5)


def test_fit_exponent_skips_missing_and_needs_two_points():
    n = [2, 8, 16, 32, 64]
    fit = bench.fit_exponent(n, [1.0, 8.0, None, float("nan"), 64.0])
    assert fit["n"] == [8, 64] and np.isclose(fit["exponent"], 1.0)
    assert bench.fit_exponent(n, [1.0, 8.0, None, None, None]) is None
    assert bench.fit_exponent([8, 8], [1.0, 2.0]) is None


def test_time_call_statistics():
    calls = []
    st = bench.time_call(lambda: calls.append(1), repeats=4, min_time=1e-3, per=2.0)
    assert {"median", "p25", "p75", "min", "max", "repeats", "loops"} <= set(st)
    assert st["repeats"] == 4 and st["min"] <= st["median"] <= st["max"]
    assert len(calls) >= 1 + 4 * st["loops"]


def test_config_validation():
    with pytest.raises(ValueError, match="chain_kinds"):
        bench.BenchConfig.preset(True, chain_kinds=("tree",))
    with pytest.raises(ValueError, match="repeats"):
        bench.BenchConfig.preset(True, repeats=1)
    with pytest.raises(ValueError, match="unknown BenchConfig field"):
        bench.BenchConfig.preset(True, colour="red")
    q = bench.BenchConfig.preset(True)
    assert q.quick and q.symbolic_budget_s == bench.QUICK_SYMBOLIC_BUDGET_S


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """One small run through the CLI: spatial chains n = 2, 8, 10, panda, symbolic budget 10 s
    (n = 2 derives: ≈ 1 s quiet, 4–5 s on a loaded 2-core machine; n = 8 runs out of budget: its
    derive + lambdify take ≈ 45 s quiet; n = 10 is skipped)."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    code = cli.main(["bench", "--quick", "--ns", "2,8,10", "--kinds", "spatial", "--arms", "panda",
                     "--budget", "10", "--repeats", "3", "--json", str(out), "--quiet"])
    assert code == 0
    return out, json.loads(out.read_text())


@pytest.mark.slow  # the whole small benchmark: ≈ 1 min quiet, 2–3 min on a loaded 2-core machine
def test_json_has_required_keys_and_types(small_run):
    path, data = small_run
    for key in ("machine", "versions", "command", "results", "exponents"):
        assert key in data
    assert "bench" in data["command"] and "--quick" in data["command"]
    assert data["machine"]["cpu_count"] >= 1 and data["versions"]["numpy"]
    assert isinstance(data["wall_time_s"], float) and data["wall_time_s"] > 0
    rows = {r["robot"]: r for r in data["results"]}
    assert list(rows) == ["spatial-chain-2", "spatial-chain-8", "spatial-chain-10", "panda"]
    for r in rows.values():
        assert isinstance(r["n"], int)
        for key in ("numeric_us_per_sample", "numeric_batched_us_per_sample", "step_us"):
            assert isinstance(r[key], float) and r[key] > 0, key
        for key in ("symbolic_derive_s", "symbolic_us_per_sample"):
            assert r[key] is None or (isinstance(r[key], float) and r[key] > 0), key
        assert r["symbolic_ops"] is None or isinstance(r["symbolic_ops"], int)
        assert r["timing_numeric"]["repeats"] == 3
        assert isinstance(r["track_status"], str)
    assert rows["panda"]["n"] == 7
    two = rows["spatial-chain-2"]
    assert two["track_status"] == "ok" and two["track_steps_done"] == two["track_steps"]
    assert 0 < two["track_max_abs_error_rad"] < 1.0  # the tracking error is logged and small
    for key in ("numeric", "step"):
        assert isinstance(data["exponents"][key], float)  # fitted on n = 8, 10


@pytest.mark.slow  # the whole small benchmark: ≈ 1 min quiet, 2–3 min on a loaded 2-core machine
def test_symbolic_budget_stops_the_sweep(small_run):
    _, data = small_run
    rows = {r["robot"]: r for r in data["results"]}
    two = rows["spatial-chain-2"]
    assert two["symbolic_status"] == "ok" and two["symbolic_ops"] > 0
    assert two["symbolic_derive_s"] > 0 and two["symbolic_us_per_sample"] > 0
    assert two["symbolic_max_rel_err"] < 1e-9  # the lambdified map agrees with the numeric one
    assert rows["spatial-chain-8"]["symbolic_status"] == "budget"
    assert rows["spatial-chain-8"]["symbolic_derive_s"] is None
    assert rows["spatial-chain-10"]["symbolic_status"] == "skipped"
    chain = data["symbolic"]["chains"]["spatial"]
    assert chain["stopped_at"] == 8 and chain["largest_within_budget"] == 2
    assert data["symbolic"]["budget_s"] == 10.0


@pytest.mark.slow  # the whole small benchmark: ≈ 1 min quiet, 2–3 min on a loaded 2-core machine
def test_plot_and_table_written(small_run):
    path, data = small_run
    png = path.with_suffix(".png")
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = bench.markdown_table(data)
    assert table.count("\n") == 1 + len(data["results"]) and "| panda | 7 |" in table
    assert any("exponents" in line for line in bench.summary_lines(data))
    assert not list(path.parent.glob("*.tmp"))  # atomic writes leave no temp files
