"""Regenerate ``tests/reference/table2.json`` with each cell's tolerance derived from measured
rounding-level perturbations.

Inputs (run them first, from the repository's root):

1. ``flexjoint reproduce --out R --no-investigation`` — the reference values (``R/table2.json``)
   (the saturated shares and statuses come from the sweeps below);
2. ``flexjoint sweep tests/reference/rounding_printed.toml --out P`` and
   ``… rounding_physical.toml --out Q`` — the main runs again with the true stiffness scaled by
   1 − 2ε, 1 − ε, 1, 1 + ε, 1 + 2ε (one and two units in the last place of 1.0; ``log_every = 10``
   as in the reproduction).

For each Table 2 cell, ``measured`` is the largest relative change of the cell over the four
perturbed runs against the unperturbed one (which must equal the reproduction's value bit for
bit: checked). Then:

- a **stable** cell (``measured`` ≤ 1 %) is held to ``max(3 × measured, 4 significant digits)``
  relative: three times the largest change a last-bit difference of one input produced;
- a **chaotic** cell (``measured`` > 1 %: the loop amplifies last-bit differences to percent
  level and beyond, as where the physical plant is held only by saturation) is not held to a
  value but to what is stable about it over the five runs: their status, the window's per-joint
  saturated share within [min/2, 2 max] of theirs (the window stays partly saturated), and the
  cell's order of magnitude, within [min/2, 2 max] of their values.

Run: ``python tests/reference/derive_table2.py R P Q`` (writes ``tests/reference/table2.json``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
SCHEMES = {"csmc": "proposed", "adrc": "ADRC"}
PLANTS = {"paper-printed": "printed", "two-link": "physical"}
STABLE = 1e-2


def _sig4_rel(ref: float) -> float:
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(ref))) - 3) / abs(ref)


def _window(w) -> str:
    return f"{w[0]:g}_{w[1]:g}"


def derive(repro: Path, sweeps: list[Path]) -> dict:
    rows = json.loads((repro / "table2.json").read_text())
    table = pd.concat([pd.read_parquet(s / "results") for s in sweeps], ignore_index=True)
    cells, identical = {}, True
    for r in rows:
        plant, scheme = r["plant"], r["scheme"]
        robot = {v: k for k, v in PLANTS.items()}[plant]
        law = {v: k for k, v in SCHEMES.items()}[scheme]
        sub = table[(table.robot == robot) & (table.scheme == law)]
        base = sub[sub.stiffness_scale == 1.0]
        pert = sub[sub.stiffness_scale != 1.0]
        w = _window(r["window"])
        for metric in ("iae", "itae"):
            for j in range(2):
                col = f"{metric}_{w}_q{j + 1}"
                ref = r[metric][j]
                v0 = float(base[col].iloc[0])
                identical &= v0 == ref
                rel = max(abs(float(v) - v0) / abs(v0) for v in pert[col])
                key = f"{plant}/{scheme}/{r['window'][0]:g}-{r['window'][1]:g}/{metric}/q{j + 1}"
                if rel <= STABLE:
                    tol = max(3 * rel, _sig4_rel(ref))
                    cells[key] = {"kind": "stable", "rel": float(f"{tol:.2g}"), "measured_rel_change": float(f"{rel:.3g}"),
                                  "why": f"±1–2 ulp of the true stiffness moves it by {rel:.2g} (relative): "
                                         + ("held to 3× that" if 3 * rel > _sig4_rel(ref) else "held to 4 significant digits")}
                    continue
                sat = f"sat_{w}_q{j + 1}"
                values, shares = [float(v) for v in sub[col]], [float(v) for v in sub[sat]]
                cells[key] = {"kind": "chaotic", "measured_rel_change": float(f"{rel:.3g}"),
                              "measured_values": [float(f"{v:.4g}") for v in values],
                              "band": [float(f"{min(values) / 2:.3g}"), float(f"{max(values) * 2:.3g}")],
                              "statuses": sorted(set(map(str, sub["status"]))),
                              "measured_saturated_shares": [float(f"{v:.4g}") for v in shares],
                              "saturated_band": [float(f"{min(shares) / 2:.3g}"), float(f"{min(1.0, 2 * max(shares)):.3g}")],
                              "why": f"±1–2 ulp of the true stiffness moves it by up to {rel:.0%} (the loop is held "
                                     "by saturation there): held to the band of the perturbed runs widened by a "
                                     "factor 2 each way, their status and their saturated share (widened likewise)"}
    if not identical:
        raise SystemExit("the unperturbed sweep rows differ from the reproduction's table2.json: not the same runs")
    old = json.loads((HERE / "table2.json").read_text())
    meta = json.loads((repro / "metadata.json").read_text()) if (repro / "metadata.json").exists() else {}
    return {
        "description": old["description"],
        "produced_by": {"command": "flexjoint reproduce --no-investigation; python tests/reference/derive_table2.py",
                        "source_commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                                        text=True, cwd=HERE).stdout.strip(),
                        "versions": meta.get("versions", old["produced_by"].get("versions")),
                        "platform": (meta.get("machine") or {}).get("platform", old["produced_by"].get("platform"))},
        "paper_table2": old["paper_table2"],
        "rows": [{k: r[k] for k in ("plant", "scheme", "window", "iae", "itae")} for r in rows],
        "tolerances": {"method": __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0], "cells": cells},
    }


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    out = derive(Path(argv[0]), [Path(a) for a in argv[1:]])
    (HERE / "table2.json").write_text(json.dumps(out, indent=1, ensure_ascii=False) + "\n")
    kinds = [c["kind"] for c in out["tolerances"]["cells"].values()]
    print(f"wrote {HERE / 'table2.json'}: {kinds.count('stable')} stable cells, {kinds.count('chaotic')} chaotic")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
