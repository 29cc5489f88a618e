"""Figures of a short closed-loop run: layout of the paper's Figs. 3–6, valid PNG, atomic save."""

from __future__ import annotations

import os

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure

import flexjoint
from flexjoint import controllers, plots, scenarios
from flexjoint.simulate import simulate

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result():
    robot = flexjoint.load("paper-printed")
    sc = scenarios.paper_scenario(robot, duration=0.5)
    return simulate(robot, controllers.CSMC.from_bandwidth(2), sc, log_every=10, progress=False)


def test_tracking_figure_layout(result):
    fig = plots.tracking_figure(result)
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 3
    # (a) q and q_r per joint, (b) e per joint, (c) tau per joint
    assert [len(ax.get_lines()) for ax in axes] == [2 * result.n, result.n, result.n]
    a, b, c = axes
    np.testing.assert_array_equal(a.get_lines()[0].get_ydata(), result.ref[:, 0, 0])
    np.testing.assert_array_equal(b.get_lines()[1].get_ydata(), result.error[:, 1])
    np.testing.assert_array_equal(c.get_lines()[0].get_ydata(), result.tau[:, 0])


def test_estimates_figure_layout(result):
    fig = plots.estimates_figure(result)
    axes = fig.get_axes()
    assert len(axes) == 5
    assert all(len(ax.get_lines()) == 2 * result.n for ax in axes)
    # panel k>0: true jet (dashed) then the estimate, for joint 1
    for k in (1, 2, 3):
        true, hat = axes[k].get_lines()[:2]
        np.testing.assert_array_equal(true.get_ydata(), result.true_jets[:, k, 0])
        np.testing.assert_array_equal(hat.get_ydata(), result.estimates[:, 0, k])
    true, hat = axes[4].get_lines()[:2]
    np.testing.assert_array_equal(true.get_ydata(), result.xi[:, 0])
    np.testing.assert_array_equal(hat.get_ydata(), result.xi_hat[:, 0])


def test_result_plot_dispatch(result):
    assert len(result.plot("tracking").get_axes()) == 3
    assert len(result.plot("estimates").get_axes()) == 5
    with pytest.raises(ValueError, match="kind"):
        result.plot("bode")


def test_save_figure_png_atomic(result, tmp_path):
    fig = plots.tracking_figure(result)
    path = plots.save_figure(fig, tmp_path / "sub" / "fig.png", dpi=50)
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    # it decodes, at the figure's size × dpi pixels, and is not blank
    img = matplotlib.image.imread(path)
    width, height = fig.get_size_inches() * 50
    assert img.shape[:2] == (round(height), round(width))
    assert np.unique(img.reshape(-1, img.shape[-1]), axis=0).shape[0] > 2
    assert os.listdir(path.parent) == ["fig.png"]
    # overwriting keeps one file and no temporary
    plots.save_figure(plots.estimates_figure(result), path)
    assert os.listdir(path.parent) == ["fig.png"]
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_save_figure_failure_leaves_nothing(tmp_path, monkeypatch):
    fig = Figure()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", boom)
    with pytest.raises(RuntimeError):
        plots.save_figure(fig, tmp_path / "x.png")
    assert os.listdir(tmp_path) == []


def _curve_figure(k: int) -> Figure:
    """A small figure that differs with ``k`` and records which process drew it."""
    fig = Figure(figsize=(2, 2))
    ax = fig.add_subplot()
    ax.plot(np.sin(np.linspace(0.0, 1.0 + k, 50)))
    with open(os.environ["FLEXJOINT_TEST_PIDS"], "a") as fh:
        fh.write(f"{os.getpid()}\n")
    return fig


def _failing_figure() -> Figure:
    raise ValueError("this figure cannot be drawn")


def test_report_figures_drawn_on_forked_processes_are_the_same_bytes(tmp_path, monkeypatch):
    """``report.pngs`` draws on two forked processes where it can: the PNGs are byte for byte
    the ones drawn here, in order, and they were drawn in other processes; a draw that fails
    raises its own error (no silent fallback)."""
    from functools import partial

    from flexjoint import report

    if not report._forkable():
        pytest.skip("no fork or fewer than two usable cores: pngs draws here")
    pids = tmp_path / "pids"
    monkeypatch.setenv("FLEXJOINT_TEST_PIDS", str(pids))
    draws = [partial(_curve_figure, k) for k in range(4)]
    forked = report.pngs(draws)
    drew = set(pids.read_text().split())
    assert drew and str(os.getpid()) not in drew
    with pytest.raises(ValueError, match="cannot be drawn"):
        report.pngs([draws[0], _failing_figure])
    monkeypatch.setattr(report, "_forkable", lambda: False)
    here = report.pngs(draws)
    assert [p[:8] for p in here] == [PNG_MAGIC] * 4 and len(set(here)) == 4
    assert forked == here
