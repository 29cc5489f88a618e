"""The chain family against n: the cost of a control period and what tracking it achieves.

Reads ``benchmarks/results/bench.json`` (``step_us`` of the hold run, per chain) and
``benchmarks/results/design_table.json`` (the nominal 3 s and arm-scenario 10 s errors of the plain
and the compensated design) and draws them against n, planar and spatial chains side by side →
``benchmarks/results/chain_family.png``. No computation of its own: it plots what the two
benchmarks measured (run them first).

Usage: ``python benchmarks/plot_chain_family.py [--out benchmarks/results/chain_family.png]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import NullFormatter, ScalarFormatter  # noqa: E402

from flexjoint import chains  # noqa: E402
from flexjoint._io import atomic_open  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: Where a run that did not end "ok" is drawn (above every target), as a cross.
LOST = 1.0


def _error(run: dict | None) -> float:
    if not run or run.get("status") != "ok":
        return LOST
    e = run.get("max_abs_error_last_s")
    return LOST if e is None or not math.isfinite(e) else e


def series(bench: dict, table: dict) -> dict:
    """Per kind: n, step µs (bench), and the four error series (design table)."""
    out = {k: {"n_step": [], "step_us": [], "n": [], "plain_nominal": [], "comp_nominal": [], "plain_arm": [],
               "comp_arm": []} for k in chains.KINDS}
    for r in bench["results"]:
        parsed = chains.parse_family_name(r["robot"])
        if parsed:
            n, kind = parsed
            out[kind]["n_step"].append(n)
            out[kind]["step_us"].append(r["step_us"])
    for r in table["rows"]:
        parsed = chains.parse_family_name(r["robot"])
        if parsed:
            n, kind = parsed
            s = out[kind]
            s["n"].append(n)
            s["plain_nominal"].append(_error(r.get("nominal")))
            s["comp_nominal"].append(_error(r.get("nominal_model_compensation")))
            s["plain_arm"].append(_error(r.get("arm")))
            s["comp_arm"].append(_error(r.get("arm_model_compensation")))
    for s in out.values():
        order = sorted(range(len(s["n"])), key=s["n"].__getitem__)
        for key in ("n", "plain_nominal", "comp_nominal", "plain_arm", "comp_arm"):
            s[key] = [s[key][i] for i in order]
    return out


def figure(data: dict, path: Path) -> Path:
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.0))
    marks = {"planar": "o-", "spatial": "s-"}
    for kind, s in data.items():
        axes[0].loglog(s["n_step"], s["step_us"], marks[kind], label=f"{kind}")
    axes[0].set(xlabel="n (links)", ylabel="µs per control period", title="cost (hold run, dt = 1e-4 s)")
    for ax, part, target, title in ((axes[1], "nominal", 1e-4, "nominal 3 s"), (axes[2], "arm", 1e-2, "arm scenario 10 s")):
        for kind, s in data.items():
            for law, style in (("plain", "--"), ("comp", "-")):
                ys = s[f"{law}_{part}"]
                ax.loglog(s["n"], ys, marks[kind][0] + style, label=f"{kind}, {'plain' if law == 'plain' else 'model comp.'}",
                          alpha=0.85)
        ax.axhline(target, color="k", lw=0.8, ls=":")
        ax.axhline(LOST, color="r", lw=0.6)
        ax.set(xlabel="n (links)", ylabel="max |e| over the last second [rad]",
               title=f"{title} (target {target:g}; red: lost)")
    for ax in axes:
        ax.set_xticks([2, 4, 8, 16, 32, 64])
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("The chain family (one 1.2 m, 6 kg arm cut into n links)")
    fig.tight_layout()
    with atomic_open(path) as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=RESULTS / "chain_family.png")
    args = p.parse_args(argv)
    try:
        bench = json.loads((RESULTS / "bench.json").read_text())
        table = json.loads((RESULTS / "design_table.json").read_text())
    except (OSError, ValueError) as exc:
        print(f"plot_chain_family: cannot read the benchmark results ({exc}); run bench_scaling.py and "
              "design_table.py first", file=sys.stderr)
        return 2
    print(figure(series(bench, table), args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
