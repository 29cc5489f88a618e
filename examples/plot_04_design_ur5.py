"""
The design on ur5
=================

The paper's gains were tuned for its two-link, whose elastic modes sit near 11 rad/s; ur5 with
K = 1000 N·m/rad has modes up to ≈ 250 rad/s, and an observer slower than them cannot cancel the
lumped disturbance. :func:`flexjoint.design.design` sizes ω_o, ω_c and λ from the arm's modes
by named rules, checks the sampling period and the sampled loop's input-gain margin, and builds
the controller. Then the arm scenario: a smooth reference around the middle of the joint ranges,
the URDF's effort limits, disturbances and ±10 % parameter variation (what
``flexjoint simulate --robot ur5`` runs).
"""

import matplotlib.pyplot as plt
import numpy as np

import flexjoint
from flexjoint import design, scenarios, simulate

ur5 = flexjoint.load("ur5", stiffness=1000, motor_inertia=1.0, motor_damping=1.0)
scenario = scenarios.arm_scenario(ur5)
d = design.design(ur5, scheme="csmc", dt=1e-4, scenario=scenario)
print(f"ω_o = {d.omega_o:.1f} rad/s, ω_c = {d.omega_c:.2f} rad/s, λ = {d.lam:.4g} rad/s⁵")
for name, rule in d.rules.items():
    print(f"  {name}: {rule}")
print(f"sampled-loop margin on r = α/α0: ({d.margin[0]:.3f}, {d.margin[1]:.3f}); dt ok: {d.dt_ok}")

# %%
# The designed controller on the arm scenario, 10 s.
res = simulate.simulate(ur5, d.controller(), scenario, duration=10.0, log_every=10)
print(res.status)
err = np.abs(np.asarray(res.ref)[:, 0] - np.asarray(res.q))   # ref: the reference jets (N, 5, n)
print(f"max |e| over the last second: {err[res.t >= res.t[-1] - 1.0].max():.2e} rad")

# %%
# The tracking error of each joint.
fig, ax = plt.subplots(figsize=(6, 3.2), layout="constrained")
for j, name in enumerate(ur5.joint_names):
    ax.semilogy(res.t, err[:, j] + 1e-12, lw=0.8, label=name)
ax.set(xlabel="t [s]", ylabel="|q_r − q| [rad]", title="ur5, designed CSMC, arm scenario")
ax.legend(fontsize=7, ncol=2)
plt.show()
