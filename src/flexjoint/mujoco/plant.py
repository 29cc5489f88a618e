"""A MuJoCo plant implementing :class:`flexjoint.plant.Plant`: the MJCF of :mod:`.mjcf` stepped
by MuJoCo's RK4, one control period at a time under a held torque.

State mapping (:class:`StateMap`): flexjoint's ``x = (q, q̇, θ, θ̇)`` ↔ MuJoCo's ``qpos``/``qvel``,
found by name in the compiled model (``qpos = (q, θ)``, ``qvel = (q̇, θ̇)`` for the MJCF of
:func:`~flexjoint.mujoco.to_mjcf`: the arm's joints first, in the robot's order, then the rotors).

What is held over each MuJoCo step ``[t_s, t_s + h)``, ``h = dt / substeps``, ``t_s = t0 + s h``:

- the motor torque ``τ`` (``ctrl``), held over the whole control period, as in flexjoint;
- the scenario's ``d1(t_s)`` and ``d2(t_s)``, as ``qfrc_applied`` on the link and the rotor dofs;
- the true parameters at ``t_s``: the tendon stiffness ``K(t_s)``, the rotor inertia ``J(t_s)``
  (body mass and moments) and the link bodies' mass and moments scaled by ``s(t_s)``. MuJoCo
  also derives two fields from masses at compile time that the dynamics read: ``dof_M0``, the
  joint-space inertia of a "simple" body (one whose M entry it does not recompute: every rotor,
  and a link body only in special cases), and ``body_subtreemass``; both are rewritten with
  them (``dof_M0`` of a rotor is ``J``, of a simple link body its nominal value times ``s``).
  Nothing else MuJoCo derives from masses enters the unconstrained dynamics.

What it cannot match: flexjoint's RK4 evaluates ``d1, d2, K, J, s`` at each stage time
(``t_s, t_s + h/2, t_s + h``), MuJoCo's RK4 sees the model as it is at the step's start. To first
order in ``h`` holding a signal ``p`` over a step is evaluating it at ``t − h/2``: the two engines
differ by the plant's response to ``δp ≈ −(h/2) ṗ``, O(h), and agree to rounding when nothing
varies (tests/test_mujoco.py measures both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidArgument, InvalidArgumentType, InvalidModel
from ..scenarios import Scenario
from .mjcf import MJCFNames, check_timestep, mjcf_names, to_mjcf

__all__ = ["StateMap", "MuJoCoPlant", "compile_model", "import_mujoco"]

FloatArray = NDArray[np.float64]
#: Control periods of scenario signals sampled at once (one vectorized ``Scenario.sample``).
_CHUNK = 1024


def import_mujoco():
    """The ``mujoco`` package, or an ImportError saying how to install it.

    Imported lazily (here, not at the top of the module): MuJoCo is an optional extra.
    """
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        raise ImportError("the MuJoCo engine needs the 'mujoco' package: pip install "
                          "'flexjoint[mujoco]'") from exc
    return mujoco


def compile_model(mjcf: str, name: str = "robot"):
    """``mujoco.MjModel`` of the MJCF text ``mjcf``; MuJoCo's refusal (e.g. a body inertia that
    breaks the triangle inequality by more than MuJoCo tolerates) as InvalidModel naming ``name``."""
    mujoco = import_mujoco()
    try:
        return mujoco.MjModel.from_xml_string(mjcf)
    except ValueError as exc:
        raise InvalidModel(f"'{name}': MuJoCo refuses its model: {str(exc).strip()}") from None


@dataclass(frozen=True)
class StateMap:
    """Where flexjoint's state ``x = (q, q̇, θ, θ̇)`` sits in MuJoCo's ``qpos`` and ``qvel``.

    Attributes
    ----------
    n : int
        Joints.
    nq, nv : int
        Sizes of the MuJoCo model's ``qpos`` and ``qvel``.
    link_qpos, link_dof, rotor_qpos, rotor_dof : (n,) int arrays
        ``qpos``/``qvel`` addresses of joint ``j``'s link and rotor.
    """

    n: int
    nq: int
    nv: int
    link_qpos: np.ndarray
    link_dof: np.ndarray
    rotor_qpos: np.ndarray
    rotor_dof: np.ndarray

    @classmethod
    def from_model(cls, model, names: MJCFNames) -> StateMap:
        """The map of a compiled ``mujoco.MjModel`` of :func:`~flexjoint.mujoco.to_mjcf`."""
        mujoco = import_mujoco()

        def addresses(joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
            ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
            if min(ids) < 0:
                missing = [j for j, i in zip(joints, ids) if i < 0]
                raise InvalidArgument("model", f"the MuJoCo model has no joint {missing}")
            ids = np.array(ids)
            return model.jnt_qposadr[ids].astype(np.int64), model.jnt_dofadr[ids].astype(np.int64)

        lq, ld = addresses(names.link_joints)
        rq, rd = addresses(names.rotor_joints)
        for a in (lq, ld, rq, rd):
            a.setflags(write=False)
        return cls(len(names.link_joints), int(model.nq), int(model.nv), lq, ld, rq, rd)

    def to_mujoco(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``x = (q, q̇, θ, θ̇)`` (4n,) → ``(qpos (nq,), qvel (nv,))``."""
        x = np.asarray(x, dtype=float)
        if x.shape != (4 * self.n,):
            raise InvalidArgument("x", f"expected the state (q, q̇, θ, θ̇) of shape ({4 * self.n},), "
                                       f"got shape {x.shape}")
        n = self.n
        qpos, qvel = np.zeros(self.nq), np.zeros(self.nv)
        qpos[self.link_qpos], qvel[self.link_dof] = x[:n], x[n:2 * n]
        qpos[self.rotor_qpos], qvel[self.rotor_dof] = x[2 * n:3 * n], x[3 * n:]
        return qpos, qvel

    def from_mujoco(self, qpos: ArrayLike, qvel: ArrayLike) -> FloatArray:
        """``(qpos (nq,), qvel (nv,))`` → ``x = (q, q̇, θ, θ̇)`` (4n,)."""
        qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
        if qpos.shape != (self.nq,) or qvel.shape != (self.nv,):
            raise InvalidArgument("qpos", f"expected qpos ({self.nq},) and qvel ({self.nv},), got "
                                          f"{qpos.shape} and {qvel.shape}")
        return np.concatenate([qpos[self.link_qpos], qvel[self.link_dof],
                               qpos[self.rotor_qpos], qvel[self.rotor_dof]])


def _check_scenario(scenario: object, robot) -> Scenario | None:
    if scenario is None:
        return None
    if not isinstance(scenario, Scenario):
        raise InvalidArgumentType("scenario", "expected None or a flexjoint.scenarios.Scenario "
                                              f"(e.g. paper_scenario(robot)), got {type(scenario).__name__}")
    if scenario.n != robot.n:
        raise InvalidArgument("scenario", f"is for {scenario.n} joints, the robot '{robot.name}' "
                                          f"has {robot.n}")
    scenario.sample(np.zeros(1), robot, reference=False)  # fails early on a wrong mass_scale shape
    return scenario


def _resolve_dt(dt: object, scenario: Scenario | None) -> object:
    """The control period: ``dt``, else the scenario's, else 1e-4 s; a scenario's must agree."""
    if dt is None:
        return scenario.dt if scenario is not None else 1e-4
    if scenario is not None and (not isinstance(dt, (int, float)) or not math.isclose(
            float(dt), scenario.dt, rel_tol=1e-12)):
        raise InvalidArgument("dt", f"{dt!r} differs from the scenario's control period "
                                    f"{scenario.dt!r} s: omit dt or pass the scenario's")
    return dt


class MuJoCoPlant:
    """The flexible-joint arm in MuJoCo, stepped one control period at a time
    (:class:`flexjoint.plant.Plant`).

    Parameters
    ----------
    robot
        The arm (:class:`~flexjoint.robot.FlexibleJointRobot` on Pinocchio; closed-form plants
        have no bodies and are refused, :func:`~flexjoint.mujoco.to_mjcf`).
    scenario
        Optional :class:`~flexjoint.scenarios.Scenario` whose ``d1``, ``d2`` and true ``K(t)``,
        ``J(t)``, mass scales the plant carries (held per MuJoCo step, module docstring); its
        reference and torque limit are the controller's business, not the plant's.
    dt
        Control period [s]; default the scenario's, else 1e-4 s (a ``dt`` that differs from the
        scenario's is refused).
    substeps
        MuJoCo RK4 steps per control period (timestep ``dt / substeps``).

    Attributes
    ----------
    n, dt, substeps : int, float, int
    model, data : mujoco.MjModel, mujoco.MjData
        The compiled model (its mass, inertia and stiffness fields are rewritten per step when
        the scenario varies them) and its data.
    state_map : StateMap
        ``x`` ↔ ``(qpos, qvel)``.
    names : flexjoint.mujoco.MJCFNames

    Notes
    -----
    A new plant is at rest at ``x = 0``, ``t = 0``; :meth:`reset` puts it anywhere. If MuJoCo
    finds the state or the acceleration non-finite or beyond 1e10 (it would reset its data and
    warn), the plant is diverged: :meth:`step` returns NaN and :attr:`state` is NaN until the
    next :meth:`reset`.
    """

    def __init__(self, robot, scenario: Scenario | None = None, *, dt: float | None = None,
                 substeps: int = 1) -> None:
        self.names = mjcf_names(robot)
        self.robot = robot
        self.scenario = _check_scenario(scenario, robot)
        self.dt, self.substeps = check_timestep(_resolve_dt(dt, self.scenario), substeps)
        self.n = int(robot.n)
        mujoco = import_mujoco()
        self._mj = mujoco
        self.model = compile_model(to_mjcf(robot, dt=self.dt, substeps=self.substeps, visual=False),
                                   robot.name)
        self.data = mujoco.MjData(self.model)
        self.state_map = StateMap.from_model(self.model, self.names)
        self._ids = self._element_ids()
        m = self.model
        self._mass0 = m.body_mass[self._ids["links"]].copy()
        self._inertia0 = m.body_inertia[self._ids["links"]].copy()
        rotor_dofs = self.state_map.rotor_dof
        if not np.allclose(m.dof_M0[rotor_dofs], robot.J, rtol=1e-14, atol=0.0):  # pragma: no cover
            raise RuntimeError("this MuJoCo version's dof_M0 of a rotor is not its inertia J: "
                               "the per-step updates of J(t) would be wrong")
        link_dof = self.state_map.link_dof
        simple = np.flatnonzero(m.body_simple[m.dof_bodyid[link_dof]] != 0)
        self._simple = (link_dof[simple], simple, m.dof_M0[link_dof[simple]].copy())
        parent = np.asarray(m.body_parentid)
        self._subtree = np.eye(m.nbody)  # [i, b] = 1 if body b is in the subtree of body i
        for b in range(m.nbody - 1, 0, -1):
            self._subtree[parent[b]] += self._subtree[b]
        sc = self.scenario
        self._vary = {key: sc is not None and getattr(sc, key) is not None
                      for key in ("stiffness", "motor_inertia", "mass_scale", "d1", "d2")}
        # a bad state, or a control MuJoCo refuses as "huge" (it zeroes it and goes on: the arm
        # would no longer be driven by the torque asked of it)
        self._warnings = [int(getattr(mujoco.mjtWarning, w)) for w in
                          ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")]
        self.reset(np.zeros(4 * self.n))

    def _element_ids(self) -> dict[str, np.ndarray]:
        mj, m = self._mj, self.model

        def ids(kind, names):
            return np.array([mj.mj_name2id(m, kind, x) for x in names], dtype=np.int64)

        return {"links": ids(mj.mjtObj.mjOBJ_BODY, self.names.link_bodies),
                "rotors": ids(mj.mjtObj.mjOBJ_BODY, self.names.rotor_bodies),
                "tendons": ids(mj.mjtObj.mjOBJ_TENDON, self.names.tendons),
                "actuators": ids(mj.mjtObj.mjOBJ_ACTUATOR, self.names.actuators)}

    # -- the protocol ------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Time of the current state [s]: ``t0 + k dt`` after ``k`` periods since :meth:`reset`."""
        return self._t0 + self._k * self.dt

    @property
    def state(self) -> FloatArray:
        """The state ``x = (q, q̇, θ, θ̇)`` (4n,) [rad, rad/s] (NaN once diverged); a copy."""
        if self._diverged:
            return np.full(4 * self.n, np.nan)
        return self.state_map.from_mujoco(self.data.qpos, self.data.qvel)

    def reset(self, x0: ArrayLike, t0: float = 0.0) -> FloatArray:
        """Put the plant in ``x0 = (q, q̇, θ, θ̇)`` (4n,) at time ``t0`` [s]; returns ``q`` (n,) [rad].

        Raises
        ------
        InvalidArgument
            ``x0`` not finite or not of shape (4n,), ``t0`` not a finite number.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (4 * self.n,) or not np.isfinite(x0).all():
            raise InvalidArgument("x0", f"expected a finite state (q, q̇, θ, θ̇) of shape "
                                        f"({4 * self.n},), got {np.array2string(x0, threshold=8)}")
        try:
            t0 = float(t0)
        except (TypeError, ValueError):
            raise InvalidArgument("t0", f"expected a finite time in s, got {t0!r}") from None
        if not math.isfinite(t0):
            raise InvalidArgument("t0", f"expected a finite time in s, got {t0!r}")
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = self.state_map.to_mujoco(x0)
        self._t0, self._k, self._diverged = t0, 0, False
        self._chunk: tuple[int, object] | None = None
        self.data.time = t0
        return self.data.qpos[self.state_map.link_qpos].copy()

    def step(self, tau: ArrayLike) -> FloatArray:
        """Hold the motor torque ``tau`` (n,) [N·m] over ``[t, t + dt)`` (``substeps`` MuJoCo RK4
        steps); returns the link positions ``q(t + dt)`` (n,) [rad] (NaN once diverged).

        Raises
        ------
        InvalidArgument
            ``tau`` not finite or not of shape (n,).
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.isfinite(tau).all():
            raise InvalidArgument("tau", f"expected a finite torque of shape ({self.n},) [N·m], got "
                                         f"{np.array2string(tau, threshold=8)}")
        if not self._diverged:
            d = self.data
            d.ctrl[self._ids["actuators"]] = tau
            before = sum(d.warning[w].number for w in self._warnings)
            for s in range(self.substeps):
                if self.scenario is not None:
                    self._apply_scenario(self._k * self.substeps + s)
                self._mj.mj_step(self.model, d)
            self._diverged = sum(d.warning[w].number for w in self._warnings) != before
        self._k += 1
        self.data.time = self.t
        if self._diverged:
            return np.full(self.n, np.nan)
        return self.data.qpos[self.state_map.link_qpos].copy()

    # -- the scenario, held per MuJoCo step --------------------------------------------------

    def step_times(self, first: int, stop: int) -> FloatArray:
        """Start times [s] of the MuJoCo steps ``first … stop − 1`` since :meth:`reset`:
        ``t0 + (h/2)·2s`` with ``h = dt/substeps``, the same floats as the even points of the
        simulator's RK4 half-step grid when ``t0 = 0``."""
        return self._t0 + (self.dt / (2 * self.substeps)) * (2.0 * np.arange(first, stop))

    def _samples(self, step: int):
        """The scenario's samples chunk holding MuJoCo step ``step``, and the row of that step."""
        if self._chunk is None or not 0 <= step - self._chunk[0] < _CHUNK * self.substeps:
            t = self.step_times(step, step + _CHUNK * self.substeps)
            self._chunk = (step, self.scenario.sample(t, self.robot, reference=False, d1_order=0))
        return self._chunk[1], step - self._chunk[0]

    def _apply_scenario(self, step: int) -> None:
        """Write the scenario's values at the start of MuJoCo step ``step`` into the model and
        ``qfrc_applied`` (module docstring: what is held)."""
        S, r = self._samples(step)
        m, d, ids, vary = self.model, self.data, self._ids, self._vary
        if vary["stiffness"]:
            m.tendon_stiffness[ids["tendons"]] = S.stiffness[r]
        if vary["motor_inertia"]:
            J = S.motor_inertia[r]
            m.body_mass[ids["rotors"]] = J
            m.body_inertia[ids["rotors"]] = J[:, None]
            m.dof_M0[self.state_map.rotor_dof] = J
        if vary["mass_scale"]:
            s = S.mass_scale[r]
            m.body_mass[ids["links"]] = self._mass0 * s
            m.body_inertia[ids["links"]] = self._inertia0 * s[:, None]
            dofs, bodies, M0 = self._simple
            if dofs.size:
                m.dof_M0[dofs] = M0 * s[bodies]
        if vary["motor_inertia"] or vary["mass_scale"]:
            m.body_subtreemass[:] = self._subtree @ m.body_mass
        if vary["d1"]:
            d.qfrc_applied[self.state_map.link_dof] = S.d1_jets[0, r]
        if vary["d2"]:
            d.qfrc_applied[self.state_map.rotor_dof] = S.d2[r]

    def __repr__(self) -> str:
        return (f"MuJoCoPlant({self.robot.name!r}, n={self.n}, dt={self.dt}, substeps={self.substeps}, "
                f"scenario={getattr(self.scenario, 'name', None)!r}, t={self.t})")
