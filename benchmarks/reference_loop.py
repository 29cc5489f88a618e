"""A whole-loop reference: the paper's closed loop on the printed plant written inline in one
compiled function, to see how close ``flexjoint.simulate`` is to the cost of its arithmetic.

The loop is the paper's Section 4 test on the printed two-link (its M, C, G as printed, closed
form, with the true masses, K(t), J(t), d1(t), d2(t) of the paper's scenario), GPIO of order
m = 5 + CSMC with the paper's gains, the ±100 N·m saturation, RK4 at dt = 0.1 ms, from rest, the
log every 10 periods. Everything a period does is written out here — the 2×2 nominal inverse,
the law, the observer, the four plant stages — with no call, no structure and no generality: it
is the same arithmetic as ``simulate``'s period in a different order (an explicit 2×2 inverse for
the Cholesky factor and solve), so the two runs agree to the loop's rounding sensitivity, not
bit for bit. The scenario's signals are sampled once by ``Scenario.sample`` on the same grids
``simulate`` uses (the signals are the scenario's, not part of the loop's cost).

Rows: ``reference_s`` and ``simulate_s`` (the best of 5 wall times of the same ``--duration`` run,
the two sides alternating, after one run of each that loads the compiled code),
``ratio = simulate_s / reference_s`` (target ≤ 2.5), and the Table 2 cells of both runs (IAE
and ITAE per window the run reaches, the rectangle rule on the log grid) with their largest
relative difference.

Run: ``python benchmarks/reference_loop.py [--duration 10] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from numba import njit

import flexjoint
from flexjoint import _io, controllers, paper, scenarios
from flexjoint.controllers import P_H0, P_H1, P_H2, P_H3, P_LAMBDA
from flexjoint.simulate import initial_state, simulate

LOG_EVERY = 10
#: Timed runs of each side, alternating (the best of each is reported).
ROUNDS = 5


@njit(cache=True, error_model="numpy", fastmath=False)
def _printed_loop(x, z, ref, K, J, S, d1, d2, nominal, K0, J0, B, Ad, Bd, H, lam, limit, dt, log_q):
    """The whole loop of ``ref.shape[0]`` periods (2 joints, GPIO order 9), in place on ``x``
    and ``z``; the link positions every ``LOG_EVERY`` periods into ``log_q``."""
    m1, m2, l1, l2, g = nominal[0], nominal[1], nominal[2], nominal[3], nominal[4]
    tau_v0, tau_v1 = 0.0, 0.0
    zn = np.empty((2, 9))
    st = np.empty((4, 8))
    xs = np.empty(8)
    tau = np.empty(2)
    u = np.empty(2)
    h = dt
    for k in range(ref.shape[0]):
        y0, y1 = x[0], x[1]
        if k % LOG_EVERY == 0:
            log_q[k // LOG_EVERY, 0] = y0
            log_q[k // LOG_EVERY, 1] = y1
        # nominal M0(y) of the printed model and its inverse
        a = (m1 + m2) * l1 * l1
        b = m1 * l1 * l2 * np.cos(y0 - y1)
        d = m2 * l2 * l2
        det = a * d - b * b
        # the law: τ_eq (eq. 13), v = τ_eq + τ_v, τ = diag(J0/K0) M0 v, saturated
        te0 = (ref[k, 4, 0] + H[3, 0] * (ref[k, 3, 0] - z[0, 3]) + H[2, 0] * (ref[k, 2, 0] - z[0, 2])
               + H[1, 0] * (ref[k, 1, 0] - z[0, 1]) + H[0, 0] * (ref[k, 0, 0] - y0) - z[0, 4])
        te1 = (ref[k, 4, 1] + H[3, 1] * (ref[k, 3, 1] - z[1, 3]) + H[2, 1] * (ref[k, 2, 1] - z[1, 2])
               + H[1, 1] * (ref[k, 1, 1] - z[1, 1]) + H[0, 1] * (ref[k, 0, 1] - y1) - z[1, 4])
        v0, v1 = te0 + tau_v0, te1 + tau_v1
        c0 = J0[0] / K0[0] * (a * v0 + b * v1)
        c1 = J0[1] / K0[1] * (b * v0 + d * v1)
        tau[0] = min(limit[0], max(-limit[0], c0))
        tau[1] = min(limit[1], max(-limit[1], c1))
        # u = α0 τ = M0⁻¹ (K0/J0 ∘ τ); the CSMC update with the applied torque
        w0, w1 = K0[0] / J0[0] * tau[0], K0[1] / J0[1] * tau[1]
        u[0] = (d * w0 - b * w1) / det
        u[1] = (a * w1 - b * w0) / det
        tau_v0 += dt * lam[0] * np.sign(te0 - u[0])
        tau_v1 += dt * lam[1] * np.sign(te1 - u[1])
        # the GPIO sample
        for j in range(2):
            yj = y0 if j == 0 else y1
            for r in range(9):
                acc = Bd[j, r, 0] * u[j] + Bd[j, r, 1] * yj
                for c in range(9):
                    acc += Ad[j, r, c] * z[j, c]
                zn[j, r] = acc
        for j in range(2):
            for r in range(9):
                z[j, r] = zn[j, r]
        # the printed plant by RK4, the true signals at the stage times (grid points 2k, 2k+1, 2k+2)
        for s in range(4):
            gi = 2 * k + (0 if s == 0 else (2 if s == 3 else 1))
            for i in range(8):
                xs[i] = x[i] if s == 0 else x[i] + (h if s == 3 else 0.5 * h) * st[s - 1, i]
            q0, q1, qd0, qd1 = xs[0], xs[1], xs[2], xs[3]
            M1, M2 = m1 * S[gi, 0], m2 * S[gi, 1]
            A = (M1 + M2) * l1 * l1
            Bm = M1 * l1 * l2 * np.cos(q0 - q1)
            D = M2 * l2 * l2
            cc = M2 * l1 * l2 * np.sin(q1 - q0)
            G0 = -(M1 + M2) * l1 * l1
            G1 = -M2 * l2 * g * np.sin(q1)
            sp0 = K[gi, 0] * (xs[4] - q0)
            sp1 = K[gi, 1] * (xs[5] - q1)
            r0 = sp0 + d1[gi, 0] - (-cc * qd1) * qd1 - G0
            r1 = sp1 + d1[gi, 1] - (-cc * qd0) * qd0 - G1
            dt_ = A * D - Bm * Bm
            st[s, 0], st[s, 1] = qd0, qd1
            st[s, 2] = (D * r0 - Bm * r1) / dt_
            st[s, 3] = (A * r1 - Bm * r0) / dt_
            st[s, 4], st[s, 5] = xs[6], xs[7]
            st[s, 6] = (tau[0] + d2[gi, 0] - B[0] * xs[6] - sp0) / J[gi, 0]
            st[s, 7] = (tau[1] + d2[gi, 1] - B[1] * xs[7] - sp1) / J[gi, 1]
        for i in range(8):
            x[i] += h / 6.0 * (st[0, i] + 2.0 * st[1, i] + 2.0 * st[2, i] + st[3, i])


def _state_order(x):
    """flexjoint's x = (q, q̇, θ, θ̇) in the reference's order (q0, q1, q̇0, q̇1, θ0, θ1, θ̇0, θ̇1): the same."""
    return np.array(x, dtype=float)


def reference_run(robot, scenario, duration: float):
    """The inline loop over ``duration``: (link positions on the log grid, wall time [s])."""
    dt = scenario.dt
    steps = round(duration / dt)
    c = controllers.CSMC.from_bandwidth(robot.n)
    obs = c.make_observer(robot.n, dt)
    tk = dt * np.arange(steps)
    th = (dt / 2) * np.arange(2 * steps + 1)
    ref = np.ascontiguousarray(np.moveaxis(scenario.sample(tk, robot, reference=True, plant=False).reference_jets, 0, 1))
    smp = scenario.sample(th, robot, reference=False, plant=True, d1_order=0)
    p = robot.links.params
    nominal = np.array([p["m1"], p["m2"], p["l1"], p["l2"], p["g"]])
    H = np.ascontiguousarray(c.params[[P_H0, P_H1, P_H2, P_H3]])
    args = (ref, np.ascontiguousarray(smp.stiffness), np.ascontiguousarray(smp.motor_inertia),
            np.ascontiguousarray(smp.mass_scale), np.ascontiguousarray(smp.d1_jets[0]),
            np.ascontiguousarray(smp.d2), nominal, np.array(robot.K, float), np.array(robot.J, float),
            np.array(robot.B, float), np.ascontiguousarray(obs.Ad), np.ascontiguousarray(obs.Bd), H,
            np.ascontiguousarray(c.params[P_LAMBDA]), np.array(scenario.torque_limits, float), dt)
    x0 = _state_order(initial_state(robot, scenario, "rest"))
    log_q = np.empty(((steps + LOG_EVERY - 1) // LOG_EVERY, 2))
    t = time.perf_counter()
    _printed_loop(x0.copy(), obs.initial_state(x0[:2]), *args, log_q)
    return log_q, time.perf_counter() - t


def _cells(q, qr, t, windows):
    """IAE and ITAE per window (rectangle rule on the log grid), joints q1, q2."""
    dt = t[1] - t[0]
    out = {}
    for t0, t1 in windows:
        w = (t >= t0 - 1e-12) & (t < t1 - 1e-12)
        e = np.abs(qr[w] - q[w])
        out[f"{t0:g}-{t1:g}"] = {"iae": (e.sum(axis=0) * dt).tolist(),
                                 "itae": (((t[w] - t0)[:, None] * e).sum(axis=0) * dt).tolist()}
    return out


def measure(duration: float = 10.0) -> dict:
    """The reference and ``simulate`` over ``duration`` [s] in this process, the best of
    :data:`ROUNDS` interleaved runs each: the report's fields (times, ratio, Table 2 cells,
    differences; no machine). ``benchmarks/bench_simulate.py`` calls it too."""
    robot = flexjoint.load("paper-printed")
    scenario = scenarios.paper_scenario(robot)
    c = controllers.CSMC.from_bandwidth(robot.n)

    def sim():
        return simulate(robot, c, scenario, duration=duration, log_every=LOG_EVERY, compute_xi=False,
                        progress=False, start="rest")

    reference_run(robot, scenario, 0.01)  # load the compiled code
    sim()
    best_ref = best_sim = np.inf
    q_ref = res = None
    for _ in range(ROUNDS):  # interleaved: a change of the machine's speed moves both sides
        q_ref, wall = reference_run(robot, scenario, duration)
        best_ref = min(best_ref, wall)
        t = time.perf_counter()
        res = sim()
        best_sim = min(best_sim, time.perf_counter() - t)
    windows = [w for w in paper.WINDOWS if w[0] < duration]
    windows = [(w[0], min(w[1], duration)) for w in windows]
    qr = res.ref[:, 0]
    ours = _cells(res.q, qr, res.t, windows)
    inline = _cells(q_ref[: res.t.size], qr, res.t, windows)
    rel = max(abs(a - b) / abs(b) for w in ours for m in ("iae", "itae") for a, b in zip(inline[w][m], ours[w][m]))
    return {"duration_s": duration, "reference_s": best_ref, "simulate_s": best_sim,
            "ratio": best_sim / best_ref, "cells_simulate": ours, "cells_reference": inline,
            "max_rel_cell_difference": rel,
            "max_abs_q_difference": float(np.abs(q_ref[: res.t.size] - res.q).max())}


def summary(out: dict) -> str:
    """One line of :func:`measure`'s result."""
    return (f"printed plant, paper scenario {out['duration_s']:g} s: whole-loop reference "
            f"{out['reference_s']:.3f} s, simulate {out['simulate_s']:.3f} s, ratio {out['ratio']:.2f}; "
            f"Table 2 cells agree to {out['max_rel_cell_difference']:.2g} (relative), max |Δq| "
            f"{out['max_abs_q_difference']:.2g} rad")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--json", type=Path, default=Path(__file__).with_name("results") / "reference_loop.json")
    args = ap.parse_args(argv)
    out = measure(args.duration)
    out.update({"machine": _io.machine(), "load_average": list(os.getloadavg()), "versions": _io.versions(),
                "command": f"python benchmarks/reference_loop.py --duration {args.duration:g}"})
    print(summary(out))
    _io.write_json(args.json, out)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
