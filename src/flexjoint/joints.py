"""Joint kinds of a Pinocchio model, continuous joints as revolute ones, position limits, mimic
joints and locking.

A URDF ``continuous`` joint is a revolute joint without position limits. Pinocchio models it as
an *unbounded* revolute joint (``JointModelRUBX/RUBY/RUBZ``, ``JointModelRevoluteUnboundedUnaligned``)
whose configuration is ``(cos q, sin q)``: nq = 2, nv = 1. flexjoint's link side, its compiled
kernels, the flatness map and the SymPy derivation all take one coordinate per joint (the angle
``q`` [rad]), so :func:`revolute_for_continuous` rebuilds such a model with the same joint as a
revolute joint about the same axis (``JointModelRX/RY/RZ``, ``JointModelRevoluteUnaligned``) at
the same placement, with the same bodies, frames, effort, velocity and friction limits, damping,
armature and rotor data, and position limits ``∓``:data:`UNLIMITED` — what Pinocchio itself
fills in for a joint added without limits. The dynamics are unchanged: ``M, C, G`` of the
rebuilt model at angle ``q`` are those of the original at ``(cos q, sin q)``.

A mimic joint (``<mimic>`` in a URDF: ``q = multiplier · q_joint + offset``, a gripper's second
finger) has no motor of its own, and flexjoint models no mimic coupling: the loader locks each
group of a joint and the joints that mimic it (:func:`mimic_lock_positions`, :func:`lock_joints`).

The joint kinds flexjoint reports (``robot.joint_kinds``, ``flexjoint info``) are those of the
source: :data:`JOINT_KINDS`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import InvalidModel

__all__ = [
    "JOINT_KINDS",
    "UNLIMITED",
    "NO_LIMIT",
    "SUPPORTED_JOINT_TYPES",
    "joint_kind",
    "joint_kinds",
    "revolute_for_continuous",
    "position_limits",
    "check_supported_joints",
    "Mimic",
    "mimic_lock_positions",
    "lock_joints",
]

FloatArray = NDArray[np.float64]

#: The joint kinds flexjoint models (one coordinate each): revolute (with position limits),
#: continuous (revolute without limits) and prismatic.
JOINT_KINDS: tuple[str, ...] = ("revolute", "continuous", "prismatic")

#: Position limit [rad] given to a continuous joint rebuilt as revolute: the largest double, as
#: Pinocchio's ``Model.addJoint`` fills absent limits.
UNLIMITED: float = sys.float_info.max

#: A position limit of magnitude at or beyond this [rad or m] means "no limit" (URDF readers and
#: Pinocchio fill absent limits with huge values); :func:`position_limits` applies it.
NO_LIMIT: float = 1e10

_REVOLUTE = frozenset({"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"})
_PRISMATIC = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"})
#: Pinocchio's unbounded revolute joints → the bounded joint about the same axis (the unaligned
#: one is built from its axis, read from the joint's motion subspace).
_BOUNDED_OF = {"JointModelRUBX": pin.JointModelRX, "JointModelRUBY": pin.JointModelRY,
               "JointModelRUBZ": pin.JointModelRZ}
_UNBOUNDED_UNALIGNED = "JointModelRevoluteUnboundedUnaligned"

#: Pinocchio joint types flexjoint models: 1-dof revolute and prismatic joints (nq == nv) and the
#: unbounded revolute joints of URDF ``continuous`` joints (nq = 2, nv = 1), which
#: :func:`revolute_for_continuous` rebuilds as revolute joints without limits.
SUPPORTED_JOINT_TYPES: frozenset[str] = frozenset(_REVOLUTE | _PRISMATIC | set(_BOUNDED_OF) | {_UNBOUNDED_UNALIGNED})


def joint_kind(joint_model: pin.JointModel) -> str | None:
    """``"revolute"``, ``"continuous"`` or ``"prismatic"`` for a Pinocchio joint flexjoint models;
    ``None`` for any other (floating, spherical, planar, …)."""
    name = joint_model.shortname()
    if name in _REVOLUTE:
        return "revolute"
    if name in _BOUNDED_OF or name == _UNBOUNDED_UNALIGNED:
        return "continuous"
    if name in _PRISMATIC:
        return "prismatic"
    return None


def joint_kinds(model: pin.Model) -> tuple[str | None, ...]:
    """:func:`joint_kind` of every joint of ``model`` but the universe, in joint order."""
    return tuple(joint_kind(model.joints[j]) for j in range(1, model.njoints))


def _bounded_joint(model: pin.Model, data: pin.Data, j: int) -> pin.JointModel:
    """The revolute joint about the same axis as the unbounded revolute joint ``j``."""
    name = model.joints[j].shortname()
    if name in _BOUNDED_OF:
        return _BOUNDED_OF[name]()
    axis = np.array(data.joints[j].S, dtype=float).ravel()[3:]  # angular part, joint frame
    return pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis))


def _continuous_angle(q: FloatArray) -> float:
    """The angle [rad] of an unbounded revolute joint's configuration ``(cos q, sin q)``."""
    return float(np.arctan2(q[1], q[0]))


def revolute_for_continuous(model: pin.Model) -> pin.Model:
    """``model`` with every continuous joint rebuilt as a revolute joint without position limits.

    Parameters
    ----------
    model
        A Pinocchio model, possibly with unbounded revolute joints (nq = 2, nv = 1). Not modified.

    Returns
    -------
    pinocchio.Model
        ``model`` itself when it has no continuous joint; otherwise a new model with the same
        joints in the same order (same names, parents, placements, bodies, frames, effort,
        velocity and dry-friction limits, damping, armature, rotor inertia and gear ratio,
        gravity), each continuous joint replaced by the revolute joint about its axis with
        position limits ``±``:data:`UNLIMITED` rad. Named reference configurations are carried
        over with ``(cos q, sin q)`` turned into ``q = atan2(sin, cos)``.
    """
    kinds = joint_kinds(model)
    if "continuous" not in kinds:
        return model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    new = pin.Model()
    new.name = model.name
    new.gravity = pin.Motion(model.gravity)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        qs, vs = slice(jm.idx_q, jm.idx_q + jm.nq), slice(jm.idx_v, jm.idx_v + jm.nv)
        if kinds[j - 1] == "continuous":
            joint = _bounded_joint(model, data, j)
            lo, hi, margin = np.array([-UNLIMITED]), np.array([UNLIMITED]), np.zeros(1)
        else:
            joint = jm
            lo, hi = model.lowerPositionLimit[qs], model.upperPositionLimit[qs]
            margin = model.positionLimitMargin[qs]
        jid = new.addJoint(int(model.parents[j]), joint, model.jointPlacements[j], str(model.names[j]),
                           model.lowerEffortLimit[vs], model.upperEffortLimit[vs],
                           model.lowerVelocityLimit[vs], model.upperVelocityLimit[vs], lo, hi, margin,
                           model.lowerDryFrictionLimit[vs], model.upperDryFrictionLimit[vs],
                           model.damping[vs])
        new.inertias[jid] = pin.Inertia(model.inertias[j])
    for key in ("armature", "rotorInertia", "rotorGearRatio"):
        setattr(new, key, np.array(getattr(model, key), dtype=float))
    for f in range(1, model.nframes):
        new.addFrame(pin.Frame(model.frames[f]), False)  # the bodies' inertias are copied above
    for entry in model.referenceConfigurations:  # a std::map binding: entries with .key, .data
        new.referenceConfigurations[entry.key] = _angles(model, kinds, np.asarray(entry.data, dtype=float))
    return new


def _angles(model: pin.Model, kinds: tuple[str | None, ...], q: FloatArray) -> FloatArray:
    """A configuration of ``model`` (``(cos, sin)`` for continuous joints) as one angle per joint."""
    out = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        part = q[jm.idx_q: jm.idx_q + jm.nq]
        out.extend([_continuous_angle(part)] if kinds[j - 1] == "continuous" else part.tolist())
    return np.array(out)


def check_supported_joints(
    model: pin.Model, source: str, mimic: Mapping[str, str] | None = None, skip: set[str] | None = None
) -> None:
    """Raise ``ValueError`` naming every joint flexjoint cannot model (and not in ``skip``): a
    floating base, a joint that is not 1-dof revolute, continuous or prismatic, and the
    ``mimic`` joints given (joint → the joint it mimics), with the ``lock=`` that removes them."""
    skip = skip or set()
    mimic = mimic or {}
    floating: list[str] = []
    other: list[str] = []
    for j in range(1, model.njoints):
        name = str(model.names[j])
        if name in skip:
            continue
        jm = model.joints[j]
        kind = jm.shortname()
        if joint_kind(jm) is not None:
            continue
        label = f"'{name}' ({kind}, nq={jm.nq}, nv={jm.nv})"
        if kind == "JointModelFreeFlyer":
            floating.append(label)
        else:
            other.append(label)
    problems: list[str] = []
    lockable: list[str] = []
    if floating:
        problems.append(
            "a floating base " + ", ".join(floating) + " (flexjoint models fixed-base arms; remove the "
            "floating root joint from the URDF)"
        )
        lockable += [lab.split("'")[1] for lab in floating]
    if other:
        problems.append(
            "joints that are not 1-dof revolute, continuous or prismatic (spherical, planar, ...): "
            + ", ".join(other)
        )
        lockable += [lab.split("'")[1] for lab in other]
    if mimic:
        problems.append(
            "mimic joints (not independent, no spring-motor of their own): "
            + ", ".join(f"'{j}' mimics '{m}'" for j, m in mimic.items())
            + " (a gripper's fingers: lock the joint they mimic too)"
        )
        lockable += [m for m in mimic.values() if m not in lockable and m not in skip] + list(mimic)
    if problems:
        raise ValueError(
            f"'{source}' has " + "; and ".join(problems) + f". Lock them: lock={tuple(lockable)!r}"
        )


def position_limits(model: pin.Model) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Position limits of a model with one coordinate per joint [rad or m].

    Returns
    -------
    lower, upper : numpy.ndarray
        ``(nq,)`` each, the model's limits.
    bounded : numpy.ndarray of bool
        ``(nq,)``: both limits finite, of magnitude below :data:`NO_LIMIT`, and ``upper > lower``;
        where ``False`` the joint has no usable limits (a continuous joint, or a URDF without them).
    """
    lo = np.asarray(model.lowerPositionLimit, dtype=float).copy()
    hi = np.asarray(model.upperPositionLimit, dtype=float).copy()
    with np.errstate(invalid="ignore"):
        bounded = (np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < NO_LIMIT) & (np.abs(hi) < NO_LIMIT)
                   & (hi > lo))
    return lo, hi, bounded


# --------------------------------------------------------------------------------------------
# mimic joints and locking
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mimic:
    """A URDF ``<mimic joint=… multiplier=… offset=…/>``: ``q = multiplier · q_joint + offset``.

    Attributes
    ----------
    joint : str
        The joint mimicked.
    multiplier : float
        Dimensionless (default 1).
    offset : float
        [rad or m] (default 0).
    """

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


def _mimic_root(path: str, mimic: Mapping[str, Mimic], joint: str) -> str:
    """The joint at the end of ``joint``'s chain of mimic relations (itself if it mimics none)."""
    seen = [joint]
    while seen[-1] in mimic:
        nxt = mimic[seen[-1]].joint
        if nxt in seen:
            raise InvalidModel(f"'{path}': the mimic relations of joints {seen} form a loop; each mimic "
                               "chain must end at a joint that mimics none")
        seen.append(nxt)
    return seen[-1]


def mimic_lock_positions(
    mimic: Mapping[str, Mimic], lock_names: Sequence[str], lock_values: Mapping[str, float], path: str = "URDF"
) -> dict[str, float]:
    """The mimic joints, and the joints they mimic, that the caller did not lock → where to lock them.

    A mimic joint (``q = multiplier · q_joint + offset``) has no motor of its own and flexjoint
    models no mimic coupling, so each group — a joint and every joint that mimics it, directly or
    through others — is locked whole unless ``lock_names`` already holds all of it. Positions
    [rad or m]: the one ``lock_values`` gives; else, for the joint the group mimics, its neutral
    position 0; else, for a mimic joint, its relation applied to the position of the joint it
    mimics (so the gripper stays consistent: both fingers closed at 0 for a panda).

    Parameters
    ----------
    mimic
        :func:`flexjoint.urdf.mimic_relations` of the URDF.
    lock_names, lock_values
        The joints the caller locks and the positions given for some of them.
    path
        The URDF, for the message of a loop of mimic relations.

    Returns
    -------
    dict
        Joint name → position, for the joints to lock in addition to ``lock_names``, in URDF order.
    """
    groups: dict[str, list[str]] = {}
    for joint in mimic:
        groups.setdefault(_mimic_root(path, mimic, joint), []).append(joint)
    locked = set(lock_names)

    def position(joint: str) -> float:
        if joint in lock_values:
            return float(lock_values[joint])
        if joint in mimic and joint not in locked:
            rel = mimic[joint]
            return rel.multiplier * position(rel.joint) + rel.offset
        return 0.0

    out: dict[str, float] = {}
    for root, followers in groups.items():
        members = [root] + followers
        if all(m in locked for m in members):
            continue
        for m in members:
            if m not in locked:
                out[m] = position(m)
    return out


def lock_joints(full: pin.Model, src: str, lock_names: Sequence[str],
                lock_values: Mapping[str, float]) -> tuple[pin.Model, dict[str, float]]:
    """``full`` with the joints ``lock_names`` fixed (``pinocchio.buildReducedModel``).

    Parameters
    ----------
    full
        The model (one coordinate per 1-dof joint: continuous joints already rebuilt).
    src
        Its name, for the messages.
    lock_names
        The joints to lock, at their neutral position unless ``lock_values`` gives one.
    lock_values
        Joint name → position [rad or m], for 1-dof joints.

    Returns
    -------
    model : pinocchio.Model
        The reduced model.
    positions : dict
        Each locked joint → its position [rad or m] (NaN for a multi-dof joint, locked at its
        neutral configuration).

    Raises
    ------
    ValueError
        A position for a joint with nq ≠ 1; every joint locked.
    """
    q_ref = pin.neutral(full)
    for name, value in lock_values.items():
        jm = full.joints[full.getJointId(name)]
        if jm.nq != 1:
            raise ValueError(
                f"lock: joint '{name}' has nq = {jm.nq}; give it by name only (locked at "
                "its neutral configuration), not with a scalar position"
            )
        q_ref[jm.idx_q] = float(value)
    ids = [full.getJointId(name) for name in lock_names]
    model = pin.buildReducedModel(full, ids, q_ref)
    if model.nv == 0:
        raise ValueError(f"lock fixes every joint of '{src}'; at least one joint must remain")
    positions = {}
    for name, jid in zip(lock_names, ids):
        jm = full.joints[jid]
        positions[name] = float(q_ref[jm.idx_q]) if jm.nq == 1 else math.nan
    return model, positions
