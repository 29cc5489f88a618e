"""
The flatness map: numeric against SymPy
=======================================

The exact flatness map of eq. (3) gives the motor state (θ, θ̇, θ̈) and the torque τ from the link
trajectory and its derivatives up to the 4th (a *jet*, ``jets[k]`` the k-th derivative). The
numeric map is a compiled higher-order Newton–Euler recursion, O(n) per sample; the symbolic one
is derived in SymPy from the same Pinocchio model and lambdified. Here both run on the built-in
physical two-link and are compared sample by sample.
"""

import time
import timeit

import matplotlib.pyplot as plt
import numpy as np

import flexjoint
from flexjoint import flatness, symbolic

robot = flexjoint.load()                                   # the physical two-link (its URDF)
jets = np.random.default_rng(0).normal(size=(256, 5, robot.n))   # 256 random jets (q, q̇, q̈, q⃛, q⁗)

fw = flatness.forward(robot, jets)                         # .theta .dtheta .ddtheta .tau .gamma

t0 = time.perf_counter()
sym = symbolic.derive(robot)
evaluate = sym.numeric()                                   # lambdified once, with CSE
t_derive = time.perf_counter() - t0
sw = evaluate(jets)

rel = np.abs(sw.tau - fw.tau) / np.maximum(np.abs(fw.tau), 1.0)
print(f"SymPy derivation + lambdify: {t_derive:.2f} s")

# one call on one jet, each map (best of 5 × 200 calls; the numeric map is compiled by now)
one = jets[0].copy()
t_num = min(timeit.repeat(lambda: flatness.forward(robot, one), number=200, repeat=5)) / 200
t_sym = min(timeit.repeat(lambda: evaluate(one), number=200, repeat=5)) / 200
print(f"one sample: numeric {t_num * 1e6:.1f} µs, SymPy {t_sym * 1e6:.0f} µs ({t_sym / t_num:.0f}×)")
print(f"max |τ_sym − τ_num| / max(|τ_num|, 1 N·m) = {rel.max():.2e}")

# %%
# The map back: from the state (q, q̇, θ, θ̇) and τ, the reverse map returns the jets and the
# lumped disturbance ξ = q⁗ − α0 τ (eq. 4); on an exact trajectory it returns the jets it came from.
x = np.concatenate([jets[0, 0], jets[0, 1], fw.theta[0], fw.dtheta[0]])
rv = flatness.reverse(robot, x, fw.tau[0])
print("largest jet error of the round trip:", f"{np.abs(rv.jets - jets[0]).max():.1e}")

# %%
# The two maps' torques on every sample, and their difference.
fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2), layout="constrained")
a.plot(fw.tau[:, 0], sw.tau[:, 0], ".", ms=3, label="joint 1")
a.plot(fw.tau[:, 1], sw.tau[:, 1], ".", ms=3, label="joint 2")
a.set(xlabel="τ numeric [N·m]", ylabel="τ SymPy [N·m]")
a.legend()
b.semilogy(rel[:, 0], ".", ms=3)
b.semilogy(rel[:, 1], ".", ms=3)
b.set(xlabel="sample", ylabel="relative difference")
plt.show()
