"""
Table 2 of the reproduction, on a short run
===========================================

``flexjoint reproduce`` is a plan of cases (:func:`~flexjoint.experiments.reproduce.reproduce_plan`),
run (:func:`~flexjoint.experiments.reproduce.compute`), turned into findings
(:func:`~flexjoint.experiments.findings.findings`: every number the outputs show) and rendered
(:func:`flexjoint.report.render`). Here the printed plant only, without the investigation, for
30 s instead of the paper's 50 s: Table 2's first two windows, ours against the paper's.
The full command (both plants, 50 s, the investigation) takes about 80 s on two cores.
"""

import io

import pandas as pd

from flexjoint import experiments, report
from flexjoint.experiments import findings, reproduce

rp = reproduce.reproduce_plan(("printed",), investigate=False, duration=30.0)
rep = reproduce.compute(rp, experiments.LocalExecutor(1), progress=False)
f = findings.findings(rep)
files = report.render(f, images=False)
table2 = pd.read_csv(io.StringIO(files["table2.csv"]))
cols = ["scheme", "window", "iae_q1", "paper_iae_q1", "ratio_iae_q1", "iae_q2", "paper_iae_q2", "ratio_iae_q2"]
table2["window"] = table2["t0"].map("{:g}".format) + "–" + table2["t1"].map("{:g}".format) + " s"
print(table2.dropna(subset=["iae_q1"])[cols].to_string(index=False, float_format="{:.4g}".format))

# %%
# The proposed scheme's 10–30 s window is an order of magnitude above the paper's: the paper's own
# ΔJ drives the true input gain α/α0 out of the GPIO(m = 5) loop's margin there (see the
# reproduction page). The rendered report says so, with the numbers of this run:
print(files["report.md"][:1500])
