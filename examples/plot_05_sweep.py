"""
A small sweep
=============

A sweep is a plan of cases. A :class:`~flexjoint.experiments.Case` is a frozen description of
one run (robot, scheme, gains, scenario, parameter errors, duration, seed) with a stable
``case_id``; :func:`~flexjoint.experiments.execute` runs a plan on an executor and returns one
table row per case. Here: both schemes on the printed plant with the true motor inertia off by
a constant factor (true J = scale × J0), 10 s
of the paper scenario each, in this process (``LocalExecutor(1)``). ``LocalExecutor(2)`` is a
process pool and ``DaskExecutor(n_workers=2)`` a Dask cluster: the same plan, the same table.
From the command line this is ``flexjoint sweep SPEC.toml --out DIR``.
"""

import matplotlib.pyplot as plt

from flexjoint import experiments

scales = (0.7, 0.8, 0.9, 1.0, 1.2, 1.4)
plan = experiments.Plan([
    experiments.Case(robot="paper-printed", scheme=scheme, motor_inertia_scale=s, duration=10.0)
    for scheme in ("csmc", "adrc") for s in scales
])
table = experiments.execute(plan, experiments.LocalExecutor(1))
err = experiments.column("max_abs_error_last_1s", 0)     # max |e| of q1 over the last second
table["status"] = table["status"].str.split(":").str[0]
print(table[["case_id", "scheme", "motor_inertia_scale", "status", err]].to_string(index=False))

# %%
# The error at the end of the run against the inertia error, one line per scheme (a run that
# lost tracking would be marked with a cross at 1 rad). The robustness study
# (``flexjoint sweep --study robustness``) maps the same question over the GPIO order.
fig, ax = plt.subplots(figsize=(5.5, 3.4), layout="constrained")
for scheme, rows in table.groupby("scheme"):
    ok = rows["status"] == "ok"
    ax.semilogy(rows["motor_inertia_scale"][ok], rows[err][ok], "o-", label=scheme)
    if (~ok).any():
        ax.semilogy(rows["motor_inertia_scale"][~ok], [1.0] * int((~ok).sum()), "x", ms=9,
                    label=f"{scheme}: tracking lost")
ax.set(xlabel="true J / nominal J0", ylabel="max |e| of q1, last 1 s [rad]",
       title="printed plant, paper scenario, 10 s")
ax.legend(fontsize=8)
plt.show()
