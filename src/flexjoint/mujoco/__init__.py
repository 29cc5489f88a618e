"""MuJoCo as a second engine for the flexible-joint arm of eq. (1).

- :func:`to_mjcf` / :func:`write_mjcf`: the arm as an independent MuJoCo model (link bodies,
  rotor bodies with J and B, spring tendons with K, motors on the rotors; layout in
  :mod:`flexjoint.mujoco.mjcf`). Needs no MuJoCo installed.
- :class:`MuJoCoPlant`: that model stepped by MuJoCo's RK4 one control period at a time under a
  held torque, implementing :class:`flexjoint.plant.Plant`, with the scenario's disturbances and
  time-varying parameters held per MuJoCo step (:mod:`flexjoint.mujoco.plant`).
- :class:`StateMap`: flexjoint's ``x = (q, q̇, θ, θ̇)`` ↔ MuJoCo's ``qpos``/``qvel``.

The ``mujoco`` package is an optional extra (``pip install 'flexjoint[mujoco]'``), imported only
when a plant is built.
"""

from .mjcf import MJCFNames, mjcf_names, to_mjcf, write_mjcf
from .plant import MuJoCoPlant, StateMap

__all__ = ["MJCFNames", "MuJoCoPlant", "StateMap", "mjcf_names", "to_mjcf", "write_mjcf"]
