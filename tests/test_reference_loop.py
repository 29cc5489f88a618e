"""The whole-loop reference of benchmarks/reference_loop.py (the paper's loop on the printed plant
written inline) follows simulate's run: the same arithmetic in another order, so the two agree to
the loop's rounding sensitivity (the Table 2 reference's printed proposed cells move by up to
5e-4 relative under ±1–2 ulp of the stiffness, tests/reference/table2.json)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_loop.py"


@pytest.mark.slow
def test_reference_loop_follows_simulate(tmp_path):
    spec = importlib.util.spec_from_file_location("reference_loop", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--duration", "10", "--json", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["max_rel_cell_difference"] <= 3 * 5.1e-4  # measured 2.5e-4 (2-core machine, 2026-12-24)
    assert out["max_abs_q_difference"] <= 1e-4  # measured 2e-6 rad
    assert out["ratio"] > 0
