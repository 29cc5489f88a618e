"""IAE / ITAE / final error / chattering against closed forms (no simulation, fast).

The closed-form error signals, per joint:

- ``e1(t) = A sin t``: on [0, 2π), ``∫|e1| = 4A`` and ``∫ t |e1| = 4πA`` (sign changes inside);
- ``e2(t) = c exp(−a t)``: ``∫_{t0}^{t1} e2 = (c/a)(e^{−a t0} − e^{−a t1})`` and
  ``∫ (t − t0) e2 = c e^{−a t0} (1/a² − e^{−aL}(L/a + 1/a²))``, ``L = t1 − t0``.

Tolerances are the quadrature error bounds stated in :mod:`flexjoint.metrics`:
rectangle ``½ Δ L max|ė|`` (IAE), ``½ Δ L² max|ė|`` (ITAE); trapezoid ``⅛ Δ² L max|ë|`` (IAE),
``⅛ Δ² L²/2 max|ë|`` (ITAE).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexjoint import metrics as mt
from flexjoint.simulate import SimulationResult

A, C, ALPHA = 0.3, 0.05, 0.7
EPS = np.finfo(float).eps


def _errors(t: np.ndarray) -> np.ndarray:
    return np.column_stack((A * np.sin(t), C * np.exp(-ALPHA * t)))


def _exact(t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact IAE, ITAE of (e1, e2) over [t0, t1), e1 by fine adaptive-free closed form pieces."""
    L = t1 - t0
    i2 = C / ALPHA * (math.exp(-ALPHA * t0) - math.exp(-ALPHA * t1))
    w2 = C * math.exp(-ALPHA * t0) * (1 / ALPHA**2 - math.exp(-ALPHA * L) * (L / ALPHA + 1 / ALPHA**2))
    # |sin|: antiderivatives on each half period [kπ, (k+1)π)
    def F(t):  # ∫ |sin| from 0 to t
        k = math.floor(t / math.pi)
        return 2 * k + (1 - math.cos(t - k * math.pi))

    def G(t):  # ∫ s |sin s| ds from 0 to t
        k = math.floor(t / math.pi)
        total = sum((2 * j + 1) * math.pi for j in range(k))  # ∫_{jπ}^{(j+1)π} s|sin s| = (2j+1)π
        u0, u1 = k * math.pi, t
        # on [kπ, t): |sin s| = (−1)^k sin s; ∫ s sin s = sin s − s cos s
        sgn = (-1) ** k
        total += sgn * ((math.sin(u1) - u1 * math.cos(u1)) - (math.sin(u0) - u0 * math.cos(u0)))
        return total

    i1 = A * (F(t1) - F(t0))
    w1 = A * ((G(t1) - G(t0)) - t0 * (F(t1) - F(t0)))
    return np.array([i1, i2]), np.array([w1, w2])


def test_closed_form_sanity():
    i, w = _exact(0.0, 2 * math.pi)
    assert i[0] == pytest.approx(4 * A, rel=1e-12)
    assert w[0] == pytest.approx(4 * math.pi * A, rel=1e-12)


@pytest.mark.parametrize("window", [(0.0, 2 * math.pi), (1.0, 7.0), (0.3137, 5.2071)])
@pytest.mark.parametrize("delta", [1e-2, 1e-3])
def test_iae_itae_rectangle_and_trapezoid_within_bounds(window, delta):
    t0, t1 = window
    L = t1 - t0
    t = np.arange(0.0, 8.0, delta)  # covers every window and beyond
    e = _errors(t)
    ex_i, ex_w = _exact(t0, t1)
    de = np.array([A, C * ALPHA])  # max |ė| per joint
    dde = np.array([A, C * ALPHA**2])  # max |ë|
    i, w, cov = mt.integrate_abs_error(t, e, t0, t1, rule="rectangle", period=delta)
    assert cov == pytest.approx(L, abs=1e-12)
    assert np.all(np.abs(i - ex_i) <= 0.5 * delta * L * de)
    assert np.all(np.abs(w - ex_w) <= 0.5 * delta * L**2 * de)
    i, w, cov = mt.integrate_abs_error(t, e, t0, t1, rule="trapezoid")
    assert cov == pytest.approx(L, abs=1e-12)
    assert np.all(np.abs(i - ex_i) <= delta**2 / 8 * L * dde + 1e-15)
    assert np.all(np.abs(w - ex_w) <= delta**2 / 8 * L**2 / 2 * dde + 1e-15)


def test_convergence_orders():
    """Rectangle is first order (error halves with Δ), trapezoid second order (quarters)."""
    t0, t1 = 0.5, 6.5
    ex_i, ex_w = _exact(t0, t1)
    errs = {"rectangle": [], "trapezoid": []}
    for delta in (4e-3, 2e-3, 1e-3):
        t = np.arange(0.0, 7.0, delta)
        for rule in errs:
            i, w, _ = mt.integrate_abs_error(t, _errors(t), t0, t1, rule=rule, period=delta)
            errs[rule].append(np.abs(np.concatenate((i - ex_i, w - ex_w))))
    r = np.asarray(errs["rectangle"])
    p = np.asarray(errs["trapezoid"])
    # rectangle: ratio 2 (1 + O(Δ)), the O(Δ) part measured ≤ 0.12 % at Δ = 4e-3 (1 % allowed);
    # trapezoid: ratio 4 (1 + O(Δ²)) — the exact |e| of the interpolant keeps the sign changes
    # from spoiling the symmetric rule — measured ≤ 1e-6 relative (0.25 % allowed)
    assert np.all(np.abs(r[:-1] / r[1:] / 2 - 1) < 0.01)
    assert np.all(np.abs(p[:-1] / p[1:] / 4 - 1) < 0.0025)


def test_windows_are_additive_and_coverage():
    delta = 1e-3
    t = np.arange(0.0, 5.0, delta)  # the run: [0, 5), last sample 4.999
    e = _errors(t)
    whole = mt.integrate_abs_error(t, e, 0.0, 5.0, period=delta)
    a = mt.integrate_abs_error(t, e, 0.0, 1.7, period=delta)
    b = mt.integrate_abs_error(t, e, 1.7, 5.0, period=delta)
    np.testing.assert_allclose(a[0] + b[0], whole[0], rtol=1e-12)
    assert whole[2] == pytest.approx(5.0)
    # a window past the end of the data: only the covered part counts, and is reported
    i, _, cov = mt.integrate_abs_error(t, e, 4.0, 9.0, period=delta)
    assert cov == pytest.approx(1.0)
    np.testing.assert_allclose(i, mt.iae(t, e, 4.0, 5.0, period=delta), rtol=1e-12)
    # trapezoid stops at the last sample
    assert mt.integrate_abs_error(t, e, 0.0, 5.0, rule="trapezoid")[2] == pytest.approx(5.0 - delta)


def test_one_dimensional_and_validation():
    t = np.linspace(0, 1, 11)
    i = mt.iae(t, np.ones(11), 0.0, 1.0)
    assert isinstance(i, float) and i == pytest.approx(1.0)  # the 11th sample's interval lies past t1
    with pytest.raises(ValueError, match="t1 > t0"):
        mt.iae(t, np.ones(11), 1.0, 1.0)
    with pytest.raises(ValueError, match="rule"):
        mt.iae(t, np.ones(11), 0.0, 1.0, rule="simpson")
    with pytest.raises(ValueError, match="shape"):
        mt.iae(t, np.ones(10), 0.0, 1.0)
    with pytest.raises(ValueError, match="increasing"):
        mt.iae(t[::-1], np.ones(11), 0.0, 1.0)


def test_iae_of_a_constant_on_the_grid_is_exact():
    # one sample per interval: [0, 1) with Δ = 0.1 has exactly 10 samples
    t = np.arange(10) * 0.1
    assert mt.iae(t, np.full(10, 2.0), 0.0, 1.0, period=0.1) == pytest.approx(2.0, rel=1e-14)
    assert mt.itae(t, np.full(10, 2.0), 0.0, 1.0, period=0.1) == pytest.approx(1.0, rel=1e-14)


def _result(t, e, tau, dt, log_every=1, status="ok"):
    T, n = e.shape
    ref = np.zeros((T, 5, n))
    ref[:, 0] = e  # q = 0, so e = q_r − q = e
    z = np.zeros((T, n))
    return SimulationResult(
        t=t, q=z, dq=z, theta=z, dtheta=z, tau_cmd=tau.copy(), tau=tau, ref=ref,
        estimates=np.zeros((T, n, 9)), S=z, tau_v=z, true_jets=np.zeros((T, 5, n)), xi=z,
        joint_names=("j1", "j2"), status=status,
        meta={"robot": "synthetic", "controller": "none", "scenario": "closed-form", "dt": dt,
              "log_every": log_every, "wall_time_s": 0.25},
    )


def test_metrics_on_a_result_matches_closed_form_and_is_json():
    dt, every = 1e-3, 5
    delta = dt * every
    T = 2 * math.pi
    t = np.arange(0.0, T - 1e-12, delta)
    e = _errors(t)
    tau = np.column_stack((np.sin(t), 2 * np.cos(t)))
    res = _result(t, e, tau, dt, every)
    t_end = t[-1] + delta
    out = mt.metrics(res, windows=[(0.0, math.pi), (math.pi, t_end)])
    text = json.dumps(out, allow_nan=False)  # strict JSON
    back = json.loads(text)
    assert back["joint_names"] == ["j1", "j2"]
    assert back["sample_period"] == pytest.approx(delta)
    assert back["t_end"] == pytest.approx(t[-1] + delta)
    ex_i, ex_w = _exact(0.0, back["t_end"])
    de = np.array([A, C * ALPHA])
    L = back["t_end"]
    assert np.all(np.abs(np.array(back["iae"]) - ex_i) <= 0.5 * delta * L * de)
    assert np.all(np.abs(np.array(back["itae"]) - ex_w) <= 0.5 * delta * L**2 * de)
    w0, w1 = back["windows"]
    np.testing.assert_allclose(np.add(w0["iae"], w1["iae"]), back["iae"], rtol=1e-12)
    # last second: max |A sin t| on [2π − 1, 2π) is A sin(2π − 1) in magnitude; e2 at its start
    m = t >= back["t_end"] - 1.0 - 1e-12
    np.testing.assert_allclose(back["max_abs_error_last"], np.abs(e[m]).max(axis=0))
    assert back["max_abs_error_last"][1] == pytest.approx(C * math.exp(-ALPHA * t[m][0]))
    # chattering: total variation of sin over [0, t_last] is 4 − (1 − |sin t_last|)…, use the definition
    tv = np.abs(np.diff(tau, axis=0)).sum(axis=0) / (t[-1] - t[0])
    np.testing.assert_allclose(back["chattering_index"], tv, rtol=1e-12)
    assert back["wall_time_s"] == 0.25
    assert back["saturated_fraction"] == [0.0, 0.0]
    # the paper's windows clip to the run
    assert [w["t0"] for w in mt.metrics(res, windows="paper")["windows"]] == [0.0]


def test_metrics_nonfinite_become_null_and_max_error():
    """A NaN in joint 0's error (sample 3): every quantity that touches it is null in strict
    JSON, the other joint's values stay exact."""
    t = np.arange(5) * 0.1
    e = np.column_stack((np.arange(5.0), -np.arange(5.0)))
    res = _result(t, e, np.zeros((5, 2)), 0.1)
    out = mt.metrics(res, last=0.25)
    assert out["max_abs_error_last"] == [4.0, 4.0]  # samples at t ≥ 0.5 − 0.25: 0.3, 0.4
    assert out["last_interval"] == pytest.approx([0.25, 0.5])
    np.testing.assert_allclose(mt.max_abs_error(res, last=0.25), [4.0, 4.0])

    e_nan = e.copy()
    e_nan[3, 0] = np.nan
    bad = mt.metrics(_result(t, e_nan, np.zeros((5, 2)), 0.1), windows=[(0.0, 0.25)], last=0.25)
    back = json.loads(json.dumps(bad, allow_nan=False))  # strict JSON: no NaN/inf tokens
    # joint 1: |e| = 0, 1, 2, 3, 4 on intervals of 0.1 s: IAE = 0.1·10 = 1.0,
    # ITAE = Σ_k k ∫_{0.1k}^{0.1(k+1)} t dt = 0.005·Σ k(2k+1) = 0.35
    assert back["iae"][0] is None and back["iae"][1] == pytest.approx(1.0, rel=4 * EPS)
    assert back["itae"][0] is None and back["itae"][1] == pytest.approx(0.35, rel=8 * EPS)
    w = back["windows"][0]  # [0, 0.25): samples 0, 1 and half of 2's interval
    assert w["iae"][1] == pytest.approx(0.1 * 0 + 0.1 * 1 + 0.05 * 2, rel=4 * EPS)
    assert back["max_abs_error_last"] == [None, 4.0]
    assert back["max_abs_error"] == [None, 4.0]
    assert back["rms_error_last"][0] is None
    assert back["rms_error_last"][1] == pytest.approx(math.sqrt((9 + 16) / 2), rel=4 * EPS)
    # a single sample: the chattering index is undefined → null
    one = _result(t[:1], e[:1], np.zeros((1, 2)), 0.1)
    assert mt.metrics(one)["chattering_index"] == [None, None]
    assert mt.metrics(_result(t[:0], e[:0], np.zeros((0, 2)), 0.1))["iae"] is None


def test_rectangle_rule_ignores_a_nan_sample_outside_the_window():
    """Samples 0.1 s apart, e = [0, 1, 2, nan, 4], window [0, 0.25): the rectangles of the samples
    at 0, 0.1 and 0.2 cover 0.1, 0.1 and 0.05 s, so IAE = 0·0.1 + 1·0.1 + 2·0.05 = 0.2 and
    ITAE = 1·(0.2² − 0.1²)/2 + 2·(0.25² − 0.2²)/2 = 0.0375 exactly; the NaN at 0.3 s is outside."""
    from flexjoint.metrics import integrate_abs_error

    t = 0.1 * np.arange(5)
    e = np.array([0.0, 1.0, 2.0, np.nan, 4.0])
    iae, itae, covered = integrate_abs_error(t, e, 0.0, 0.25)
    assert iae == pytest.approx(0.2, rel=1e-15, abs=1e-16)  # a few roundings of 0.1-multiples
    assert itae == pytest.approx(0.0375, rel=1e-14)
    assert covered == pytest.approx(0.25, rel=1e-15)


# ----------------------------------------------------------------------------------------------
# RunMetrics: one object, the table row and metrics.json


def test_run_metrics_row_and_json_are_one_computation():
    """A 3 s run logged every 5 ms with a clipped torque: the row's IAE/ITAE per window equal
    ``integrate_abs_error`` on the samples and metrics.json's windows; the row has all three of
    Table 2's windows (NaN past the run's end) while metrics.json lists the one the run reaches;
    the saturated share equals the fraction of samples with τ_cmd ≠ τ counted directly."""
    from flexjoint.columns import column

    dt, every = 1e-3, 5
    t = np.arange(0.0, 3.0 - 1e-12, dt * every)
    e = _errors(t)
    cmd = np.column_stack((3 * np.sin(t), np.cos(t)))
    res = _result(t, e, cmd.copy(), dt, every)  # τ_cmd = cmd; τ (applied) clipped below
    res.tau[:] = np.clip(cmd, -2.0, 2.0)  # joint 1 saturates where |3 sin t| > 2
    m = mt.RunMetrics.compute(res, "paper")
    row, js = m.row(), m.to_json()
    assert js == mt.metrics(res, windows="paper")
    assert [w["t0"] for w in js["windows"]] == [0.0]  # listed: the windows the run reaches
    want_i, want_w, _ = mt.integrate_abs_error(t, e, 0.0, 10.0, period=dt * every)
    for j in range(2):
        assert row[column("iae", j, (0.0, 10.0))] == want_i[j] == js["windows"][0]["iae"][j]
        assert row[column("itae", j, (0.0, 10.0))] == want_w[j] == js["windows"][0]["itae"][j]
        assert math.isnan(row[column("iae", j, (10.0, 30.0))]) and math.isnan(row[column("itae", j, (30.0, 50.0))])
        assert math.isnan(row[column("sat", j, (10.0, 30.0))])  # no sample in that window
    sat = np.count_nonzero(np.abs(3 * np.sin(t)) > 2.0) / t.size
    assert row[column("sat", 0, (0.0, 10.0))] == pytest.approx(sat, abs=0.5 / t.size) and sat > 0.1
    assert row[column("sat", 1, (0.0, 10.0))] == 0.0
    assert js["saturated_fraction"][0] == row[column("sat", 0, (0.0, 10.0))]
    assert row["t_end"] == js["t_end"] and row[column("max_abs_tau_cmd", 0)] == np.abs(cmd[:, 0]).max()
    assert [row[column("max_abs_error_last_1s", j)] for j in range(2)] == js["max_abs_error_last"]
    assert [row[column("chattering", j)] for j in range(2)] == js["chattering_index"]


def test_run_metrics_listings_and_an_empty_run():
    t = np.arange(0.0, 1.0, 0.01)
    res = _result(t, _errors(t), np.zeros((t.size, 2)), 0.01)
    whole = mt.RunMetrics.compute(res)  # no windows: metrics.json lists the whole run
    assert whole.row().keys() >= {"t_end", "chattering_q1"} and not any(k.startswith("iae") for k in whole.row())
    w = whole.to_json()["windows"]
    assert len(w) == 1 and (w[0]["t0"], w[0]["t1"]) == (0.0, pytest.approx(1.0))
    assert w[0]["iae"] == whole.to_json()["iae"]
    given = mt.RunMetrics.compute(res, [(0.0, 0.5), (2.0, 3.0)])  # explicit: all listed, unreached null
    assert [x["t0"] for x in given.to_json()["windows"]] == [0.0, 2.0]
    assert given.to_json()["windows"][1]["iae"] == [None, None]
    with pytest.raises(ValueError, match="listed"):
        mt.RunMetrics.compute(res, listed="some")
    with pytest.raises(ValueError, match="1 s"):
        mt.RunMetrics.compute(res, last=2.0).row()
    empty = mt.RunMetrics.compute(_result(t[:0], _errors(t[:0]), np.zeros((0, 2)), 0.01), [(0.0, 1.0)])
    row = empty.row()
    assert row["t_end"] == 0.0 and all(math.isnan(v) for k, v in row.items() if k != "t_end")
    assert empty.to_json()["windows"] == [] and empty.to_json()["iae"] is None


def _tracking_result(q_r: np.ndarray, q: np.ndarray, dt: float, status: str = "ok") -> SimulationResult:
    T, n = q.shape
    ref = np.zeros((T, 5, n))
    ref[:, 0] = q_r
    z = np.zeros((T, n))
    return SimulationResult(
        t=np.arange(T) * dt, q=q, dq=z, theta=z, dtheta=z, tau_cmd=z, tau=z, ref=ref, estimates=np.zeros((T, n, 9)),
        S=z, tau_v=z, true_jets=np.zeros((T, 5, n)), xi=z, joint_names=("j1", "j2"), status=status,
        meta={"dt": dt, "log_every": 1, "steps_done": T})


def test_end_status_compares_the_last_second_with_the_motion_asked():
    """A finished run whose max |e| over the last second exceeds a joint's motion (the reference's
    peak excursion, floor MOTION_FLOOR for a joint that holds still) is "not tracking"; the joint
    named is the one with the largest error per motion; a stopped run keeps its status."""
    dt = 0.01
    t = np.arange(300) * dt
    q_r = np.stack([0.3 * np.sin(t), np.zeros_like(t)], axis=1)
    motion = np.array([np.abs(q_r[:, 0]).max(), mt.MOTION_FLOOR])
    np.testing.assert_array_equal(mt.motion(_tracking_result(q_r, q_r, dt)), motion)
    assert mt.end_status(_tracking_result(q_r, q_r.copy(), dt)) == "ok"
    last = t >= 2.0 - 1e-12
    for j, e_j in ((0, 1.05 * motion[0]), (1, 1.05 * mt.MOTION_FLOOR)):
        q = q_r.copy()
        q[last, j] -= e_j  # an error just above the motion over the last second only
        status = mt.end_status(_tracking_result(q_r, q, dt))
        assert status.startswith(f"{mt.NOT_TRACKING}: joint j{j + 1}, |e| = {e_j:.3g} rad (motion {motion[j]:.3g} rad)")
        q[last, j] += 0.1 * e_j  # 0.95 × the motion: tracking
        assert mt.end_status(_tracking_result(q_r, q, dt)) == "ok"
    q = q_r.copy()
    q[: 150, 0] -= 10 * motion[0]  # a large error that ends before the last second: ok
    assert mt.end_status(_tracking_result(q_r, q, dt)) == "ok"
    stopped = "tracking lost at t = 1 s: joint j1"
    assert mt.end_status(_tracking_result(q_r, q_r - 1.0, dt, status=stopped)) == stopped
    short = q_r[:100] - 1.0  # a 1 s run: its last second is its start, not judged
    assert mt.end_status(_tracking_result(q_r[:100], short, dt)) == "ok"
    assert mt.end_status(_tracking_result(q_r[:101], q_r[:101] - 1.0, dt)).startswith(mt.NOT_TRACKING)
    rm = mt.RunMetrics.compute(_tracking_result(q_r, q_r, dt))
    assert rm.ok and rm.to_json()["status"] == "ok"
