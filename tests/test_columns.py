"""The results table's metric column names: built and parsed by flexjoint.columns only."""

from __future__ import annotations

import pytest

from flexjoint import columns


@pytest.mark.parametrize("window", [(0.0, 10.0), (0.05, 1.5), (1e-05, 12.5), (30.0, 50.0)])
@pytest.mark.parametrize("metric", columns.WINDOW_METRICS)
@pytest.mark.parametrize("j", [0, 1, 11])
def test_per_window_names_round_trip(metric, window, j):
    name = columns.column(metric, j, window)
    assert name == f"{metric}_{window[0]:g}_{window[1]:g}_q{j + 1}"
    c = columns.parse(name)
    assert (c.metric, c.joint, c.window) == (metric, j, columns.window_label(window)) and c.name == name


@pytest.mark.parametrize("metric", columns.JOINT_METRICS)
def test_per_joint_names_round_trip(metric):
    name = columns.column(metric, 4)
    assert name == f"{metric}_q5"
    c = columns.parse(name)
    assert (c.metric, c.joint, c.window) == (metric, 4, None) and c.name == name


@pytest.mark.parametrize("name", ["case_id", "t_end", "iae_q1", "max_abs_error_last_1s_0_1_q1", "iae_0_10_q0",
                                  "iae_0_10_x1", "sat_0_10", "chattering_q1_extra", "omega_o", "iae_0_10_q01"])
def test_other_names_are_not_metric_columns(name):
    assert columns.parse(name) is None


def test_column_refuses_a_metric_with_the_wrong_kind_of_place():
    with pytest.raises(ValueError, match="iae"):
        columns.column("iae", 0)
    with pytest.raises(ValueError, match="chattering"):
        columns.column("chattering", 0, (0.0, 1.0))
    with pytest.raises(ValueError, match="rmse"):
        columns.column("rmse", 0)


def test_metric_columns_order_and_selection():
    wins = [(0.0, 10.0), (10.0, 30.0)]
    cols = columns.metric_columns(wins, 2)
    assert len(cols) == len(wins) * 3 * 2 + 3 * 2 + 1 and cols[-1] == "t_end"
    assert cols[:6] == ["iae_0_10_q1", "iae_0_10_q2", "itae_0_10_q1", "itae_0_10_q2", "sat_0_10_q1", "sat_0_10_q2"]
    table = ["case_id", "robot", *cols, "wall_time_s"]
    assert columns.select(table, "iae") == ["iae_0_10_q1", "iae_0_10_q2", "iae_10_30_q1", "iae_10_30_q2"]
    assert columns.select(table, "iae", ["10_30"]) == ["iae_10_30_q1", "iae_10_30_q2"]
    assert columns.select(table, "max_abs_error_last_1s") == ["max_abs_error_last_1s_q1", "max_abs_error_last_1s_q2"]
    assert columns.windows_of(table) == ["0_10", "10_30"] and columns.joints_of(table) == [0, 1]
