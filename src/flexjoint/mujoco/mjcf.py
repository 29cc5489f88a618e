"""The MJCF of a flexible-joint arm: eq. (1) as an independent MuJoCo model.

Layout (:func:`to_mjcf`), for an arm with joints ``j`` (Pinocchio's order):

- **the arm**: one body per Pinocchio joint, nested as the kinematic tree, at the joint's
  placement (``pos``, ``quat``), carrying that joint's body inertia (mass, centre of mass, the
  rotational inertia as its principal moments and axes); its joint ``j`` is a ``hinge``
  (revolute) or ``slide`` (prismatic) about the Pinocchio axis, at the body origin, with no
  damping, armature, friction, stiffness or limits (the URDF range is kept as ``range`` with
  ``limited="false"``: information, no constraint);
- **the rotors**: one body ``j:rotor`` per joint, a child of the world on its own joint
  ``j:rotor`` (a hinge about z, or for a prismatic joint a slide perpendicular to gravity so
  that gravity does no work on it) with inertia ``J_j`` about / mass ``J_j`` along its axis
  and joint damping ``B_j``: the motor side ``J θ̈ + B θ̇ = …`` of eq. (1);
- **the springs**: a fixed tendon ``j:spring`` of length ``L = θ_j − q_j`` with stiffness ``K_j``
  and spring length 0; its passive force ``−K_j L`` acts with coefficient +1 on the rotor
  (``−K(θ − q)``) and −1 on the link (``+K(θ − q)``), the coupling terms of eq. (1);
- **the motors**: a ``motor`` actuator ``j:motor`` on each rotor joint, gear 1, no control or
  force limits (flexjoint saturates the torque itself): ``ctrl = τ``;
- **options**: the robot's gravity, integrator RK4, timestep ``dt / substeps``, contacts off,
  inertias not taken from geoms. Optional visual geoms (``visual=True``: capsules along the links,
  spheres at the centres of mass) have ``contype = conaffinity = 0`` and no mass, so they do not
  change the dynamics.

MuJoCo refuses a moving body whose mass or a principal moment of inertia is below its
``mjMINVAL`` (1e-15), and the point masses of the default two-link have zero moments: the
compiler's ``boundmass``/``boundinertia`` raise such values to ``mjMINVAL``, a change of at most
3·10⁻¹⁵ kg·m² per body (far below the agreement the tests measure).

The closed-form backends have no bodies: ``"paper-printed"`` (its printed M, C, G are not the
dynamics of any rigid bodies) is refused, and ``"two-link-closed-form"`` is pointed to
``flexjoint.load()``, the same arm as bodies.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._io import atomic_write
from ..errors import InvalidArgument, InvalidArgumentType
from ..links import PinocchioLinks
from ..robot import FlexibleJointRobot

__all__ = ["MJCFNames", "MINVAL", "mjcf_names", "to_mjcf", "write_mjcf", "check_timestep"]

#: MuJoCo's ``mjMINVAL``: the smallest mass and principal moment it accepts on a moving body
#: (written as the compiler's ``boundmass``/``boundinertia``; a test checks it equals MuJoCo's).
MINVAL = 1e-15
#: Suffixes of the names of the per-joint rotor body/joint, spring tendon and motor actuator.
ROTOR, SPRING, MOTOR = ":rotor", ":spring", ":motor"


@dataclass(frozen=True)
class MJCFNames:
    """The MJCF names of the elements of each joint (joints in the robot's order).

    Attributes
    ----------
    link_bodies, link_joints : tuple of str
        The arm body carrying joint ``j`` (the URDF child link's name) and the joint (``j``).
    rotor_bodies, rotor_joints, tendons, actuators : tuple of str
        ``j:rotor`` (body and joint), ``j:spring``, ``j:motor``.
    """

    link_bodies: tuple[str, ...]
    link_joints: tuple[str, ...]
    rotor_bodies: tuple[str, ...]
    rotor_joints: tuple[str, ...]
    tendons: tuple[str, ...]
    actuators: tuple[str, ...]


def _pinocchio_model(robot: object, argument: str = "robot") -> pin.Model:
    """The Pinocchio model of ``robot``, or the error saying why it has none."""
    if not isinstance(robot, FlexibleJointRobot):
        raise InvalidArgumentType(argument, "expected a flexjoint.FlexibleJointRobot "
                                            f"(flexjoint.load(...)), got {type(robot).__name__}")
    links = robot.links
    if links.kind == "paper-printed":
        raise InvalidArgument(argument, (
            "'paper-printed' cannot be written as MuJoCo bodies: the paper's printed M, C, G are "
            "not the dynamics of any rigid bodies (M12 = m1 l1 l2 cos(q1 - q2) has m1, its C is "
            "not the Christoffel C of its M, G1 is a constant); use the physical two-link "
            "instead: the robot 'two-link' (flexjoint.load(), models/two_link_fj.urdf)"))
    if not isinstance(links, PinocchioLinks):
        raise InvalidArgument(argument, (
            f"'{robot.name}' is a closed-form link model ({links.kind}) without bodies; use the "
            "same arm as bodies, the robot 'two-link' (flexjoint.load(), models/two_link_fj.urdf), "
            "or a URDF or example-robot-data robot"))
    return links.model


def _link_body_names(model: pin.Model) -> list[str]:
    """Per joint, the name of the URDF link it moves (the first body frame on the joint), else
    ``<joint>_link``."""
    names = []
    for j in range(1, model.njoints):
        body = next((f.name for f in model.frames
                     if f.type == pin.FrameType.BODY and f.parentJoint == j), None)
        names.append(str(body) if body is not None else f"{model.names[j]}_link")
    return names


def mjcf_names(robot: FlexibleJointRobot) -> MJCFNames:
    """The names :func:`to_mjcf` gives the elements of ``robot``'s joints (see :class:`MJCFNames`).

    Raises
    ------
    InvalidArgument
        A closed-form robot (no bodies), or names that would collide in MuJoCo.
    """
    model = _pinocchio_model(robot)
    joints = tuple(robot.joint_names)
    names = MJCFNames(
        link_bodies=tuple(_link_body_names(model)), link_joints=joints,
        rotor_bodies=tuple(j + ROTOR for j in joints), rotor_joints=tuple(j + ROTOR for j in joints),
        tendons=tuple(j + SPRING for j in joints), actuators=tuple(j + MOTOR for j in joints))
    for kind, group in (("body", names.link_bodies + names.rotor_bodies),
                        ("joint", names.link_joints + names.rotor_joints)):
        seen = {x for x in group if group.count(x) > 1}
        if seen:
            raise InvalidArgument("robot", f"'{robot.name}': the MuJoCo {kind} names "
                                           f"{sorted(seen)} would repeat; rename them in the URDF")
    return names


def check_timestep(dt: object, substeps: object) -> tuple[float, int]:
    """``dt`` [s] as a finite float > 0 and ``substeps`` as an int ≥ 1, or InvalidArgument."""
    try:
        dtf = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidArgument("dt", f"expected a control period in s (a number > 0), got {dt!r}") from None
    if isinstance(dt, bool) or not math.isfinite(dtf) or dtf <= 0:
        raise InvalidArgument("dt", f"expected a finite control period > 0 s, got {dt!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise InvalidArgument("substeps", f"expected an integer ≥ 1 (MuJoCo steps per control "
                                          f"period), got {substeps!r}")
    return dtf, int(substeps)


def _f(x: float) -> str:
    """A float in the shortest text that reads back to the same double."""
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float).ravel())


def _quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → MuJoCo quaternion ``(w, x, y, z)``."""
    c = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()  # (x, y, z, w)
    return np.array([c[3], c[0], c[1], c[2]])


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Principal moments [kg·m²] and the MuJoCo quaternion of the principal axes (None when the
    tensor is already diagonal: written as given, no rounding)."""
    I = np.asarray(inertia, dtype=float)
    if not np.any(I - np.diag(np.diag(I))):
        return np.diag(I).copy(), None
    w, V = np.linalg.eigh(0.5 * (I + I.T))
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    return np.maximum(w, 0.0), _quat(V)


def _motion_axis(model: pin.Model, data: pin.Data, j: int) -> tuple[str, np.ndarray]:
    """``("hinge" | "slide", unit axis in the joint frame)`` from Pinocchio's motion subspace."""
    s = np.array(data.joints[j].S, dtype=float).ravel()  # (linear, angular)
    if np.linalg.norm(s[3:]) > 0.5:
        return "hinge", s[3:] / np.linalg.norm(s[3:])
    return "slide", s[:3] / np.linalg.norm(s[:3])


def _perpendicular(g: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to gravity ``g`` (exactly, when g lies along a coordinate
    axis): the slide axis of a prismatic joint's rotor, so gravity does no work on it."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(g)))] = 1.0
    norm = float(np.linalg.norm(g))
    if norm == 0.0:
        return e
    u = e - (e @ g) / norm**2 * g
    return u / np.linalg.norm(u)


def _visual_radius(model: pin.Model) -> float:
    """Radius of the visual capsules [m]: 4 % of the longest joint-to-joint offset (≥ 1 mm)."""
    lengths = [float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints)]
    return max(0.04 * max(lengths, default=0.0), 1e-3)


def _add_link_body(parent: ET.Element, model: pin.Model, data: pin.Data, j: int,
                   children: dict[int, list[int]], ctx: dict) -> ET.Element:
    """The MJCF body of Pinocchio joint ``j`` (and, recursively, its subtree) under ``parent``."""
    pl = model.jointPlacements[j]
    body = ET.SubElement(parent, "body", name=ctx["names"].link_bodies[j - 1], pos=_vec(pl.translation),
                         quat=_vec(_quat(pl.rotation)))
    kind, axis = _motion_axis(model, data, j)
    attrs = {"name": str(model.names[j]), "type": kind, "axis": _vec(axis), "pos": "0 0 0", "limited": "false"}
    lo, hi = float(model.lowerPositionLimit[j - 1]), float(model.upperPositionLimit[j - 1])
    if math.isfinite(lo) and math.isfinite(hi) and hi > lo and max(abs(lo), abs(hi)) < 1e10:
        attrs["range"] = f"{_f(lo)} {_f(hi)}"
    ET.SubElement(body, "joint", attrs)
    Y = model.inertias[j]
    moments, iquat = _principal(Y.inertia)
    inertial = {"pos": _vec(Y.lever), "mass": _f(Y.mass), "diaginertia": _vec(moments)}
    if iquat is not None:
        inertial["quat"] = _vec(iquat)
    ET.SubElement(body, "inertial", inertial)
    if ctx["visual"]:
        geom = {"contype": "0", "conaffinity": "0", "mass": "0", "group": "1", "rgba": "0.6 0.6 0.7 1"}
        r = ctx["radius"]
        for c in children.get(j, []):
            tip = model.jointPlacements[c].translation
            if np.linalg.norm(tip) > 2 * r:
                ET.SubElement(body, "geom", type="capsule", size=_f(r), fromto=f"0 0 0 {_vec(tip)}", **geom)
        if Y.mass > 0:
            ET.SubElement(body, "geom", type="sphere", size=_f(1.5 * r), pos=_vec(Y.lever), **geom)
    for c in children.get(j, []):
        _add_link_body(body, model, data, c, children, ctx)
    return body


def to_mjcf(robot: FlexibleJointRobot, *, dt: float = 1e-4, substeps: int = 1, visual: bool = True) -> str:
    """The flexible-joint arm ``robot`` (eq. 1) as an MJCF document (layout: module docstring).

    Parameters
    ----------
    robot
        A flexible-joint robot on Pinocchio (a URDF, an example-robot-data name, ``flexjoint.load()``).
    dt
        Control period [s]; the MuJoCo timestep is ``dt / substeps``.
    substeps
        MuJoCo RK4 steps per control period (≥ 1).
    visual
        Add massless, collision-free visual geoms (no effect on the dynamics).

    Returns
    -------
    str
        The MJCF text (UTF-8, one ``<mujoco>`` element). Names: :func:`mjcf_names`.

    Raises
    ------
    InvalidArgumentType
        ``robot`` is not a :class:`~flexjoint.robot.FlexibleJointRobot`.
    InvalidArgument
        A closed-form robot (``"paper-printed"``, ``"two-link-closed-form"``), a bad ``dt`` or
        ``substeps``.
    """
    model = _pinocchio_model(robot)
    dt, substeps = check_timestep(dt, substeps)
    names = mjcf_names(robot)
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    g = np.array(model.gravity.linear, dtype=float)
    root = ET.Element("mujoco", model=robot.name)
    root.append(ET.Comment(f" flexible-joint arm '{robot.name}' written by flexjoint: link bodies, "
                           "rotor bodies (J, B), spring tendons L = theta - q (K), motors on the "
                           "rotors (ctrl = tau) "))
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="false",
                  boundmass=_f(MINVAL), boundinertia=_f(MINVAL))
    option = ET.SubElement(root, "option", timestep=_f(dt / substeps), integrator="RK4", gravity=_vec(g))
    ET.SubElement(option, "flag", contact="disable")
    world = ET.SubElement(root, "worldbody")
    children: dict[int, list[int]] = {}
    for j in range(1, model.njoints):
        children.setdefault(int(model.parents[j]), []).append(j)
    ctx = {"visual": bool(visual), "radius": _visual_radius(model), "names": names}
    for j in children.get(0, []):
        _add_link_body(world, model, data, j, children, ctx)
    tendon = ET.SubElement(root, "tendon")
    actuator = ET.SubElement(root, "actuator")
    slide_axis = _vec(_perpendicular(g))
    for k in range(robot.n):
        kind, _ = _motion_axis(model, data, k + 1)
        J = _f(robot.J[k])
        rotor = ET.SubElement(world, "body", name=names.rotor_bodies[k], pos="0 0 0")
        ET.SubElement(rotor, "joint", name=names.rotor_joints[k], type=kind, pos="0 0 0",
                      axis="0 0 1" if kind == "hinge" else slide_axis, damping=_f(robot.B[k]),
                      limited="false")
        ET.SubElement(rotor, "inertial", pos="0 0 0", mass=J, diaginertia=f"{J} {J} {J}")
        spring = ET.SubElement(tendon, "fixed", name=names.tendons[k], stiffness=_f(robot.K[k]),
                               springlength="0", limited="false")
        ET.SubElement(spring, "joint", joint=names.rotor_joints[k], coef="1")
        ET.SubElement(spring, "joint", joint=names.link_joints[k], coef="-1")
        ET.SubElement(actuator, "motor", name=names.actuators[k], joint=names.rotor_joints[k],
                      gear="1", ctrllimited="false", forcelimited="false")
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def write_mjcf(robot: FlexibleJointRobot, path: str | os.PathLike[str], **kwargs) -> Path:
    """Write :func:`to_mjcf` ``(robot, **kwargs)`` to ``path`` atomically; returns the path.

    The text is built (and every input checked) before the file is touched.
    """
    text = to_mjcf(robot, **kwargs)
    return atomic_write(path, text)
