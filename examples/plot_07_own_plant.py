"""
Your own plant: the controller one period at a time
===================================================

A controller designed with flexjoint runs against any plant that can be put in a state and
stepped by one control period under a held torque (:class:`flexjoint.plant.Plant`): a
simulator of your own, MuJoCo, or a bridge to the hardware. Here the plant is a few lines of
NumPy (classical RK4 of the robot's own equations, eq. 1), and the controller is
:class:`flexjoint.control_loop.ControlLoop` with the design's gains for ur5 (K = 1000 N·m/rad,
J = 1 kg·m², B = 1 N·m·s/rad on every joint).
Only the link positions go back to the controller (output feedback).
"""

import numpy as np

import flexjoint
from flexjoint import scenarios
from flexjoint.control_loop import ControlLoop
from flexjoint.design import design
from flexjoint.simulate import initial_state, simulate

robot = flexjoint.load("ur5", stiffness=1000.0, motor_inertia=1.0, motor_damping=1.0)
scenario = scenarios.nominal_scenario(robot, duration=1.0)
d = design(robot, scenario=scenario)
print(f"design: ω_o = {d.omega_o:.4g} rad/s, ω_c = {d.omega_c:.4g} rad/s; dt = {scenario.dt:g} s fits: {d.dt_ok}")


class NumpyPlant:
    """eq. (1) by classical RK4 in NumPy: any simulator with reset/step fits the protocol."""

    def __init__(self, robot, dt):
        self.robot, self.n, self.dt = robot, robot.n, dt
        self.state, self.t = np.zeros(4 * robot.n), 0.0

    def reset(self, x0, t0=0.0):
        self.state, self.t = np.array(x0, dtype=float), t0
        return self.state[: self.n].copy()

    def step(self, tau):
        f, x, h = self.robot.state_derivative, self.state, self.dt
        k1 = f(self.t, x, tau)
        k2 = f(self.t + h / 2, x + h / 2 * k1, tau)
        k3 = f(self.t + h / 2, x + h / 2 * k2, tau)
        k4 = f(self.t + h, x + h * k3, tau)
        self.state, self.t = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), self.t + h
        return self.state[: self.n].copy()


# %%
# The loop a user writes: measure, step the controller, apply the torque for one period.
plant = NumpyPlant(robot, dt=scenario.dt)
loop = ControlLoop(robot, d, scenario)
y = plant.reset(initial_state(robot, scenario))
loop.reset(y)
steps = round(scenario.duration / scenario.dt)
errors = np.empty((steps, robot.n))
for k in range(steps):
    errors[k] = scenario.reference(loop.t) - y
    y = plant.step(loop.step(y))
last = errors[-round(0.5 / scenario.dt):]
print(f"{steps} periods; max |e| over the last 0.5 s: {np.abs(last).max(axis=0)} rad")

# %%
# The same plant through ``simulate``: the same logs, status, metrics and figures as a run on
# flexjoint's own plant.
res = simulate(robot, d.controller(), scenario, plant=NumpyPlant(robot, scenario.dt))
print(res.status, res.meta["plant"])
fig = res.plot("tracking")
