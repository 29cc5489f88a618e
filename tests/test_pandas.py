"""``SimulationResult.to_pandas``: every column family, every joint, against the result's arrays."""

from __future__ import annotations

import numpy as np
import pandas as pd  # a test dependency: without it this file fails, it does not skip
import pytest

import flexjoint
from flexjoint import controllers, scenarios
from flexjoint.simulate import simulate

#: family → the array (T, n) it must equal, written from the result's raw fields (not through
#: the ``error``/``xi_hat`` properties, which ``to_pandas`` may use itself)
FAMILIES = {
    "q": lambda r: r.q,
    "dq": lambda r: r.dq,
    "theta": lambda r: r.theta,
    "dtheta": lambda r: r.dtheta,
    "tau_cmd": lambda r: r.tau_cmd,
    "tau": lambda r: r.tau,
    "S": lambda r: r.S,
    "tau_v": lambda r: r.tau_v,
    "xi": lambda r: r.xi,
    "q_ref": lambda r: r.ref[:, 0, :],
    "e": lambda r: r.ref[:, 0, :] - r.q,  # e = q_r − q
    "xi_hat": lambda r: r.estimates[:, :, 4],  # ξ̂_0, the fifth observer state
}


@pytest.fixture(scope="module")
def result():
    robot = flexjoint.load("paper-printed")
    sc = scenarios.paper_scenario(robot, duration=0.2)
    return simulate(robot, controllers.CSMC.from_bandwidth(robot.n), sc, log_every=7, progress=False)


def test_every_column_family_equals_its_array_for_every_joint(result):
    df = result.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert result.ok and len(result.t) == 286  # ceil(2000 steps / 7)
    assert df.index.name == "t"
    np.testing.assert_array_equal(df.index.to_numpy(), result.t)
    want = {f"{family}[{name}]" for family in FAMILIES for name in result.joint_names}
    assert set(df.columns) == want and len(df.columns) == len(want)
    for family, array in FAMILIES.items():
        values = array(result)
        assert values.shape == (len(result.t), result.n)
        for j, name in enumerate(result.joint_names):
            column = df[f"{family}[{name}]"].to_numpy()
            assert column.dtype == np.float64
            np.testing.assert_array_equal(column, values[:, j], err_msg=f"{family}[{name}]")


def test_columns_are_not_trivially_equal(result):
    """The comparison above would pass on all-zero or repeated columns; this run's are not."""
    df = result.to_pandas()
    for family in FAMILIES:
        for name in result.joint_names:
            column = df[f"{family}[{name}]"].to_numpy()
            assert np.all(np.isfinite(column)), f"{family}[{name}]"
    a, b = result.joint_names
    assert not np.array_equal(df[f"q_ref[{a}]"], df[f"q_ref[{b}]"])  # sin t vs ½ sin t + ½ sin 1.5t
    assert np.ptp(df[f"e[{a}]"]) > 0 and np.ptp(df[f"xi_hat[{b}]"]) > 0
