"""The flexible-joint robot: a link-side backend plus the spring–motor layer of eq. (1).

Plant (eq. 1 of the paper), link position ``q``, motor position ``θ``:

    M(q) q̈ + C(q, q̇) q̇ + G(q) = K (θ − q) + d1
    J θ̈ + B θ̇ + K (θ − q)     = τ + d2

with ``K``, ``J``, ``B`` diagonal (stored as ``(n,)`` vectors). State ``x = (q, q̇, θ, θ̇)``,
shape ``(4n,)``.

- :func:`load` builds a :class:`FlexibleJointRobot` from a URDF path, a built-in name
  (``"two-link"``, ``"paper-printed"``, ``"two-link-closed-form"``) or an example-robot-data name.
- :class:`TruePlant` is the "true" plant: a nominal robot with time-varying parameter errors
  (the paper's ΔK(t), ΔJ(t), ΔM(t)).

Spring–motor data in a URDF: top-level elements that urdfdom (and so Pinocchio) ignores,

.. code-block:: xml

    <robot name="arm" xmlns:flexjoint="urn:flexjoint:urdf:1">
      ...
      <flexjoint:transmission joint="joint1" stiffness="100" motor_inertia="1" motor_damping="0.9"/>
      <flexjoint:gravity value="0 0 -9.8"/>
    </robot>

(stiffness [N·m/rad], motor_inertia [kg·m²], motor_damping [N·m·s/rad], gravity [m/s²]).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .links import (
    TABLE1_LINK_PARAMS,
    ClosedFormLinks,
    LinkModel,
    PinocchioLinks,
    check_vector,
    parse_urdf,
)

__all__ = [
    "FlexibleJointRobot",
    "TruePlant",
    "load",
    "load_links",
    "available_robots",
    "MissingParameterError",
    "TABLE1_SPRING_MOTOR",
    "BUILTIN_ROBOTS",
    "TWO_LINK_URDF",
    "FLEXJOINT_URDF_NS",
]

FloatArray = NDArray[np.float64]
#: A time-varying parameter: a callable ``f(t) -> value`` (e.g. a ``flexjoint.signals.Signal``).
TimeFunction = Callable[[float], ArrayLike]
ParamSpec = Union[None, TimeFunction, ArrayLike]

#: XML namespace of the flexjoint URDF extension.
FLEXJOINT_URDF_NS = "urn:flexjoint:urdf:1"

#: The packaged physical two-link arm (Table 1 of the paper, DESIGN.md §2).
TWO_LINK_URDF: Path = Path(__file__).resolve().parent / "models" / "two_link_fj.urdf"

#: Table 1 of the paper, spring–motor layer: K [N·m/rad], J [kg·m²], B [N·m·s/rad] per joint.
TABLE1_SPRING_MOTOR: Mapping[str, float] = {"stiffness": 100.0, "motor_inertia": 1.0, "motor_damping": 0.9}

#: Built-in robot names → description.
BUILTIN_ROBOTS: Mapping[str, str] = {
    "two-link": "physical two-link arm of Table 1, models/two_link_fj.urdf on Pinocchio (the default)",
    "paper-printed": "the paper's Section 4 M, C, G exactly as printed, closed form, Table 1 values",
    "two-link-closed-form": "the physical two-link arm of Table 1 in closed form",
}

_SPRING_KEYS = ("stiffness", "motor_inertia", "motor_damping")
_SPRING_SYMBOL = {"stiffness": "K", "motor_inertia": "J", "motor_damping": "B"}
_SPRING_UNIT = {"stiffness": "N·m/rad", "motor_inertia": "kg·m²", "motor_damping": "N·m·s/rad"}

# example-robot-data 5.0.0 maps "ur3" to the UR5 loader; use the UR3 URDF for that name.
_ERD_URDF_OVERRIDES = {"ur3": ("ur_description", "urdf", "ur3_robot.urdf")}


class MissingParameterError(ValueError):
    """The source carries no value for some spring–motor parameters and the call gave none.

    Attributes
    ----------
    missing : dict
        Parameter name (``"stiffness"``, ``"motor_inertia"``, ``"motor_damping"``) → joint names
        that lack it.
    """

    def __init__(self, message: str, missing: Mapping[str, Sequence[str]]) -> None:
        super().__init__(message)
        self.missing = {k: tuple(v) for k, v in missing.items()}


# --------------------------------------------------------------------------------------------
# parameter checks
# --------------------------------------------------------------------------------------------


def _spring_array(key: str, value: ArrayLike, joint_names: Sequence[str]) -> FloatArray:
    """Broadcast a scalar / check a per-joint array for K, J or B; read-only result."""
    n = len(joint_names)
    sym = _SPRING_SYMBOL[key]
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{key} ({sym}) must be a number or an array of {n} numbers; got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ValueError(
            f"{key} ({sym}) must be a scalar or an array of length {n} (one per joint: "
            f"{', '.join(joint_names)}); got shape {arr.shape}"
        )
    else:
        arr = arr.copy()
    if not np.isfinite(arr).all():
        raise ValueError(f"{key} ({sym}) contains NaN or inf: {arr.tolist()}")
    bad = arr < 0.0 if key == "motor_damping" else arr <= 0.0
    if bad.any():
        which = ", ".join(f"'{joint_names[i]}' = {arr[i]:g}" for i in np.flatnonzero(bad))
        need = "non-negative" if key == "motor_damping" else "positive"
        raise ValueError(f"{key} ({sym}) must be {need} [{_SPRING_UNIT[key]}]; got {which}")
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
        self.K: FloatArray = _spring_array("stiffness", stiffness, self.joint_names)
        self.J: FloatArray = _spring_array("motor_inertia", motor_inertia, self.joint_names)
        self.B: FloatArray = _spring_array("motor_damping", motor_damping, self.joint_names)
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
    n = links.n
    q, v, th, w = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n :]
    spring = K * (th - q)
    tau_link = spring if d1 is None else spring + d1
    qdd = links._forward_dynamics_unchecked(q, v, tau_link, mass_scale)  # type: ignore[attr-defined]
    motor = tau - B * w - spring
    if d2 is not None:
        motor = motor + d2
    out = np.empty(4 * n)
    out[:n] = v
    out[n : 2 * n] = qdd
    out[2 * n : 3 * n] = w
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


# --------------------------------------------------------------------------------------------
# sources
# --------------------------------------------------------------------------------------------


def _erd_loaders() -> dict[str, Any]:
    try:
        from example_robot_data.robots_loader import ROBOTS
    except ImportError:  # pragma: no cover - example-robot-data-loaders missing
        return {}
    return dict(ROBOTS)


def available_robots() -> list[str]:
    """Names :func:`load` accepts: the built-ins, then example-robot-data robots with a URDF."""
    erd = sorted(name for name, cls in _erd_loaders().items() if getattr(cls, "urdf_filename", ""))
    return list(BUILTIN_ROBOTS) + erd


def _erd_urdf_path(name: str) -> Path:
    from example_robot_data.utils import getModelPath

    loaders = _erd_loaders()
    cls = loaders[name]
    if name in _ERD_URDF_OVERRIDES:
        parts = _ERD_URDF_OVERRIDES[name]
    else:
        if not getattr(cls, "urdf_filename", ""):
            raise ValueError(
                f"example-robot-data robot '{name}' ships no URDF (only {cls.sdf_filename or 'SDF'}); "
                "flexjoint loads URDFs only"
            )
        parts = (cls.path, cls.urdf_subpath, cls.urdf_filename)
    sub = os.path.join(*parts)
    try:
        return Path(getModelPath(sub)) / sub
    except OSError as exc:
        raise FileNotFoundError(f"example-robot-data robot '{name}': URDF {sub} not found ({exc})") from exc


def _looks_like_path(source: str | os.PathLike[str]) -> bool:
    if isinstance(source, os.PathLike):
        return True
    s = str(source)
    return s.lower().endswith(".urdf") or "/" in s or os.sep in s


def _resolve_path(source: str | os.PathLike[str]) -> Path:
    p = Path(source)
    if not p.exists() and not p.is_absolute():
        packaged = Path(__file__).resolve().parent / p
        if packaged.is_file():
            return packaged
    return p


def _read_extension(root: ET.Element, path: Path) -> tuple[dict[str, dict[str, float]], FloatArray | None]:
    """Spring–motor data and gravity from the flexjoint URDF extension."""
    per_joint: dict[str, dict[str, float]] = {}
    gravity: FloatArray | None = None
    tags = (f"{{{FLEXJOINT_URDF_NS}}}transmission", "flexjoint")
    for el in root:
        if el.tag in tags:
            joint = el.get("joint")
            if not joint:
                raise ValueError(f"'{path}': <{el.tag}> needs a joint=\"...\" attribute")
            entry = per_joint.setdefault(joint, {})
            for key in _SPRING_KEYS:
                raw = el.get(key)
                if raw is None:
                    continue
                try:
                    entry[key] = float(raw)
                except ValueError as exc:
                    raise ValueError(f"'{path}': joint '{joint}': {key}=\"{raw}\" is not a number") from exc
        elif el.tag == f"{{{FLEXJOINT_URDF_NS}}}gravity":
            raw = el.get("value", "")
            try:
                g = np.array([float(s) for s in raw.split()])
            except ValueError as exc:
                raise ValueError(f"'{path}': <flexjoint:gravity value=\"{raw}\"> is not 3 numbers") from exc
            if g.shape != (3,) or not np.isfinite(g).all():
                raise ValueError(f"'{path}': <flexjoint:gravity value=\"{raw}\"> must be 3 finite numbers [m/s²]")
            gravity = g
    urdf_joints = {j.get("name") for j in root.findall("joint")}
    unknown = sorted(set(per_joint) - urdf_joints)
    if unknown:
        raise ValueError(f"'{path}': flexjoint transmission data for joints not in the URDF: {unknown}")
    return per_joint, gravity


def _closed_form_gravity(gravity: ArrayLike | None, base: float) -> float:
    if gravity is None:
        return base
    g = np.asarray(gravity, dtype=np.float64)
    if g.ndim == 0 and np.isfinite(g):
        return float(g)
    if g.shape == (3,) and np.isfinite(g).all() and g[0] == 0.0 and g[1] == 0.0:
        return float(-g[2])
    raise ValueError(
        f"gravity for a closed-form robot must be a finite scalar g [m/s²] (or (0, 0, -g)); got {gravity!r}"
    )


def _resolve(
    source: str | os.PathLike[str] | None,
    lock: Sequence[str] | Mapping[str, float],
    gravity: ArrayLike | None,
) -> tuple[str, LinkModel, dict[str, dict[str, float]]]:
    """(name, links, per-joint spring–motor data carried by the source)."""
    if source is None:
        source = "two-link"
    if not isinstance(source, (str, os.PathLike)):
        raise ValueError(f"source must be a URDF path or a robot name; got {type(source).__name__}")
    if isinstance(source, str) and source in ("paper-printed", "two-link-closed-form"):
        if tuple(lock):
            raise ValueError(
                f"'{source}' is a closed-form two-link robot: it has no joints to lock (got lock={lock!r})"
            )
        params = dict(TABLE1_LINK_PARAMS)
        params["g"] = _closed_form_gravity(gravity, params["g"])
        kind = "paper-printed" if source == "paper-printed" else "two-link-physical"
        links: LinkModel = ClosedFormLinks(kind, params)
        table1 = {j: dict(TABLE1_SPRING_MOTOR) for j in links.joint_names}
        return source, links, table1
    if isinstance(source, str) and source == "two-link":
        path, name = TWO_LINK_URDF, "two-link"
    elif _looks_like_path(source):
        path = _resolve_path(source)
        name = "two-link" if path.exists() and path.resolve() == TWO_LINK_URDF else Path(path).stem
    else:
        name = str(source)
        if name not in _erd_loaders():
            raise ValueError(
                f"unknown robot '{name}' (and not a path to a .urdf file); valid names: "
                + ", ".join(available_robots())
            )
        path = _erd_urdf_path(name)
    root = parse_urdf(path)
    per_joint, file_gravity = _read_extension(root, path)
    g = gravity if gravity is not None else file_gravity
    links = PinocchioLinks.from_urdf(path, lock=lock, gravity=g, source=name)
    return name, links, per_joint


def load_links(
    source: str | os.PathLike[str] | None = None,
    *,
    lock: Sequence[str] | Mapping[str, float] = (),
    gravity: ArrayLike | None = None,
) -> LinkModel:
    """The link side only of :func:`load` (no spring–motor data needed); same arguments."""
    return _resolve(source, lock, gravity)[1]


def load(
    source: str | os.PathLike[str] | None = None,
    *,
    stiffness: ArrayLike | None = None,
    motor_inertia: ArrayLike | None = None,
    motor_damping: ArrayLike | None = None,
    lock: Sequence[str] | Mapping[str, float] = (),
    gravity: ArrayLike | None = None,
) -> FlexibleJointRobot:
    """Load a flexible-joint robot (eq. 1).

    Parameters
    ----------
    source
        ``None`` or ``"two-link"``: the packaged physical two-link arm of Table 1
        (``models/two_link_fj.urdf`` on Pinocchio, g = 9.8).
        ``"paper-printed"``: the paper's Section 4 M, C, G as printed (closed form), Table 1 values.
        ``"two-link-closed-form"``: the physical two-link in closed form.
        A path to a URDF file (relative paths are also tried inside the package, so
        ``"models/two_link_fj.urdf"`` works from anywhere), or an example-robot-data name
        (``"ur5"``, ``"panda"``, ...; see :func:`available_robots`), always with a fixed base.
    stiffness
        Joint stiffness ``K`` [N·m/rad] (N/m for prismatic joints): scalar (broadcast) or one per
        remaining joint. Overrides the source's value.
    motor_inertia
        Motor inertia ``J`` [kg·m²]: scalar or per joint. Overrides the source's value.
    motor_damping
        Motor damping ``B`` [N·m·s/rad]: scalar or per joint. Overrides the source's value.
    lock
        Joint names to fix at their neutral position (a reduced model), or a mapping
        ``{name: position}``. The spring–motor parameters apply to the joints that remain.
    gravity
        World gravity [m/s²]: scalar ``g`` (meaning ``(0, 0, −g)``) or a 3-vector (Pinocchio
        backends). ``None``: the source's value (``<flexjoint:gravity>``; Table 1's 9.8 for the
        built-ins), else Pinocchio's default ``(0, 0, −9.81)``.

    Returns
    -------
    FlexibleJointRobot

    Raises
    ------
    FileNotFoundError
        A URDF path that does not exist.
    ValueError
        Malformed XML; an unknown name (the message lists the valid ones); a floating base; joints
        with nq ≠ nv or mimic joints that were not locked; non-positive K or J, negative B, wrong
        array lengths; and :class:`MissingParameterError` (a ``ValueError``) when the source
        carries no spring–motor data for some joints and the call gives none.

    Examples
    --------
    >>> robot = load()                                   # the Table 1 two-link, physical
    >>> ur5 = load("ur5", stiffness=1000, motor_inertia=0.5, motor_damping=1.0)
    >>> panda = load("panda", stiffness=1000, motor_inertia=0.5, motor_damping=1.0,
    ...              lock=("panda_finger_joint1", "panda_finger_joint2"))
    """
    name, links, per_joint = _resolve(source, lock, gravity)
    given = {"stiffness": stiffness, "motor_inertia": motor_inertia, "motor_damping": motor_damping}
    values: dict[str, ArrayLike] = {}
    missing: dict[str, list[str]] = {}
    for key in _SPRING_KEYS:
        if given[key] is not None:
            values[key] = _spring_array(key, given[key], links.joint_names)  # type: ignore[arg-type]
            continue
        lacking = [j for j in links.joint_names if key not in per_joint.get(j, {})]
        if lacking:
            missing[key] = lacking
        else:
            values[key] = np.array([per_joint[j][key] for j in links.joint_names])
    if missing:
        parts = []
        for key, joints in missing.items():
            which = "all joints" if len(joints) == links.n else "joints " + ", ".join(joints)
            parts.append(f"{key} ({_SPRING_SYMBOL[key]} [{_SPRING_UNIT[key]}], {which})")
        example = ", ".join(f"{k}=..." for k in missing)
        raise MissingParameterError(
            f"robot '{name}' carries no spring–motor data for: " + "; ".join(parts)
            + f". Pass them to load(), e.g. flexjoint.load({name!r}, {example}) (a scalar broadcasts, "
            f"or one value per joint in the order {links.joint_names}), or add "
            "<flexjoint:transmission .../> elements to the URDF.",
            missing,
        )
    return FlexibleJointRobot(
        links, values["stiffness"], values["motor_inertia"], values["motor_damping"], name=name
    )
