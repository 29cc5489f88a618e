"""``flexjoint flatness-check``: the symbolic (SymPy) and numeric (jet RNEA) flatness maps compared."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ._robot_args import add_robot_arguments, robot_from_args

QUANTITIES = ("theta", "dtheta", "tau", "xi")


def compare(robot, samples: int = 100, seed: int = 0, budget_s: float | None = 120.0) -> dict:
    """Evaluate both maps at ``samples`` random states and report the differences and timings.

    Random flat-output jets (q uniform in [−π, π], derivatives standard normal), link
    disturbance jets and motor disturbance standard normal; nominal, constant parameters. ξ on the
    numeric side comes from the reverse map at the numeric forward state and torque; on the
    symbolic side from ``q⁗ − α0 τ`` with the symbolic τ.

    Returns
    -------
    dict
        ``robot, n, samples, max_abs, max_rel`` (per quantity) and ``timings_s`` (``derive``,
        ``lambdify``, ``symbolic_per_sample``, ``numeric_per_sample``, ``numeric_single``).
    """
    from .. import flatness, symbolic

    n = robot.n
    rng = np.random.default_rng(seed)
    jets = rng.normal(size=(samples, 5, n))
    jets[:, 0] = rng.uniform(-np.pi, np.pi, (samples, n))
    d1 = rng.normal(size=(samples, 3, n))
    d2 = rng.normal(size=(samples, n))

    t0 = time.perf_counter()
    flat = symbolic.derive(robot, budget_s=budget_s)
    t_derive = time.perf_counter() - t0
    t0 = time.perf_counter()
    evaluator = flat.numeric()
    t_lambdify = time.perf_counter() - t0

    evaluator(jets[:2], d1[:2], d2[:2])  # warm-up
    t0 = time.perf_counter()
    sym = evaluator(jets, d1, d2)
    t_sym = (time.perf_counter() - t0) / samples

    flatness.forward(robot, jets, d1, d2)  # warm-up (compile) of the batch and single paths
    flatness.forward(robot, jets[0], d1[0], d2[0])
    t0 = time.perf_counter()
    num = flatness.forward(robot, jets, d1, d2)
    t_num = (time.perf_counter() - t0) / samples
    t0 = time.perf_counter()
    reps = min(samples, 200)
    for k in range(reps):
        flatness.forward(robot, jets[k], d1[k], d2[k])
    t_single = (time.perf_counter() - t0) / reps

    x = np.concatenate([jets[:, 0], jets[:, 1], num.theta, num.dtheta], axis=1)
    num_xi = flatness.reverse(robot, x, num.tau, d1, d2).xi
    pairs = {"theta": (sym.theta, num.theta), "dtheta": (sym.dtheta, num.dtheta),
             "tau": (sym.tau, num.tau), "xi": (sym.xi, num_xi)}
    max_abs, max_rel = {}, {}
    for key, (a, b) in pairs.items():
        a = np.asarray(a, float).reshape(samples, n)
        d = np.abs(a - b)
        max_abs[key] = float(d.max())
        max_rel[key] = float((d / np.maximum(np.abs(b), 1.0)).max())
    return {
        "robot": robot.name, "n": n, "samples": samples, "seed": seed,
        "max_abs": max_abs, "max_rel": max_rel,
        "ops_after_cse": int(flat.operation_count()),
        "timings_s": {"derive": t_derive, "lambdify": t_lambdify,
                      "symbolic_per_sample": t_sym, "numeric_per_sample": t_num,
                      "numeric_single": t_single},
    }


def _run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    out = compare(robot, samples=args.samples, seed=args.seed, budget_s=args.budget)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"flatness check: {out['robot']} (n = {out['n']}), {out['samples']} random samples, "
          f"symbolic (SymPy, lambdified) vs numeric (jet RNEA)")
    print(f"{'quantity':<10}{'max abs diff':>16}{'max rel diff':>16}")
    for key in QUANTITIES:
        print(f"{key:<10}{out['max_abs'][key]:>16.3e}{out['max_rel'][key]:>16.3e}")
    t = out["timings_s"]
    print(f"derivation {t['derive']:.2f} s, lambdify {t['lambdify']:.2f} s, "
          f"{out['ops_after_cse']} operations after CSE")
    print(f"per sample: symbolic {t['symbolic_per_sample'] * 1e6:.1f} µs (batched), numeric "
          f"{t['numeric_per_sample'] * 1e6:.2f} µs (batched), {t['numeric_single'] * 1e6:.1f} µs "
          f"(single call)")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("flatness-check", help="compare the symbolic and numeric flatness maps",
                       description=__doc__)
    add_robot_arguments(p, positional=True)
    p.add_argument("--samples", type=int, default=100, help="random samples (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--budget", type=float, default=120.0,
                   help="symbolic derivation budget in seconds (default 120)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)
