"""Symbolic vs numeric flatness: on random samples (the CLI) and along a simulated trajectory of
the true plant with the paper's time-varying parameters and disturbances."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import flexjoint
from flexjoint import cli, controllers, flatness, scenarios, signals, simulate, symbolic

EPS = np.finfo(float).eps


@pytest.mark.parametrize("name", ["two-link", "paper-printed"])
def test_cli_json_symbolic_equals_numeric(name, capsys):
    assert cli.main(["flatness-check", name, "--samples", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == name and out["n"] == 2 and out["samples"] == 30
    assert set(out["max_abs"]) == set(out["max_rel"]) == {"theta", "dtheta", "tau", "xi"}
    assert set(out["timings_s"]) >= {"derive", "lambdify", "symbolic_per_sample",
                                     "numeric_per_sample"}
    # Bound from the computation on the same random states (the CLI's generator, seed 0): the
    # maps differ by rounding, amplified by M's conditioning κ(M) in the solves; ξ = q⁗ − α0τ
    # cancels terms of size |α0||τ| + |q⁗|, so its elementwise error (relative to max(|ξ|, 1),
    # the CLI's measure) is bounded by 64 ε κ(M) (|α0||τ| + |q⁗|) / max(|ξ|, 1), the others by
    # 64 ε κ(M) (64: a generous count of rounding steps). Measured (30 samples): two-link ξ 5e-14
    # against a bound 5e-11, θ, θ̇, τ ≤ 1.4e-15 against 6e-13; printed ξ 2e-13 against 8e-13.
    robot = flexjoint.load(name)
    jets, d1, d2 = _samples(robot.n, 30, 0)
    fw = flatness.forward(robot, jets, d1, d2)
    x = np.concatenate([jets[:, 0], jets[:, 1], fw.theta, fw.dtheta], axis=1)
    xi = flatness.reverse(robot, x, fw.tau, d1, d2).xi
    kappa = np.array([np.linalg.cond(robot.mass_matrix(q)) for q in jets[:, 0]])[:, None]
    cancel = np.array([np.abs(flatness.alpha(robot, q)) @ np.abs(t) for q, t in zip(jets[:, 0], fw.tau)])
    bound = {k: 64 * EPS * kappa.max() for k in ("theta", "dtheta", "tau")}
    bound["xi"] = 64 * EPS * (kappa * (cancel + np.abs(jets[:, 4])) / np.maximum(np.abs(xi), 1.0)).max()
    for key, value in out["max_rel"].items():
        assert value <= bound[key], (key, value, bound[key])


def test_cli_table(capsys):
    assert cli.main(["flatness-check", "--samples", "10"]) == 0
    text = capsys.readouterr().out
    assert "theta" in text and "xi" in text and "µs" in text


def test_symbolic_xi_equals_reverse_map_xi_on_a_simulated_trajectory():
    """Paper's K(t), J(t), mass(t), d1 = 2d(t), d2 = 7d(t) all active: the symbolic map with rate
    terms, evaluated on the logged true jets, gives the applied torque and the same ξ as the
    exact reverse map of the logged state (to rounding amplified by κ(M), bounds below)."""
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
    # Bounds from the computation: rounding amplified by κ(M) along the logged trajectory, and for
    # ξ = q⁗ − α0τ the cancellation of terms of size |α0||τ| (64: a generous count of rounding
    # steps). Measured: τ 3.7e-15 relative to max |τ| (bound 6.5e-13 with κ ≤ 46), ξ 4.0e-16
    # relative to max |ξ| (bound ≈ 6.5e-13 · max|α0||τ| / max|ξ|).
    kappa = max(np.linalg.cond(robot.mass_matrix(q)) for q in res.true_jets[:, 0])
    cancel = max((np.abs(flatness.alpha(robot, q)) @ np.abs(u)).max()
                 for q, u in zip(res.true_jets[:, 0], res.tau))
    scale_tau = np.abs(res.tau).max()
    assert np.abs(out.tau - res.tau).max() <= 64 * EPS * kappa * scale_tau
    rel = np.abs(out.xi - res.xi).max() / np.abs(res.xi).max()
    assert rel <= 64 * EPS * kappa * max(cancel / np.abs(res.xi).max(), 1.0), rel
    # the rate terms matter here: a constant-parameter derivation misses them
    frozen = symbolic.derive(robot).numeric()
    p0 = flatness.FlatParameters(K=params.K[:, :1], J=params.J[:, :1], B=params.B,
                                 s=params.s[:, :1])
    off = frozen(res.true_jets, d1j[:, :1], sc.d2(t), params=p0)
    assert np.abs(off.xi - res.xi).max() / np.abs(res.xi).max() > 1e3 * max(rel, 1e-12)


def _samples(n: int, samples: int, seed: int):
    """The random states flatness_check.compare draws (same generator, same order)."""
    rng = np.random.default_rng(seed)
    jets = rng.normal(size=(samples, 5, n))
    jets[:, 0] = rng.uniform(-np.pi, np.pi, (samples, n))
    d1 = rng.normal(size=(samples, 3, n))
    d2 = rng.normal(size=(samples, n))
    return jets, d1, d2


@pytest.mark.parametrize("rel", [1e-3, -0.2])
def test_disagreeing_maps_exit_3_and_the_difference_is_the_perturbation(rel, capsys):
    """A symbolic side built with K·(1 + rel) must fail the check (exit 3, one line on stderr).

    Oracle for the size: θ = q + K⁻¹(ID − d1) is linear in K⁻¹, so with K' = K(1 + rel) the
    symbolic θ' differs from the numeric θ by exactly (θ − q)·rel/(1 + rel); the test computes
    that from the numeric map on the same random states. Tolerance 1e-9 relative: the two maps
    agree to ~1e-14 unperturbed (the unperturbed test above), far below the perturbation."""
    code = cli.main(["flatness-check", "--samples", "20", "--json", "--perturb-symbolic", str(rel)])
    cap = capsys.readouterr()
    assert code == 3
    out = json.loads(cap.out, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert out["agree"] is False and out["tolerance"] == 1e-8
    lines = [line for line in cap.err.splitlines() if line.strip()]
    assert len(lines) == 1 and "disagree" in lines[0] and "--tolerance" in lines[0]
    assert "theta" in lines[0] and "Traceback" not in cap.err
    robot = flexjoint.load()
    jets, d1, d2 = _samples(robot.n, 20, 0)
    num = flatness.forward(robot, jets, d1, d2)
    expected = np.abs(num.theta - jets[:, 0]).max() * abs(rel) / (1 + rel)
    # the difference of two θ of size max|θ| carries their rounding, 8 ε max|θ| (measured
    # relative error 1.9e-13 at rel = 1e-3 against a bound of 7.3e-12; 1e-15 against 2.9e-14
    # at rel = −0.2)
    slack = 8 * EPS * np.abs(num.theta).max() / expected
    assert out["max_abs"]["theta"] == pytest.approx(expected, rel=slack)


def test_a_different_robot_on_the_symbolic_side_disagrees():
    """compare() against a deliberately different plant (the printed one) finds a large
    difference in τ: the printed G1 is a constant, the physical one a function of q."""
    from flexjoint.commands import flatness_check

    physical, printed = flexjoint.load(), flexjoint.load("paper-printed")
    out = flatness_check.compare(physical, samples=10, symbolic_robot=printed)
    assert out["max_rel"]["tau"] > 1e-2 > flatness_check.TOLERANCE


def test_tolerance_is_the_switch(capsys):
    """The unperturbed two-link passes at the default tolerance and fails at one below its
    measured difference (so the exit code follows --tolerance, not a fixed verdict)."""
    assert cli.main(["flatness-check", "--samples", "10", "--json"]) == 0
    worst = max(json.loads(capsys.readouterr().out)["max_rel"].values())
    assert 0 < worst <= 1e-12
    assert cli.main(["flatness-check", "--samples", "10", "--json", "--tolerance",
                     f"{worst / 2:.3e}"]) == 3
    capsys.readouterr()
