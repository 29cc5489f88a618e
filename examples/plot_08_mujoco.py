"""
MuJoCo as the plant
===================

:func:`flexjoint.mujoco.to_mjcf` writes the flexible-joint arm as a MuJoCo model (the link bodies,
one rotor body per joint with J and B, a spring tendon of stiffness K between them, a motor on
each rotor); :class:`flexjoint.mujoco.MuJoCoPlant` steps it as a plant. The same design's CSMC
drives ur5 on MuJoCo and on flexjoint's own plant (``pip install 'flexjoint[mujoco]'``; on the
command line: ``flexjoint simulate --plant mujoco``).
"""

import numpy as np

import flexjoint
from flexjoint import scenarios
from flexjoint.design import design
from flexjoint.mujoco import MuJoCoPlant
from flexjoint.simulate import simulate

robot = flexjoint.load("ur5", stiffness=1000.0, motor_inertia=1.0, motor_damping=1.0)
scenario = scenarios.nominal_scenario(robot, duration=1.0)
controller = design(robot, scenario=scenario).controller()

on_flexjoint = simulate(robot, controller, scenario)
on_mujoco = simulate(robot, controller, scenario, plant=MuJoCoPlant(robot, scenario))
for name, res in (("flexjoint", on_flexjoint), ("MuJoCo", on_mujoco)):
    last = res.t >= res.t[-1] - 0.5
    e = np.abs(res.ref[last, 0] - res.q[last]).max(axis=0)
    print(f"{name:9s} {res.status}: max |e| over the last 0.5 s {np.array2string(e, precision=3)} rad")
print(f"largest difference of q between the engines: {np.abs(on_mujoco.q - on_flexjoint.q).max():.3g} rad")

# %%
fig = on_mujoco.plot("tracking")
