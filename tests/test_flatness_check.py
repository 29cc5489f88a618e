"""Symbolic vs numeric flatness: on random samples (the CLI) and along a simulated trajectory of
the true plant with the paper's time-varying parameters and disturbances."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import flexjoint
from flexjoint import cli, controllers, flatness, scenarios, signals, simulate, symbolic


@pytest.mark.parametrize("name", ["two-link", "paper-printed"])
def test_cli_json_symbolic_equals_numeric(name, capsys):
    assert cli.main(["flatness-check", name, "--samples", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == name and out["n"] == 2 and out["samples"] == 30
    assert set(out["max_abs"]) == set(out["max_rel"]) == {"theta", "dtheta", "tau", "xi"}
    assert set(out["timings_s"]) >= {"derive", "lambdify", "symbolic_per_sample",
                                     "numeric_per_sample"}
    for key, value in out["max_rel"].items():
        assert value <= 1e-9, (key, value)


def test_cli_table(capsys):
    assert cli.main(["flatness-check", "--samples", "10"]) == 0
    text = capsys.readouterr().out
    assert "theta" in text and "xi" in text and "µs" in text


def test_symbolic_xi_equals_reverse_map_xi_on_a_simulated_trajectory():
    """Paper's K(t), J(t), mass(t), d1 = 2d(t), d2 = 7d(t) all active: the symbolic map with rate
    terms, evaluated on the logged true jets, gives the applied torque and the same ξ as the
    exact reverse map of the logged state (≤ 1e-8 relative)."""
    robot = flexjoint.load()
    base = scenarios.paper_scenario(robot)
    bump = signals.PaperBump()
    sc = dataclasses.replace(base, d1=signals.Scaled(bump, [2.0, 2.0]),
                             d2=signals.Scaled(bump, [7.0, 7.0]), duration=2.0)
    ctl = controllers.CSMC.from_bandwidth(2)
    res = simulate.simulate(robot, ctl, sc, log_every=200)
    assert res.ok
    t = res.t
    plant = sc.true_plant(robot)
    params = flatness.parameters_of(plant, t)
    d1j = np.moveaxis(sc.d1.jets(t, 2), 0, 1)
    sym = symbolic.derive(robot, time_varying=True).numeric()
    out = sym(res.true_jets, d1j, sc.d2(t), params=params)
    scale_tau = np.abs(res.tau).max()
    assert np.abs(out.tau - res.tau).max() <= 1e-9 * scale_tau
    rel = np.abs(out.xi - res.xi).max() / np.abs(res.xi).max()
    assert rel <= 1e-8, rel
    # the rate terms matter here: a constant-parameter derivation misses them
    frozen = symbolic.derive(robot).numeric()
    p0 = flatness.FlatParameters(K=params.K[:, :1], J=params.J[:, :1], B=params.B,
                                 s=params.s[:, :1])
    off = frozen(res.true_jets, d1j[:, :1], sc.d2(t), params=p0)
    assert np.abs(off.xi - res.xi).max() / np.abs(res.xi).max() > 1e3 * max(rel, 1e-12)
