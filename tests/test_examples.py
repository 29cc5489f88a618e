"""The example scripts of examples/ run as a user would run them (each in a fresh interpreter)
and say what their docstring promises."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, tmp_path) -> str:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run([sys.executable, str(EXAMPLES / name)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.slow
def test_own_plant_example(tmp_path):
    out = _run("plot_07_own_plant.py", tmp_path)
    assert "ok NumpyPlant" in out and "10000 periods" in out


@pytest.mark.slow
def test_mujoco_example(tmp_path):
    pytest.importorskip("mujoco")
    out = _run("plot_08_mujoco.py", tmp_path)
    diff = float(out.rsplit("engines: ", 1)[1].split()[0])
    assert "MuJoCo    ok" in out and diff < 1e-4  # the same loop on two engines (measured 1.2e-6 rad)
