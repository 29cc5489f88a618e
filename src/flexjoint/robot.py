"""The flexible-joint robot: a link-side backend plus the spring–motor layer of eq. (1).

Plant (eq. 1 of the paper), link position ``q``, motor position ``θ``:

    M(q) q̈ + C(q, q̇) q̇ + G(q) = K (θ − q) + d1
    J θ̈ + B θ̇ + K (θ − q)     = τ + d2

with ``K``, ``J``, ``B`` diagonal (stored as ``(n,)`` vectors). State ``x = (q, q̇, θ, θ̇)``,
shape ``(4n,)``.

- :class:`FlexibleJointRobot` is the immutable description (link side, ``K``, ``J``, ``B``);
  :func:`flexjoint.loading.load` builds one from a URDF path or a robot name.
- :class:`TruePlant` is the "true" plant: a nominal robot with time-varying parameter errors
  (the paper's ΔK(t), ΔJ(t), ΔM(t)).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .links import ClosedFormLinks, LinkModel, PinocchioLinks, check_vector, per_joint_array

__all__ = [
    "FlexibleJointRobot",
    "TruePlant",
    "SPRING_KEYS",
    "spring_array",
]

FloatArray = NDArray[np.float64]
#: A time-varying parameter: a callable ``f(t) -> value`` (e.g. a ``flexjoint.signals.Signal``).
TimeFunction = Callable[[float], ArrayLike]
ParamSpec = Union[None, TimeFunction, ArrayLike]

#: The spring–motor parameters per joint, their symbols in eq. (1) and their SI units.
SPRING_KEYS = ("stiffness", "motor_inertia", "motor_damping")
SPRING_SYMBOL = {"stiffness": "K", "motor_inertia": "J", "motor_damping": "B"}
SPRING_UNIT = {"stiffness": "N·m/rad", "motor_inertia": "kg·m²", "motor_damping": "N·m·s/rad"}


# --------------------------------------------------------------------------------------------
# parameter checks
# --------------------------------------------------------------------------------------------


def spring_array(key: str, value: ArrayLike, joint_names: Sequence[str]) -> FloatArray:
    """K, J or B (``key`` one of :data:`SPRING_KEYS`) as one value per joint: a scalar broadcasts;
    positive (B: non-negative), finite; read-only result (:func:`~flexjoint.links.per_joint_array`)."""
    label = f"{key} ({SPRING_SYMBOL[key]})"
    arr = per_joint_array(label, value, joint_names, allow_zero=key == "motor_damping", unit=SPRING_UNIT[key])
    arr.setflags(write=False)
    return arr


def _optional_input(name: str, value: Any, t: float, n: int) -> FloatArray | None:
    if value is None:
        return None
    if callable(value):
        value = value(t)
    return check_vector(name, value, n)


# --------------------------------------------------------------------------------------------
# the robot
# --------------------------------------------------------------------------------------------


class FlexibleJointRobot:
    """A flexible-joint robot (eq. 1): a link-side backend plus the spring–motor layer.

    Parameters
    ----------
    links
        The link side (:class:`~flexjoint.links.PinocchioLinks` or
        :class:`~flexjoint.links.ClosedFormLinks`).
    stiffness
        Joint stiffness ``K`` [N·m/rad], scalar (broadcast) or ``(n,)``, positive.
    motor_inertia
        Motor inertia ``J`` [kg·m²], scalar or ``(n,)``, positive.
    motor_damping
        Motor damping ``B`` [N·m·s/rad], scalar or ``(n,)``, non-negative.
    name
        Robot name (``"two-link"``, ``"ur5"``, a URDF stem, ...).

    Attributes
    ----------
    joint_names, joint_kinds : tuple of str
        Per joint, its name and its kind in the source: ``"revolute"``, ``"continuous"`` (a
        revolute joint without position limits; its angle is one coordinate like any other) or
        ``"prismatic"``.

    Notes
    -----
    An immutable description: ``K``, ``J``, ``B`` are read-only. The link backend holds one
    scratch ``data`` reused by every call (not thread-safe; use one robot per thread).
    """

    def __init__(
        self,
        links: LinkModel,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        motor_damping: ArrayLike,
        name: str | None = None,
    ) -> None:
        if not isinstance(links, LinkModel):
            raise ValueError(f"links must be a flexjoint.links.LinkModel; got {type(links).__name__}")
        self.links = links
        self.name = str(name) if name is not None else links.kind
        self.n = int(links.n)
        self.joint_names: tuple[str, ...] = tuple(links.joint_names)
        self.joint_kinds: tuple[str, ...] = tuple(links.joint_kinds)
        self.K: FloatArray = spring_array("stiffness", stiffness, self.joint_names)
        self.J: FloatArray = spring_array("motor_inertia", motor_inertia, self.joint_names)
        self.B: FloatArray = spring_array("motor_damping", motor_damping, self.joint_names)
        self._kernel_model: Any = None

    # -- compiled kernels --------------------------------------------------------------------

    @property
    def kernel_model(self) -> Any:
        """The packed :class:`flexjoint._kernels.KernelModel` of the link side (computed once)."""
        if self._kernel_model is None:
            from . import _kernels  # lazy: numba compile cost only when the kernels are used

            if isinstance(self.links, PinocchioLinks):
                self._kernel_model = _kernels.pack_pinocchio(self.links.model)
            elif isinstance(self.links, ClosedFormLinks):
                self._kernel_model = _kernels.closed_form_model(self.links.kind, dict(self.links.params))
            else:  # pragma: no cover - third-party backends
                raise ValueError(f"no kernel model for link backend {type(self.links).__name__}")
        return self._kernel_model

    # -- link side ---------------------------------------------------------------------------

    def mass_matrix(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Link inertia ``M(q)`` [kg·m²], shape ``(n, n)``, symmetric (eq. 1).

        Parameters
        ----------
        q
            Link positions [rad], shape ``(n,)``.
        mass_scale
            Per-body factor on mass and rotational inertia, shape ``(n_bodies,)``; ``None`` nominal.
        """
        return self.links.mass_matrix(q, mass_scale)

    def coriolis_matrix(
        self, q: ArrayLike, v: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Coriolis matrix ``C(q, q̇)`` [kg·m²/s], shape ``(n, n)`` (eq. 1).

        ``Ṁ − 2C`` is skew-symmetric for the Pinocchio and the physical closed-form backends; not
        for ``"paper-printed"``, whose printed C is not the Christoffel C of its M.
        """
        return self.links.coriolis_matrix(q, v, mass_scale)

    def gravity(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Generalized gravity ``G(q)`` [N·m], shape ``(n,)`` (eq. 1)."""
        return self.links.gravity(q, mass_scale)

    def inverse_dynamics(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Link-side inverse dynamics ``M(q) a + C(q, v) v + G(q)`` [N·m], shape ``(n,)``."""
        return self.links.inverse_dynamics(q, v, a, mass_scale)

    def forward_dynamics(
        self, q: ArrayLike, v: ArrayLike, tau_link: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Link acceleration ``q̈`` [rad/s²] for the joint torque ``tau_link`` [N·m] (ABA)."""
        return self.links.forward_dynamics(q, v, tau_link, mass_scale)

    # -- the plant ---------------------------------------------------------------------------

    def state_derivative(
        self,
        t: float,
        x: ArrayLike,
        tau: ArrayLike,
        d1: ArrayLike | TimeFunction | None = None,
        d2: ArrayLike | TimeFunction | None = None,
    ) -> FloatArray:
        """Right-hand side of eq. (1): ``ẋ = f(x, τ, d1, d2)`` for ``x = (q, q̇, θ, θ̇)``.

        Parameters
        ----------
        t
            Time [s] (used only when ``d1``/``d2`` are callables).
        x
            State ``(q [rad], q̇ [rad/s], θ [rad], θ̇ [rad/s])``, shape ``(4n,)``.
        tau
            Motor torque ``τ`` [N·m], shape ``(n,)``.
        d1, d2
            Link-side and motor-side disturbances [N·m], shape ``(n,)``, or callables ``f(t)``;
            ``None`` is zero.

        Returns
        -------
        numpy.ndarray
            ``(q̇, q̈, θ̇, θ̈)``, shape ``(4n,)``, with
            ``q̈ = M⁻¹ (K(θ−q) + d1 − C q̇ − G)`` and ``θ̈ = J⁻¹ (τ + d2 − B θ̇ − K(θ−q))``.
        """
        x, tau, d1v, d2v = self._check_plant_inputs(t, x, tau, d1, d2)
        return _plant_rhs(self.links, x, tau, d1v, d2v, self.K, self.J, self.B, None)

    def _check_plant_inputs(
        self, t: float, x: ArrayLike, tau: ArrayLike, d1: Any, d2: Any
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        if not np.isfinite(t):
            raise ValueError(f"t must be a finite time [s]; got {t!r}")
        x = check_vector("x", x, 4 * self.n)
        tau = check_vector("tau", tau, self.n)
        return x, tau, _optional_input("d1", d1, t, self.n), _optional_input("d2", d2, t, self.n)

    def total_energy(self, x: ArrayLike, mass_scale: ArrayLike | None = None) -> float:
        """Total energy [J]: link kinetic + motor kinetic + spring + gravity potential.

        ``½ q̇ᵀ M q̇ + ½ θ̇ᵀ J θ̇ + ½ (θ−q)ᵀ K (θ−q) + V(q)``; conserved when B = 0, τ = 0, d = 0 and
        the parameters are constant (not for ``"paper-printed"``, whose C is not Christoffel).
        """
        x = check_vector("x", x, 4 * self.n)
        n = self.n
        q, v, th, w = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
        e = th - q
        return (
            self.links.kinetic_energy(q, v, mass_scale)
            + 0.5 * float(w @ (self.J * w))
            + 0.5 * float(e @ (self.K * e))
            + self.links.potential_energy(q, mass_scale)
        )

    def __repr__(self) -> str:
        return (
            f"FlexibleJointRobot(name={self.name!r}, n={self.n}, links={self.links.kind!r}, "
            f"K={self.K.tolist()}, J={self.J.tolist()}, B={self.B.tolist()})"
        )


def _plant_rhs(
    links: LinkModel,
    x: FloatArray,
    tau: FloatArray,
    d1: FloatArray | None,
    d2: FloatArray | None,
    K: FloatArray,
    J: FloatArray,
    B: FloatArray,
    mass_scale: FloatArray | None,
) -> FloatArray:
    """Eq. (1) as ``ẋ`` for ``x = (q, q̇, θ, θ̇)``: link side by the backend's forward dynamics
    with joint torque ``K(θ − q) + d1``, motor side ``θ̈ = (τ − B θ̇ − K(θ − q) + d2) / J``."""
    n = links.n
    q, dq, theta, dtheta = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
    spring = K * (theta - q)
    tau_link = spring if d1 is None else spring + d1
    ddq = links._forward_dynamics_unchecked(q, dq, tau_link, mass_scale)  # type: ignore[attr-defined]
    motor = tau - B * dtheta - spring
    if d2 is not None:
        motor = motor + d2
    out = np.empty(4 * n)
    out[:n] = dq
    out[n : 2 * n] = ddq
    out[2 * n : 3 * n] = dtheta
    out[3 * n :] = motor / J
    return out


# --------------------------------------------------------------------------------------------
# the true plant
# --------------------------------------------------------------------------------------------


class TruePlant:
    """The "true" plant: a nominal robot with time-varying parameter errors.

    Parameters
    ----------
    robot
        The nominal robot.
    mass_scale
        ``None`` (nominal), a constant, or a callable ``f(t)`` giving the true per-body factor
        on mass and rotational inertia (the paper's ΔM), shape ``(n_bodies,)`` (scalars broadcast).
    stiffness
        ``None``, a constant, or ``f(t)`` giving the true ``K(t)`` [N·m/rad], shape ``(n,)``.
    motor_inertia
        ``None``, a constant, or ``f(t)`` giving the true ``J(t)`` [kg·m²], shape ``(n,)``.

    Notes
    -----
    The paper's Section 4: ``K(t) = K + 5 cos(0.5 t)``, ``J(t) = J + 0.2 sin(0.2 t)``, each mass
    ``+ 0.2 sin(0.5 t)``. ``B`` stays nominal. The dynamics at time ``t`` are eq. (1) with the
    parameter values at ``t`` (the rate terms K̇, J̇ do not enter eq. 1).
    """

    def __init__(
        self,
        robot: FlexibleJointRobot,
        mass_scale: ParamSpec = None,
        stiffness: ParamSpec = None,
        motor_inertia: ParamSpec = None,
    ) -> None:
        if not isinstance(robot, FlexibleJointRobot):
            raise ValueError(f"robot must be a FlexibleJointRobot; got {type(robot).__name__}")
        self.robot = robot
        self.n = robot.n
        self.name = robot.name
        self.joint_names = robot.joint_names
        self._mass_scale = mass_scale
        self._stiffness = stiffness
        self._motor_inertia = motor_inertia
        self.parameters(0.0)  # fail early on wrong shapes or values

    @property
    def nominal(self) -> FlexibleJointRobot:
        """The nominal robot this plant perturbs."""
        return self.robot

    @property
    def mass_scale(self) -> ParamSpec:
        """The true per-body mass scale: ``None`` (1), a constant, or a function of t."""
        return self._mass_scale

    @property
    def stiffness(self) -> ParamSpec:
        """The true stiffness K(t): ``None`` (nominal), a constant, or a function of t."""
        return self._stiffness

    @property
    def motor_inertia(self) -> ParamSpec:
        """The true motor inertia J(t): ``None`` (nominal), a constant, or a function of t."""
        return self._motor_inertia

    @staticmethod
    def _eval(spec: ParamSpec, t: float, name: str, size: int, nominal: FloatArray | None) -> FloatArray | None:
        if spec is None:
            return nominal
        value = spec(t) if callable(spec) else spec
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(size, float(arr))
        if arr.shape != (size,):
            raise ValueError(f"TruePlant {name} must give shape ({size},) at t = {t}; got shape {arr.shape}")
        if not np.isfinite(arr).all() or (arr <= 0.0).any():
            raise ValueError(f"TruePlant {name} must be finite and positive at t = {t}; got {arr.tolist()}")
        return arr

    def parameters(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """True ``(K, J, B, mass_scale)`` at time ``t`` [s]; shapes ``(n,)×3, (n_bodies,)``."""
        r = self.robot
        K = self._eval(self._stiffness, t, "stiffness", r.n, r.K)
        J = self._eval(self._motor_inertia, t, "motor_inertia", r.n, r.J)
        s = self._eval(self._mass_scale, t, "mass_scale", r.links.n_bodies, None)
        if s is None:
            s = np.ones(r.links.n_bodies)
        assert K is not None and J is not None
        return K, J, r.B, s

    def state_derivative(
        self,
        t: float,
        x: ArrayLike,
        tau: ArrayLike,
        d1: ArrayLike | TimeFunction | None = None,
        d2: ArrayLike | TimeFunction | None = None,
    ) -> FloatArray:
        """Eq. (1) with the true parameters at ``t``; same arguments as
        :meth:`FlexibleJointRobot.state_derivative`."""
        x, tau, d1v, d2v = self.robot._check_plant_inputs(t, x, tau, d1, d2)
        K, J, B, s = self.parameters(t)
        scale = None if self._mass_scale is None else s
        return _plant_rhs(self.robot.links, x, tau, d1v, d2v, K, J, B, scale)

    def __repr__(self) -> str:
        varying = [
            k for k, v in (("mass_scale", self._mass_scale), ("stiffness", self._stiffness),
                           ("motor_inertia", self._motor_inertia)) if v is not None
        ]
        return f"TruePlant({self.robot.name!r}, varying={varying})"
