"""The plant protocol: what a control loop needs of the arm it drives.

A plant is anything that can be put in a state and advanced by one control period under a torque
held over that period (zero-order hold), and that then reports the measured link positions.
flexjoint's own RK4 plant is one implementation; a MuJoCo model (:mod:`flexjoint.mujoco`), a
user's simulator or a bridge to hardware are others. The controller never sees more than
:meth:`Plant.step` returns (output feedback: the link positions ``q``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant", "PLANTS"]

#: The plants a run (``flexjoint.experiments.Case.plant``, ``flexjoint simulate --plant``) can
#: name: flexjoint's own compiled RK4 integration of eq. (1), or MuJoCo's model of the same arm
#: (the optional ``mujoco`` extra: :class:`flexjoint.mujoco.MuJoCoPlant`, rotor bodies and spring
#: tendons, the scenario's parameter variation and disturbances applied per period).
PLANTS = ("flexjoint", "mujoco")


@runtime_checkable
class Plant(Protocol):
    """A plant stepped one control period at a time.

    Attributes
    ----------
    n : int
        Number of actuated joints.
    dt : float
        Control period [s]: one :meth:`step` advances the plant by ``dt``.
    t : float
        Time of the plant's current state [s].
    state : (4n,) ndarray or None
        Full state ``x = (q, q̇, θ, θ̇)`` [rad, rad/s] (link position and velocity, motor position
        and velocity) where the plant has one (simulators), else None (hardware that only
        measures ``q``). Logs and metrics use it when present.
    """

    n: int
    dt: float

    @property
    def t(self) -> float:
        ...

    @property
    def state(self) -> np.ndarray | None:
        ...

    def reset(self, x0: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Put the plant in state ``x0 = (q, q̇, θ, θ̇)`` (4n,) at time ``t0`` [s]; returns the
        measured link positions ``q`` (n,) [rad]."""
        ...

    def step(self, tau: np.ndarray) -> np.ndarray:
        """Hold the motor torque ``tau`` (n,) [N·m] over ``[t, t + dt)``; returns the measured link
        positions ``q(t + dt)`` (n,) [rad]."""
        ...
