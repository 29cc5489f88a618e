"""``flexjoint flatness-check``: the symbolic (SymPy) and numeric (jet RNEA) flatness maps compared.

Both maps are evaluated at random states; the command prints the largest absolute and relative
differences of θ, θ̇, τ and ξ. Exit codes: 0 when every relative difference is within
--tolerance, 3 when the maps disagree beyond it (one line on stderr names the quantities), 1 for
bad input (a robot without spring-motor data, --samples < 1, a --budget too small for the
derivation, …).
"""

from __future__ import annotations

import argparse
import re
import sys
import time

import numpy as np

from .. import _io
from ..errors import EXIT_OK, EXIT_RUN_FAILED, InvalidArgument
from ._robot_args import (add_robot_arguments, finite_float, nonnegative_int, positive_float,
                          positive_int, robot_from_args)
from ..robot import FlexibleJointRobot

QUANTITIES = ("theta", "dtheta", "tau", "xi")


def compare(robot, samples: int = 100, seed: int = 0, budget_s: float | None = 120.0, *,
            symbolic_robot=None) -> dict:
    """Evaluate both maps at ``samples`` random states and report the differences and timings.

    ``symbolic_robot`` (default: ``robot``) is the robot the symbolic side is derived for; a
    different one (:func:`perturbed`) makes the comparison fail on purpose.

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
    from .. import flatness, symbolic  # lazy: CLI start-up

    n = robot.n
    rng = np.random.default_rng(seed)
    jets = rng.normal(size=(samples, 5, n))
    jets[:, 0] = rng.uniform(-np.pi, np.pi, (samples, n))
    d1 = rng.normal(size=(samples, 3, n))
    d2 = rng.normal(size=(samples, n))

    t0 = time.perf_counter()
    flat = symbolic.derive(robot if symbolic_robot is None else symbolic_robot, budget_s=budget_s)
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


#: Default --tolerance: the largest accepted relative difference max|a − b| / max(|b|, 1) between the
#: two maps. Both evaluate the same closed-form expressions in double precision in different
#: orders, so they agree to a few hundred ulps times the conditioning of M(q) (measured here:
#: about 1e-14 on the two-link); 1e-8 leaves three orders of margin for worse-conditioned
#: arms while any modelling difference (a wrong term, a wrong parameter) shows up far above it.
TOLERANCE = 1e-8


def perturbed(robot, rel: float):
    """The same robot with its stiffness K scaled by ``1 + rel``: the ``--perturb-symbolic`` self-test
    (a symbolic side that is deliberately wrong, so the check must fail)."""
    return FlexibleJointRobot(robot.links, np.asarray(robot.K) * (1.0 + rel), robot.J, robot.B,
                              name=robot.name)


#: Bytes per sample and joint, a lower bound of what :func:`compare` holds at once: the random
#: jets and disturbances (9 floats), both maps' θ, θ̇, τ, ξ (8), the numeric state (4), float64.
BYTES_PER_SAMPLE_JOINT = 8 * (9 + 8 + 4)


def check_samples(samples: int, n: int) -> None:
    """Refuse a --samples that cannot fit in half the available memory, naming the size."""
    need = samples * n * BYTES_PER_SAMPLE_JOINT
    avail = _io.available_memory()
    if avail and need > 0.5 * avail:
        raise InvalidArgument("--samples", f"{samples} samples of {n} joints need at least "
                                           f"{need / 1e9:.3g} GB; {0.5 * avail / 1e9:.3g} GB can "
                                           "be used here: use fewer samples")


def _run(args: argparse.Namespace) -> int:
    robot = robot_from_args(args)
    check_samples(args.samples, robot.n)
    sym_robot = perturbed(robot, args.perturb_symbolic) if args.perturb_symbolic else None
    from ..symbolic import DerivationTimeout  # lazy: CLI start-up

    try:
        out = compare(robot, samples=args.samples, seed=args.seed, budget_s=args.budget,
                      symbolic_robot=sym_robot)
    except MemoryError:
        raise InvalidArgument("--samples", f"{args.samples} samples ran out of memory (the "
                                           "symbolic evaluation holds every intermediate of the "
                                           "map per sample); use fewer") from None
    except DerivationTimeout as exc:
        stage = re.search(r"during (.+?);", str(exc))
        where = f" (it stopped during {stage.group(1)})" if stage else ""
        raise InvalidArgument("--budget", f"{args.budget:g} s is too small for the symbolic "
                                          f"derivation of '{robot.name}'{where}; raise --budget "
                                          "(seconds; larger arms need more)") from None
    worst = max(out["max_rel"].values())
    ok = bool(np.isfinite(worst) and worst <= args.tolerance)
    out["tolerance"] = args.tolerance
    out["agree"] = ok
    if args.json:
        print(_io.to_json(out, indent=None), end="")
    else:
        _print_table(out)
    if not ok:
        bad = [k for k in QUANTITIES if not out["max_rel"][k] <= args.tolerance]
        print(f"flexjoint flatness-check: the symbolic and numeric maps disagree: max relative "
              f"difference {worst:.3e} in {', '.join(bad)} exceeds --tolerance {args.tolerance:g}",
              file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def _print_table(out: dict) -> None:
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
    print(f"agree within --tolerance {out['tolerance']:g}: {'yes' if out['agree'] else 'NO'}")


def add_parser(sub) -> argparse.ArgumentParser:
    """Register ``flatness-check`` on the ``flexjoint`` parser."""
    p = sub.add_parser("flatness-check", help="compare the symbolic and numeric flatness maps",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arguments(p, positional=True)
    p.add_argument("--samples", type=positive_int, default=100, help="random samples (default 100)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="random seed, ≥ 0 (default 0)")
    p.add_argument("--budget", type=positive_float, default=120.0,
                   help="symbolic derivation budget in seconds (default 120)")
    p.add_argument("--tolerance", type=positive_float, default=TOLERANCE,
                   help="largest accepted relative difference max|sym − num| / max(|num|, 1) over "
                        f"θ, θ̇, τ, ξ; above it the command exits 3 (default {TOLERANCE:g})")
    p.add_argument("--perturb-symbolic", type=finite_float, default=0.0, metavar="REL",
                   help="self-test: the symbolic side uses the stiffness K·(1 + REL), so the check "
                        "must fail (default 0: off)")
    p.add_argument("--json", action="store_true", help="print one JSON object (strict: NaN → null)")
    p.set_defaults(func=_run)
    return p
