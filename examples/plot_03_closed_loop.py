"""
A closed-loop run and its figures
=================================

The paper's Section 4 test on the *printed* plant (the paper's M, C, G exactly as printed): the
proposed scheme (GPIO of order m = 5 + the continuous sliding-mode law, the paper's gains
ω_o = 40, ω_c = 9, λ = 2500) against ADRC, 50 s at dt = 0.1 ms with the paper's parameter
variation, disturbances and the ±100 N·m torque limit. Only the link positions are measured.
"""

import flexjoint
from flexjoint import controllers, metrics, scenarios, simulate

printed = flexjoint.load("paper-printed")
scenario = scenarios.paper_scenario(printed)
csmc = controllers.CSMC.from_bandwidth(printed.n)
res = simulate.simulate(printed, csmc, scenario, log_every=10)   # log every 1 ms
print(res.status, f"— {res.t[-1]:.0f} s simulated")

m = metrics.metrics(res, windows="paper")
for w in m["windows"]:
    print(f"IAE over {w['t0']:g}–{w['t1']:g} s: q1 {w['iae'][0]:.4g}, q2 {w['iae'][1]:.4g} rad·s")

# %%
# Positions against the references, the errors and the torques (the paper's Fig. 4).
fig = res.plot("tracking")   # a matplotlib Figure: fig.savefig("tracking.png") in a script

# %%
# The GPIO's estimates Λ̂0…Λ̂3 and ξ̂0 against the true q, q̇, q̈, q⃛ and ξ (the paper's Fig. 6).
fig_estimates = res.plot("estimates")

# %%
# The baseline on the same scenario: ADRC (an extended-state observer, GPIO with m = 1).
adrc = controllers.ADRC.from_bandwidth(printed.n)
base = simulate.simulate(printed, adrc, scenario, log_every=10)
mb = metrics.metrics(base, windows="paper")
for w in mb["windows"]:
    print(f"ADRC, IAE over {w['t0']:g}–{w['t1']:g} s: q1 {w['iae'][0]:.4g}, q2 {w['iae'][1]:.4g} rad·s")
