"""Generated serial-chain URDFs with spring–motor data, for benchmarks and tests.

:func:`generate_urdf` writes an ``n``-joint fixed-base serial chain as a URDF string that
Pinocchio reads and that carries the spring–motor layer of eq. (1) through the flexjoint URDF
extension (``<flexjoint:transmission .../>``, ``<flexjoint:gravity .../>``, see
:mod:`flexjoint.loading`), so ``flexjoint.load(path)`` gives the whole robot.

Two kinds:

``"planar"``
    Every revolute axis is the joint frame's ``y`` axis ``(0, 1, 0)`` and every link lies along
    the ``x`` axis of its joint frame: the arm moves in the vertical ``x``–``z`` plane
    (gravity ``(0, 0, −g)``), ``q = 0`` is the stretched, horizontal arm. Prismatic joints (if
    any) slide along the link, so the chain stays planar.
``"spatial"``
    The joint axes cycle through the local ``z, y, x`` axes and every link lies along a direction
    perpendicular to its own axis (``z → x``, ``y → z``, ``x → y``); each joint origin and each
    link's inertial frame carries a seeded roll-pitch-yaw perturbation (``rpy_jitter``). Consecutive
    axes are therefore orthogonal before the perturbation and never parallel after it.

Links are uniform solid cylinders (a rod of length ``link_length`` and radius ``link_radius``,
centre of mass at mid-length): principal moments ``m r²/2`` (about the rod) and
``m (3 r² + L²)/12`` (across), positive and satisfying the triangle inequality, so every link
inertia is physically valid (:func:`inertia_is_physical`).

The chain family
----------------
``planar-chain-N`` and ``spatial-chain-N`` (any ``N ≥ 1``) name *one physical arm at every n*:
:func:`family_parameters` cuts the same rod, :data:`FAMILY_LENGTH` long and weighing
:data:`FAMILY_MASS`, into ``N`` links and sizes each joint's motor and spring from what that joint
drives, so the elastic modes stay in one band and gravity and the arm scenario's reference stay
well inside the torque limits at every ``N``. :func:`flexjoint.load` and every command that takes
a robot accept these names (the URDF is generated on first use, :func:`family_urdf_path`).
:func:`generate_urdf`'s own defaults (0.3 m, 1 kg links whatever ``n``) stay for tests and as the
benchmark's stress recipe.

Example
-------
>>> from flexjoint import chains
>>> urdf = chains.generate_urdf(6, "spatial", stiffness=500.0, seed=1)
>>> robot = chains.load_chain(6, "spatial", stiffness=500.0, seed=1)   # a FlexibleJointRobot
>>> robot.n
6
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np
from numpy.typing import ArrayLike

from ._io import atomic_write
from .links import inertia_problem, per_joint_array
from .urdf import FLEXJOINT_URDF_NS

__all__ = [
    "KINDS",
    "generate_urdf",
    "write_urdf",
    "load_chain",
    "rod_inertia",
    "inertia_is_physical",
    "joint_axes_world",
    "elastic_frequencies",
    "spring_mode_stiffness",
    "FAMILY_LENGTH",
    "FAMILY_MASS",
    "FAMILY_MODE",
    "FAMILY_GRAVITY_MARGIN",
    "family_name",
    "parse_family_name",
    "family_mode",
    "family_parameters",
    "family_urdf",
    "family_urdf_path",
    "family_gravity_bound",
    "FAMILY_EFFORT",
]

#: The chain kinds :func:`generate_urdf` builds.
KINDS = ("planar", "spatial")

PerJoint = Union[float, Sequence[float], np.ndarray]

_E = np.eye(3)
# spatial chains: local joint axis (index into e_x, e_y, e_z) and link direction, per joint
_SPATIAL_AXES = (2, 1, 0)  # z, y, x, z, y, x, ...
_SPATIAL_LINK = {2: 0, 1: 2, 0: 1}  # axis z → link along x, y → z, x → y


def _per_joint(name: str, value: PerJoint, n: int, *, positive: bool = True, per: str = "joint") -> np.ndarray:
    """Broadcast a scalar or check a length-``n`` sequence; finite and > 0 (or ≥ 0)."""
    names = [f"{per}{i + 1}" for i in range(n)]
    return per_joint_array(name, value, names, allow_zero=not positive)


def rod_inertia(mass: float, length: float, radius: float, direction: int = 0) -> np.ndarray:
    """Rotational inertia [kg·m²] of a uniform solid cylinder about its centre of mass.

    Parameters
    ----------
    mass
        Mass [kg], > 0.
    length
        Length [m] along the local axis ``direction`` (0 = x, 1 = y, 2 = z), > 0.
    radius
        Radius [m], > 0.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` diagonal: ``m r²/2`` about the cylinder's axis, ``m (3 r² + L²)/12`` across.
    """
    if not (mass > 0 and length > 0 and radius > 0):
        raise ValueError(f"mass, length and radius must be positive; got {mass}, {length}, {radius}")
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    moments = np.full(3, across)
    moments[direction] = 0.5 * mass * radius**2
    return np.diag(moments)


def inertia_is_physical(inertia: ArrayLike, *, rtol: float = 1e-12) -> bool:
    """Whether a rotational inertia about the centre of mass is physically valid.

    Symmetric, positive definite and its principal moments satisfy the triangle inequality
    ``I_a + I_b ≥ I_c`` (each, up to ``rtol`` times the trace); :func:`flexjoint.links.inertia_problem`.
    """
    return inertia_problem(inertia, rtol=rtol) is None


def _f(x: float) -> str:
    """Float to URDF text, round-trip exact."""
    return repr(float(x))


def _vec(v: ArrayLike) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float))


def generate_urdf(
    n: int,
    kind: str = "spatial",
    *,
    link_length: PerJoint = 0.3,
    link_radius: PerJoint | None = None,
    mass: PerJoint = 1.0,
    stiffness: PerJoint = 100.0,
    motor_inertia: PerJoint = 0.1,
    motor_damping: PerJoint = 0.5,
    gravity: float = 9.81,
    joint_limit: PerJoint = 2 * np.pi,
    effort: PerJoint = 1000.0,
    prismatic_every: int | None = None,
    rpy_jitter: float = 0.3,
    seed: int | None = 0,
    name: str | None = None,
) -> str:
    """An ``n``-joint serial-chain URDF with spring–motor data (see the module docstring).

    Parameters
    ----------
    n
        Number of joints (= links), ≥ 1.
    kind
        ``"planar"`` (parallel axes, vertical plane) or ``"spatial"`` (non-parallel axes).
    link_length
        Link length ``L`` [m]: scalar or one per link; the next joint sits at the link's tip.
    link_radius
        Cylinder radius ``r`` [m]: scalar or per link; default ``0.1 L``.
    mass
        Link mass [kg]: scalar or per link.
    stiffness
        Joint stiffness ``K`` [N·m/rad] (N/m for prismatic joints): scalar or per joint.
    motor_inertia
        Motor inertia ``J`` [kg·m²] (kg for prismatic joints): scalar or per joint.
    motor_damping
        Motor damping ``B`` [N·m·s/rad] (N·s/m): scalar or per joint, ≥ 0.
    gravity
        Gravity magnitude ``g`` [m/s²] along ``−z``, written as ``<flexjoint:gravity>``.
    joint_limit
        Revolute joints: the position limits ``±joint_limit`` [rad], scalar or per joint, > 0
        (prismatic joints: ``±L/2`` of their link).
    effort
        The ``<limit effort=...>`` of each joint [N·m or N], scalar or per joint, > 0: the torque
        limit the arm scenario (:func:`flexjoint.scenarios.arm_scenario`) saturates at.
    prismatic_every
        ``k``: every ``k``-th joint (``k, 2k, …``, 1-based) is prismatic, sliding along its link
        (limits ``±L/2``); ``None``: all revolute.
    rpy_jitter
        Spatial chains: half-width [rad] of the uniform perturbation of each joint origin's and
        each inertial frame's roll, pitch and yaw (seeded); must be < 0.6 so consecutive axes stay
        far from parallel. Ignored for planar chains (exactly planar).
    seed
        Seed of the perturbations (``numpy.random.default_rng(seed)``).
    name
        ``<robot name=...>``; default ``"{kind}_chain_{n}"``.

    Returns
    -------
    str
        The URDF document.
    """
    n = _check_chain_arguments(n, kind, prismatic_every, rpy_jitter, gravity)
    L = _per_joint("link_length", link_length, n, per="link")
    r = 0.1 * L if link_radius is None else _per_joint("link_radius", link_radius, n, per="link")
    m = _per_joint("mass", mass, n, per="link")
    K = _per_joint("stiffness", stiffness, n)
    J = _per_joint("motor_inertia", motor_inertia, n)
    B = _per_joint("motor_damping", motor_damping, n, positive=False)
    limit = _per_joint("joint_limit", joint_limit, n)
    eff = _per_joint("effort", effort, n)
    rng = np.random.default_rng(seed)
    name = name or f"{kind}_chain_{n}"

    lines = [
        '<?xml version="1.0"?>',
        f"<!-- generated by flexjoint.chains.generate_urdf(n={n}, kind={kind!r}, "
        f"prismatic_every={prismatic_every}"
        + (f", rpy_jitter={rpy_jitter!r}, seed={seed}" if kind == "spatial" else "")
        + "); units m, kg, kg*m^2 -->",
        f'<robot name="{name}" xmlns:flexjoint="{FLEXJOINT_URDF_NS}">',
        '  <link name="base_link"/>',
    ]
    parent_tip = np.zeros(3)
    for i in range(n):
        frames = _link_frames(i, kind, rpy_jitter, rng)
        prismatic = prismatic_every is not None and (i + 1) % prismatic_every == 0
        lines += _joint_and_link_xml(i, frames, prismatic, parent_tip, L[i], r[i], m[i], limit[i], eff[i])
        parent_tip = L[i] * _E[frames.link_axis]
    for i in range(n):
        lines.append(
            f'  <flexjoint:transmission joint="joint{i + 1}" stiffness="{_f(K[i])}" '
            f'motor_inertia="{_f(J[i])}" motor_damping="{_f(B[i])}"/>'
        )
    lines.append(f'  <flexjoint:gravity value="0 0 {_f(-gravity)}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _check_chain_arguments(n: Any, kind: str, prismatic_every: Any, rpy_jitter: float, gravity: float) -> int:
    """The scalar arguments of :func:`generate_urdf`, checked; returns ``n`` as an int."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer ≥ 1 (number of joints); got {n!r}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}; got {kind!r}")
    if prismatic_every is not None and (isinstance(prismatic_every, bool) or int(prismatic_every) != prismatic_every
                                        or prismatic_every < 1):
        raise ValueError(f"prismatic_every must be None or an integer ≥ 1; got {prismatic_every!r}")
    if not (0.0 <= rpy_jitter < 0.6):
        raise ValueError(f"rpy_jitter must be in [0, 0.6) rad; got {rpy_jitter!r}")
    if not np.isfinite(gravity):
        raise ValueError(f"gravity must be a finite number [m/s²]; got {gravity!r}")
    return int(n)


@dataclass(frozen=True)
class _LinkFrames:
    """Where link ``i`` turns and lies, in its joint frame: the index (0 x, 1 y, 2 z) of the joint
    axis and of the link direction, and the roll-pitch-yaw [rad] of the joint origin and of the
    inertial frame."""

    joint_axis: int
    link_axis: int
    rpy_joint: np.ndarray
    rpy_inertial: np.ndarray


def _link_frames(i: int, kind: str, rpy_jitter: float, rng: np.random.Generator) -> _LinkFrames:
    """Planar: axis y, link along x, no perturbation. Spatial: the z, y, x cycle with seeded
    perturbations (the first joint origin unperturbed); draws from ``rng`` in a fixed order."""
    if kind == "planar":
        return _LinkFrames(1, 0, np.zeros(3), np.zeros(3))
    axis_ix = _SPATIAL_AXES[i % 3]
    rpy_joint = rng.uniform(-rpy_jitter, rpy_jitter, 3) if i > 0 else np.zeros(3)
    rpy_inertial = rng.uniform(-rpy_jitter, rpy_jitter, 3)
    return _LinkFrames(axis_ix, _SPATIAL_LINK[axis_ix], rpy_joint, rpy_inertial)


def _joint_and_link_xml(i: int, frames: _LinkFrames, prismatic: bool, parent_tip: np.ndarray,
                        length: float, radius: float, mass: float, joint_limit: float,
                        effort: float) -> list[str]:
    """The ``<joint>`` that carries link ``i + 1`` (at the parent link's tip) and the ``<link>``,
    a uniform rod along ``frames.link_axis``; revolute limits ``±joint_limit`` [rad], effort
    limit ``effort`` [N·m or N]."""
    parent = "base_link" if i == 0 else f"link{i}"
    jname, lname = f"joint{i + 1}", f"link{i + 1}"
    d = _E[frames.link_axis]
    if prismatic:
        jtype, axis = "prismatic", d
        limit = (f'<limit lower="{_f(-0.5 * length)}" upper="{_f(0.5 * length)}" effort="{_f(effort)}" '
                 'velocity="10"/>')
    else:
        jtype, axis = "revolute", _E[frames.joint_axis]
        limit = (f'<limit lower="{_f(-joint_limit)}" upper="{_f(joint_limit)}" effort="{_f(effort)}" '
                 'velocity="100"/>')
    inertia = rod_inertia(mass, length, radius, frames.link_axis)
    return [
        f'  <joint name="{jname}" type="{jtype}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{lname}"/>',
        f'    <origin xyz="{_vec(parent_tip)}" rpy="{_vec(frames.rpy_joint)}"/>',
        f'    <axis xyz="{_vec(axis)}"/>',
        f"    {limit}",
        "  </joint>",
        f'  <link name="{lname}">',
        "    <inertial>",
        f'      <origin xyz="{_vec(0.5 * length * d)}" rpy="{_vec(frames.rpy_inertial)}"/>',
        f'      <mass value="{_f(mass)}"/>',
        f'      <inertia ixx="{_f(inertia[0, 0])}" ixy="0" ixz="0" iyy="{_f(inertia[1, 1])}" iyz="0" '
        f'izz="{_f(inertia[2, 2])}"/>',
        "    </inertial>",
        "  </link>",
    ]


def write_urdf(path: str | os.PathLike[str], n: int, kind: str = "spatial", **kwargs: Any) -> Path:
    """Write :func:`generate_urdf` ``(n, kind, **kwargs)`` to ``path`` (atomically); return the path.

    A ``path`` that is an existing directory gets ``{kind}_chain_{n}.urdf`` inside it.
    """
    path = Path(path)
    if path.is_dir():
        path = path / f"{kwargs.get('name') or f'{kind}_chain_{n}'}.urdf"
    text = generate_urdf(n, kind, **kwargs)
    return atomic_write(path, text)


def load_chain(n: int, kind: str = "spatial", *, directory: str | os.PathLike[str] | None = None,
               **kwargs: Any):
    """Generate, write and ``flexjoint.load`` a chain; returns a ``FlexibleJointRobot``.

    Parameters
    ----------
    n, kind, **kwargs
        As :func:`generate_urdf`.
    directory
        Where to write ``{name}.urdf`` (kept); ``None``: a temporary directory removed after loading
        (the robot keeps no reference to the file's contents beyond its path).
    """
    from .loading import load  # lazy: loading imports this module (to resolve the family names)

    if directory is not None:
        return load(write_urdf(Path(directory), n, kind, **kwargs))
    with tempfile.TemporaryDirectory(prefix="flexjoint_chain_") as tmp:
        return load(write_urdf(Path(tmp), n, kind, **kwargs))


def joint_axes_world(model: Any, q: ArrayLike | None = None) -> np.ndarray:
    """World directions of the joint axes of a Pinocchio model at ``q`` (default neutral).

    Returns
    -------
    numpy.ndarray
        ``(n, 3)`` unit vectors (the rotation axis of a revolute joint, the sliding direction of a
        prismatic one).
    """
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model) if q is None else np.asarray(q, dtype=float)
    pin.forwardKinematics(model, data, q)
    out = np.empty((model.njoints - 1, 3))
    for j in range(1, model.njoints):
        S = np.asarray(data.joints[j].S, dtype=float).ravel()  # (linear, angular) in the joint frame
        local = S[3:] if np.linalg.norm(S[3:]) > 0.5 else S[:3]
        out[j - 1] = data.oMi[j].rotation @ local
    return out


def elastic_frequencies(robot: Any, q: ArrayLike | None = None) -> np.ndarray:
    """Natural frequencies [rad/s] of the undamped elastic chain linearized at rest at ``q``.

    The generalized eigenvalues of ``[[K, −K], [−K, K]] v = ω² diag(M(q), J) v`` (gravity's
    stiffness and the damping left out), sorted; ``n`` of them are the rigid-body zeros. The
    largest one against ``1/dt`` says whether a fixed-step RK4 run at step ``dt`` resolves the
    spring modes (``ω_max dt`` well below RK4's stability limit ≈ 2.8).
    """
    import scipy.linalg

    n = robot.n
    q = np.zeros(n) if q is None else np.asarray(q, dtype=float)
    M = robot.mass_matrix(q)
    K = np.diag(np.asarray(robot.K, dtype=float))
    Ms = np.zeros((2 * n, 2 * n))
    Ms[:n, :n] = M
    Ms[n:, n:] = np.diag(np.asarray(robot.J, dtype=float))
    Ks = np.block([[K, -K], [-K, K]])
    w2 = scipy.linalg.eigh(Ks, Ms, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None))


def spring_mode_stiffness(robot: Any, omega_max: float, q: ArrayLike | None = None) -> np.ndarray:
    """Stiffness ``K`` [N·m/rad], ``(n,)``, scaling ``robot.K`` so the fastest elastic mode is ``omega_max``.

    The elastic frequencies scale with ``√K`` when all ``K_i`` scale together, so this returns
    ``robot.K · (omega_max / ω_max(robot))²`` (see :func:`elastic_frequencies`).
    """
    if not omega_max > 0:
        raise ValueError(f"omega_max must be positive [rad/s]; got {omega_max!r}")
    w = float(elastic_frequencies(robot, q)[-1])
    return np.asarray(robot.K, dtype=float) * (omega_max / w) ** 2


# --------------------------------------------------------------------------------------------
# the chain family: one arm at every n
# --------------------------------------------------------------------------------------------

#: Total length [m] of the family's arm (the sum of its links).
FAMILY_LENGTH = 1.2
#: Total mass [kg] of the family's arm.
FAMILY_MASS = 6.0
#: ``ω_s`` [rad/s]: the lowest joint mode the family uses, ``√(K_i (1/c_i + 1/J_i)) = √(2 K_i / c_i)``
#: with ``J_i = c_i``; where gravity asks for stiffer springs every joint's mode rises together
#: (:func:`family_mode`).
FAMILY_MODE = 40.0
#: ``κ``: every spring is at least ``κ`` times stiffer than gravity's torque on its joint per
#: radian, ``K_i ≥ κ |G_i(0)|`` (static deflection under the arm's own weight ≤ 1/κ rad).
FAMILY_GRAVITY_MARGIN = 2.0
#: The family's seed (the spatial chains' frame perturbations), so a name is one arm.
FAMILY_SEED = 0
#: Effort limit of each joint as a multiple of its spring's torque at one radian of deflection.
FAMILY_EFFORT = 4.0

_FAMILY_NAME = re.compile(r"^(planar|spatial)-chain-([1-9][0-9]{0,3})$")


def family_name(n: int, kind: str) -> str:
    """``"{kind}-chain-{n}"``, the name :func:`flexjoint.load` resolves to the family's arm."""
    return f"{kind}-chain-{int(n)}"


def parse_family_name(name: Any) -> tuple[int, str] | None:
    """``(n, kind)`` of a family name such as ``"spatial-chain-64"`` (1 ≤ n ≤ 9999); None otherwise."""
    if not isinstance(name, str):
        return None
    m = _FAMILY_NAME.match(name)
    return (int(m.group(2)), m.group(1)) if m else None


def family_parameters(n: int, kind: str = "spatial") -> dict[str, Any]:
    r"""The :func:`generate_urdf` arguments of the family's ``n``-link arm, with the rule that sizes it.

    - **Links**: ``L = FAMILY_LENGTH / n``, ``m = FAMILY_MASS / n``, uniform rods of radius
      ``0.1 L``: the same arm at every ``n``.
    - **Joint limits** ``±min(π, 4π/n)``: together the joints bend the arm through at most two
      turns whatever ``n``, so the arm scenario's reference (a tenth of each range, at most
      0.5 rad, :func:`flexjoint.scenarios.arm_scenario`) is one motion of the whole arm
      (≈ 2.5 rad of total bend from ``n = 8`` on), not ``n`` times one joint's.
    - **Motors**: ``J_i = c_i = 1 / (M(0)^{-1})_{ii}``, the inertia joint ``i`` drives with the
      other joints free, at the stretched configuration ``q = 0``.
    - **Springs**: ``K_i = ω_*² c_i / 2`` with ``ω_* = max(ω_s, max_i √(2 κ G_max,i / c_i))``
      (:func:`family_mode`), ``ω_s`` = :data:`FAMILY_MODE`, ``κ`` = :data:`FAMILY_GRAVITY_MARGIN`
      and ``G_max,i`` the largest gravity torque the joint can meet (:func:`family_gravity_bound`).
      Every joint gets the same spring–motor mode ``√(2 K_i / c_i) = ω_*``: the lowest one at which
      every spring is still ``κ`` times stiffer than gravity's torque on it (gravity's own negative
      stiffness on a joint, ``|∂G_i/∂q_i|``, is at most ``G_max,i`` per radian, so each spring
      alone holds its joint's load with a static deflection of at most ``1/κ`` rad). The chain as
      a whole can still buckle where it points up: ``K + ∂G/∂q`` couples the joints; the closed
      loop, not the springs, holds that configuration.
    - **Damping** ``B_i = 0.1 √(K_i J_i)``; **effort limits** :data:`FAMILY_EFFORT` ``· K_i · 1 rad``
      (at least ``4κ`` = 8 times the largest gravity torque).

    **The elastic modes stay in one band**: the joints' own modes are all ``ω_*``, and the
    coupling through ``M`` spreads the arm's modes to 0.71–1.47 ``ω_*`` on the planar chains and
    0.71–2.46 ``ω_*`` on the spatial ones (workspace-wide, n = 2…64; the widest, a factor 3.5, at
    ``spatial-chain-8``, 2.2 at ``spatial-chain-64``). ``ω_*`` itself is decided by gravity from
    ``n ≈ 4`` on and rises as about ``n^1.5`` (a spring that holds the arm's weight against a link
    whose own inertia falls as ``n⁻³``); the design carries it with its sampling rule R5
    (:func:`flexjoint.design.design`). Why one band rather than a rule per joint: the observer
    bandwidth must exceed the fastest mode on every joint (the joints' ξ are coupled through
    ``M⁻¹``; lowering it on the slow joints alone destabilizes the loop), and a link-side
    disturbance step asks joint ``i``'s motor for about ``(ω_o / √(K_i/J_i))² d_1,i`` at once.
    The earlier rule, ``K_i = max(ω_s² c_i / 2, κ G_max,i)``, let the joints' own modes spread
    from ω_s on the tip to the gravity-stiffened middle of the arm (a factor 18 at
    ``planar-chain-16``, 80 at ``planar-chain-64``): its slow joints' motors then saturated at
    every step of the arm scenario's d1 and the long chains lost tracking there.

    Returns
    -------
    dict
        Keyword arguments of :func:`generate_urdf` (per-joint lists), ``name`` included.
    """
    import pinocchio as pin

    n = _check_chain_arguments(n, kind, None, 0.3, 9.81)
    base = {"link_length": FAMILY_LENGTH / n, "mass": FAMILY_MASS / n, "joint_limit": min(np.pi, 4 * np.pi / n),
            "seed": FAMILY_SEED, "name": family_name(n, kind)}
    model = pin.buildModelFromXML(generate_urdf(n, kind, **base))
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    data = model.createData()
    q = np.zeros(model.nq)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    c = 1.0 / np.diag(np.linalg.inv(M))
    J = c  # each motor matched to the inertia it drives
    K = family_mode(n, c) ** 2 * c / 2.0  # every joint's own mode √(2K/c) = ω_*
    effort = FAMILY_EFFORT * K  # N·m: the spring's torque at FAMILY_EFFORT rad of deflection
    return {**base, "stiffness": K.tolist(), "motor_inertia": J.tolist(),
            "motor_damping": (0.1 * np.sqrt(K * J)).tolist(), "effort": effort.tolist(), "gravity": 9.81}


def family_mode(n: int, c: ArrayLike) -> float:
    """``ω_*`` [rad/s]: the spring–motor mode every joint of the family's ``n``-link arm gets,
    ``max(ω_s, max_i √(2 κ G_max,i / c_i))`` (:func:`family_parameters`), the lowest at which every
    spring ``K_i = ω_*² c_i / 2`` holds ``κ`` times its joint's largest gravity torque; ``c`` (n,) the
    inertias the joints drive [kg·m²]."""
    c = np.asarray(c, dtype=float)
    return float(max(FAMILY_MODE, np.sqrt(2.0 * FAMILY_GRAVITY_MARGIN * family_gravity_bound(n) / c).max()))


def family_gravity_bound(n: int, g: float = 9.81) -> np.ndarray:
    """``G_max,i`` [N·m], (n,): the largest gravity torque joint ``i`` of the family's arm can carry
    in any configuration, ``g Σ_{k ≥ i} m_k d_ik`` with ``d_ik`` the length along the arm from joint
    ``i`` to the middle of link ``k`` (every distal link stretched horizontally, the planar arm at
    ``q = 0``). The spatial arm reaches less (its links are not all perpendicular to gravity at
    once); the bound is what its springs are sized for."""
    L, m = FAMILY_LENGTH / n, FAMILY_MASS / n
    i = np.arange(n)
    # Σ_{k=i}^{n-1} m (L/2 + (k - i) L) = m L Σ_{j=0}^{n-1-i} (j + 1/2) = m L (n - i)² / 2
    return g * m * L * (n - i) ** 2 / 2.0


def family_urdf(n: int, kind: str = "spatial") -> str:
    """The URDF of the family's ``n``-link arm (:func:`family_parameters`)."""
    return generate_urdf(n, kind, **family_parameters(n, kind))


def family_urdf_path(name: str) -> Path:
    """Where the URDF of a family name lives, written on first use.

    ``$XDG_CACHE_HOME/flexjoint/chains`` (default ``~/.cache``), or the temporary directory when
    that is not writable; the file is rewritten (atomically) whenever its text differs from what
    :func:`family_urdf` generates, so an edited or stale copy is never read.
    """
    parsed = parse_family_name(name)
    if parsed is None:
        raise ValueError(f"not a chain-family name: {name!r} (expected planar-chain-N or spatial-chain-N)")
    text = family_urdf(*parsed)
    for root in (Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "flexjoint" / "chains",
                 Path(tempfile.gettempdir()) / f"flexjoint-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
                 / "chains"):
        path = root / f"{name}.urdf"
        try:
            if path.is_file() and path.read_text() == text:
                return path
            root.mkdir(parents=True, exist_ok=True)
            return atomic_write(path, text)
        except OSError:
            continue
    raise OSError(f"cannot write the URDF of {name!r}: neither the cache nor the temporary directory is writable")
