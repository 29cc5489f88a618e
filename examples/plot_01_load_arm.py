"""
Load an arm and inspect its elastic modes
=========================================

An arm is a link side (here ur5 from example-robot-data, on Pinocchio) wrapped in a
spring–motor layer: joint stiffness K [N·m/rad], motor inertia J [kg·m²] and motor damping
B [N·m·s/rad] per joint. Its elastic modes, the natural frequencies of the arm linearized at a
configuration, are what the observer has to be faster than.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexjoint
from flexjoint import design

ur5 = flexjoint.load("ur5", stiffness=1000, motor_inertia=1.0, motor_damping=1.0)
print(ur5.n, "joints:", ", ".join(ur5.joint_names))
print("K =", ur5.K, "N·m/rad;  J =", ur5.J, "kg·m²;  B =", ur5.B, "N·m·s/rad")

# %%
# The link side at a configuration: M (CRBA), C (``computeCoriolisMatrix``) and G, from Pinocchio.
q = np.zeros(ur5.n)
np.set_printoptions(precision=3, suppress=True)
print("M(0) =\n", ur5.mass_matrix(q))
print("G(0) =", ur5.gravity(q), "N·m")

# %%
# The elastic modes at ``q`` and their range over configurations sampled within the joint limits.
modes = design.elastic_modes(ur5, samples=64)
print(f"at q = 0: {np.round(modes.at_q, 1)} rad/s")
print(f"over 64 sampled configurations: {modes.lowest:.1f} … {modes.highest:.1f} rad/s")

# %%
# How the fastest mode moves with the stiffness: ω grows as √K, as for one joint
# ω = √(K (1/M + 1/J)).
stiffness = np.geomspace(100, 10000, 9)
highest = [design.elastic_modes(flexjoint.load("ur5", stiffness=k, motor_inertia=1.0, motor_damping=1.0),
                                q, samples=0).at_q[-1] for k in stiffness]
fig, ax = plt.subplots(figsize=(5, 3.2), layout="constrained")
ax.loglog(stiffness, highest, "o-", label="fastest mode at q = 0")
ax.loglog(stiffness, highest[0] * np.sqrt(stiffness / stiffness[0]), "k--", lw=0.8, label="∝ √K")
ax.set(xlabel="K [N·m/rad]", ylabel="ω [rad/s]", title="ur5, J = 1 kg·m²")
ax.legend()
plt.show()
