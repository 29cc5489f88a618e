"""Loading a flexible-joint robot: names, URDF reading and checks, the spring–motor extension.

:func:`load` turns a *source* into a :class:`~flexjoint.robot.FlexibleJointRobot` (eq. 1):

- ``None`` or ``"two-link"``: the packaged physical two-link arm of Table 1
  (``models/two_link_fj.urdf`` on Pinocchio);
- ``"paper-printed"`` / ``"two-link-closed-form"``: the closed-form two-link plants
  (:class:`~flexjoint.links.ClosedFormLinks`);
- a path to a URDF file, or an example-robot-data name (``"ur5"``, ``"panda"``, ...; see
  :func:`available_robots`), always with a fixed base.

A URDF goes through three steps, each raising :class:`flexjoint.errors.InvalidModel` with the
file, the link or joint and the fix:

1. :func:`parse_urdf` reads the XML and :func:`check_urdf_values` parses every number urdfdom
   would read (urdfdom prints ``Error:`` on a mass of ``"nan"`` or of text and goes on with 0, so
   flexjoint reads them first), checks the kinematic tree (no link is the child of two joints)
   and the joint axes (finite, length > 0), and rejects negative masses;
2. Pinocchio builds the model; locked joints are removed (``pinocchio.buildReducedModel``);
3. :func:`check_physical_model` checks the rigid bodies the dynamics uses (links welded by fixed
   or locked joints merged): every moving joint moves some mass, every body's rotational inertia
   is positive semi-definite and satisfies the triangle inequality of its principal moments (a
   point mass, zero inertia, is allowed), and the link-side ``M(q)`` is positive definite.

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

import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .errors import InvalidArgument, InvalidModel
from .links import (
    TABLE1_LINK_PARAMS,
    ClosedFormLinks,
    LinkModel,
    PinocchioLinks,
    check_supported_joints,
    inertia_problem,
)
from .robot import SPRING_KEYS, SPRING_SYMBOL, SPRING_UNIT, FlexibleJointRobot, spring_array

__all__ = [
    "load",
    "load_links",
    "links_from_urdf",
    "available_robots",
    "parse_urdf",
    "check_urdf_values",
    "check_physical_model",
    "MissingParameterError",
    "TABLE1_SPRING_MOTOR",
    "BUILTIN_ROBOTS",
    "TWO_LINK_URDF",
    "FLEXJOINT_URDF_NS",
]

FloatArray = NDArray[np.float64]

#: XML namespace of the flexjoint URDF extension.
FLEXJOINT_URDF_NS = "urn:flexjoint:urdf:1"

#: The packaged physical two-link arm (Table 1 of the paper; docs/MODEL.md).
TWO_LINK_URDF: Path = Path(__file__).resolve().parent / "models" / "two_link_fj.urdf"

#: Table 1 of the paper, spring–motor layer: K [N·m/rad], J [kg·m²], B [N·m·s/rad] per joint.
TABLE1_SPRING_MOTOR: Mapping[str, float] = {"stiffness": 100.0, "motor_inertia": 1.0, "motor_damping": 0.9}

#: Built-in robot names → description.
BUILTIN_ROBOTS: Mapping[str, str] = {
    "two-link": "physical two-link arm of Table 1, models/two_link_fj.urdf on Pinocchio (the default)",
    "paper-printed": "the paper's Section 4 M, C, G exactly as printed, closed form, Table 1 values",
    "two-link-closed-form": "the physical two-link arm of Table 1 in closed form",
}

# example-robot-data 5.0.0 maps "ur3" to the UR5 loader; use the UR3 URDF for that name.
_ERD_URDF_OVERRIDES = {"ur3": ("ur_description", "urdf", "ur3_robot.urdf")}

#: Relative tolerance of the inertia checks: a principal moment may be negative, and the triangle
#: inequality ``I1 + I2 ≥ I3`` may fail, by this much times the sum of the moments (rounding in the
#: URDF's printed digits and in Pinocchio's merging of welded links), plus
#: :data:`INERTIA_ATOL` [kg·m²] so that a point mass whose moments round to ±1e-35 passes.
INERTIA_RTOL = 1e-9
INERTIA_ATOL = 1e-12

#: ``M(q)`` counts as singular when its smallest eigenvalue is below this times its largest (past
#: that, a solve with M loses every significant digit of a double).
MASS_MATRIX_RTOL = 1e-12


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
# example-robot-data and paths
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


# --------------------------------------------------------------------------------------------
# URDF reading and the checks on its text
# --------------------------------------------------------------------------------------------


def parse_urdf(path: str | os.PathLike[str]) -> ET.Element:
    """Parse a URDF file with :mod:`xml.etree` and return its ``<robot>`` root element.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    InvalidModel
        If the file is not well-formed XML, or its root element is not ``<robot>``.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(
            f"URDF file not found: '{p}' (resolved to '{p.resolve()}'); pass an existing .urdf path "
            "or a robot name (see flexjoint.loading.available_robots())"
        )
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        hint = ""
        if "unbound prefix" in str(exc):
            hint = (
                "; a prefixed element such as <flexjoint:transmission> needs "
                'xmlns:flexjoint="urn:flexjoint:urdf:1" on <robot>'
            )
        raise InvalidModel(f"malformed XML in URDF file '{p}': {exc}{hint}") from exc
    if root.tag != "robot":
        raise InvalidModel(f"'{p}' is not a URDF: its root element is <{root.tag}>, expected <robot>")
    return root


def _numbers(path: Path, where: str, attribute: str, raw: str | None, count: int, default: str) -> FloatArray:
    """``count`` finite floats from an attribute's text (``default`` when it is absent)."""
    text = default if raw is None else raw
    try:
        values = np.array([float(tok) for tok in text.split()], dtype=np.float64)
    except ValueError:
        values = np.array([])
    if values.shape != (count,) or not np.isfinite(values).all():
        what = "a finite number" if count == 1 else f"{count} finite numbers separated by spaces"
        raise InvalidModel(f"'{path}': {where}: {attribute}=\"{text}\"> must be {what}")
    return values


def _check_inertial(path: Path, link: ET.Element) -> None:
    """Every number of a link's ``<inertial>``; a mass that is not negative."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    where = f"link '{link.get('name')}'"
    mass_el = inertial.find("mass")
    mass = _numbers(path, where, "<mass value", None if mass_el is None else mass_el.get("value"), 1, "0")[0]
    if mass < 0.0:
        raise InvalidModel(
            f"'{path}': {where} has a negative mass {mass:g} kg; a mass is >= 0 kg "
            "(0 only for a massless frame with zero inertia)"
        )
    origin = inertial.find("origin")
    if origin is not None:
        _numbers(path, where, "<inertial><origin xyz", origin.get("xyz"), 3, "0 0 0")
        _numbers(path, where, "<inertial><origin rpy", origin.get("rpy"), 3, "0 0 0")
    inertia = inertial.find("inertia")
    if inertia is not None:
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            _numbers(path, where, f"<inertia {key}", inertia.get(key), 1, "0")


def _check_joint(path: Path, joint: ET.Element) -> None:
    """A joint's origin numbers and, for a moving joint, an axis that is finite with length > 0."""
    where = f"joint '{joint.get('name')}'"
    origin = joint.find("origin")
    if origin is not None:
        _numbers(path, where, "<origin xyz", origin.get("xyz"), 3, "0 0 0")
        _numbers(path, where, "<origin rpy", origin.get("rpy"), 3, "0 0 0")
    if joint.get("type") in ("fixed", "floating", "planar"):
        return
    axis_el = joint.find("axis")
    axis = _numbers(path, where, "<axis xyz", None if axis_el is None else axis_el.get("xyz"), 3, "1 0 0")
    if not np.linalg.norm(axis) > 0.0:
        raise InvalidModel(
            f"'{path}': {where} has a zero-length axis xyz=\"{axis_el.get('xyz') if axis_el is not None else ''}\"; "
            "give the direction it turns or slides about, e.g. <axis xyz=\"0 0 1\"/>"
        )


def _check_tree(path: Path, root: ET.Element) -> None:
    """The joints form a tree: known links, no link the child of two joints, one root link."""
    links = [link.get("name") for link in root.findall("link")]
    known = set(links)
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name = joint.get("name")
        ends = {}
        for end in ("parent", "child"):
            el = joint.find(end)
            ends[end] = None if el is None else el.get("link")
            if ends[end] not in known:
                raise InvalidModel(
                    f"'{path}': joint '{name}' names {end} link '{ends[end]}', which the URDF does not "
                    f"define; define <link name=\"{ends[end]}\"> or name one of {sorted(known)}"
                )
        child = ends["child"]
        if child in parent_of:
            raise InvalidModel(
                f"'{path}': link '{child}' is the child of two joints ('{parent_of[child]}' and '{name}'): "
                "a kinematic loop, which a URDF tree cannot hold; remove one of the two joints"
            )
        parent_of[child] = name
    roots = [link for link in links if link not in parent_of]
    if links and len(roots) != 1:
        found = "no root (every link is a joint's child: a loop)" if not roots else f"several roots {roots}"
        raise InvalidModel(
            f"'{path}': the links form {found}; a URDF tree has exactly one root link, the base, "
            "that no joint has as its child"
        )


def check_urdf_values(path: str | os.PathLike[str], root: ET.Element) -> None:
    """Check what urdfdom would read from a URDF, before Pinocchio reads it.

    urdfdom reports a mass of ``"nan"`` or of text only as a printed ``Error:`` and carries on
    with a mass of 0, and it accepts a zero axis and a link that is the child of two joints; so
    every number of ``<inertial>``, ``<origin>`` and ``<axis>`` is parsed here, and the tree is
    checked, first.

    Parameters
    ----------
    path
        The URDF file (for the messages).
    root
        Its ``<robot>`` element (:func:`parse_urdf`).

    Raises
    ------
    InvalidModel
        A number that is not finite or not a number; a negative mass; a moving joint's axis of
        length 0; a joint naming a link that does not exist; a link that is the child of two
        joints (a kinematic loop); not exactly one root link.
    """
    p = Path(path)
    for link in root.findall("link"):
        _check_inertial(p, link)
    for joint in root.findall("joint"):
        _check_joint(p, joint)
    _check_tree(p, root)


# --------------------------------------------------------------------------------------------
# the checks on the rigid bodies Pinocchio built
# --------------------------------------------------------------------------------------------


def _subtree_masses(model: pin.Model) -> FloatArray:
    """Mass [kg] carried by each joint: its body and every body below it (index 0 the world)."""
    mass = np.array([model.inertias[j].mass for j in range(model.njoints)], dtype=np.float64)
    for j in range(model.njoints - 1, 0, -1):
        mass[model.parents[j]] += mass[j]
    return mass


def _check_body_inertia(path: str, joint: str, inertia: pin.Inertia) -> None:
    """One body's rotational inertia at its centre of mass: symmetric, positive semi-definite, and
    ``I1 + I2 ≥ I3`` (:func:`flexjoint.links.inertia_problem` within :data:`INERTIA_RTOL` of the
    moments plus :data:`INERTIA_ATOL`)."""
    matrix = np.asarray(inertia.inertia, dtype=np.float64)
    problem = inertia_problem(matrix, rtol=INERTIA_RTOL, atol=INERTIA_ATOL, allow_singular=True)
    if problem is not None:
        moments = np.round(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)), 12).tolist()
        raise InvalidModel(
            f"'{path}': the body moved by joint '{joint}' has a rotational inertia that is {problem} "
            f"(principal moments {moments} kg·m²), which no real body has; fix its <inertia> (every "
            "principal moment >= 0 and each at most the sum of the other two)"
        )


def _sample_configurations(model: pin.Model, count: int = 3) -> list[FloatArray]:
    """The neutral configuration and ``count − 1`` seeded ones inside the joint limits."""
    rng = np.random.default_rng(0)
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -math.pi)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, math.pi)
    upper = np.where(upper > lower, upper, lower)
    out = [np.asarray(pin.neutral(model), dtype=np.float64)]
    out += [rng.uniform(lower, upper) for _ in range(count - 1)]
    return out


def check_physical_model(model: pin.Model, path: str | os.PathLike[str]) -> None:
    """Check the rigid bodies of a built (and reduced) Pinocchio model.

    Parameters
    ----------
    model
        Fixed-base model, one body per joint (links welded by fixed or locked joints merged).
    path
        Its URDF file or name, for the messages.

    Raises
    ------
    InvalidModel
        A joint that moves no mass (its body and every body below it weigh 0 kg); a body whose
        rotational inertia is not positive semi-definite or breaks the triangle inequality; a
        link-side ``M(q)`` that is not positive definite (smallest eigenvalue below
        :data:`MASS_MATRIX_RTOL` times the largest) at the neutral configuration or at two seeded
        configurations inside the joint limits.
    """
    src = str(path)
    carried = _subtree_masses(model)
    for j in range(1, model.njoints):
        name = str(model.names[j])
        if not carried[j] > 0.0:
            raise InvalidModel(
                f"'{src}': joint '{name}' moves no mass (its link and every link below it have mass "
                "0 kg), so its acceleration is undefined; give the links it moves a positive <mass>"
            )
        _check_body_inertia(src, name, model.inertias[j])
    data = model.createData()
    for k, q in enumerate(_sample_configurations(model)):
        M = np.triu(pin.crba(model, data, q))
        M = M + np.triu(M, 1).T
        eig = np.linalg.eigvalsh(M)
        if not eig[0] > MASS_MATRIX_RTOL * max(eig[-1], 0.0) or not np.isfinite(eig).all():
            at = "the neutral configuration" if k == 0 else f"q = {np.round(q, 4).tolist()}"
            weakest = str(model.names[1 + int(np.argmin(np.diag(M)))])
            raise InvalidModel(
                f"'{src}': the link-side mass matrix M(q) is singular at {at} (eigenvalues "
                f"{eig[0]:.3g} ... {eig[-1]:.3g}): some joint moves no inertia about its axis (the "
                f"smallest diagonal entry is joint '{weakest}'s); give the links it moves a mass and "
                "an inertia about that axis"
            )


# --------------------------------------------------------------------------------------------
# the spring–motor extension
# --------------------------------------------------------------------------------------------


def _read_extension(root: ET.Element, path: Path) -> tuple[dict[str, dict[str, float]], FloatArray | None]:
    """Spring–motor data and gravity from the flexjoint URDF extension."""
    per_joint: dict[str, dict[str, float]] = {}
    gravity: FloatArray | None = None
    tags = (f"{{{FLEXJOINT_URDF_NS}}}transmission", "flexjoint")
    for el in root:
        if el.tag in tags:
            joint = el.get("joint")
            if not joint:
                raise InvalidModel(f"'{path}': <{el.tag}> needs a joint=\"...\" attribute")
            entry = per_joint.setdefault(joint, {})
            for key in SPRING_KEYS:
                raw = el.get(key)
                if raw is None:
                    continue
                try:
                    entry[key] = float(raw)
                except ValueError as exc:
                    raise InvalidModel(f"'{path}': joint '{joint}': {key}=\"{raw}\" is not a number") from exc
        elif el.tag == f"{{{FLEXJOINT_URDF_NS}}}gravity":
            raw = el.get("value", "")
            try:
                g = np.array([float(s) for s in raw.split()])
            except ValueError as exc:
                raise InvalidModel(f"'{path}': <flexjoint:gravity value=\"{raw}\"> is not 3 numbers") from exc
            if g.shape != (3,) or not np.isfinite(g).all():
                raise InvalidModel(f"'{path}': <flexjoint:gravity value=\"{raw}\"> must be 3 finite numbers [m/s²]")
            gravity = g
    urdf_joints = {j.get("name") for j in root.findall("joint")}
    unknown = sorted(set(per_joint) - urdf_joints)
    if unknown:
        raise InvalidModel(f"'{path}': flexjoint transmission data for joints not in the URDF: {unknown}")
    return per_joint, gravity


# --------------------------------------------------------------------------------------------
# link side from a URDF
# --------------------------------------------------------------------------------------------


def _mimic_joints(root: ET.Element) -> dict[str, str]:
    """Joints of a URDF that carry a ``<mimic>`` element → the joint they mimic."""
    out: dict[str, str] = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            out[joint.get("name", "?")] = mimic.get("joint", "?")
    return out


def _normalize_lock(lock: Sequence[str] | Mapping[str, float]) -> tuple[list[str], dict[str, float]]:
    if isinstance(lock, str):
        raise ValueError(f"lock must be a sequence of joint names, e.g. lock=({lock!r},); got the string {lock!r}")
    if isinstance(lock, Mapping):
        names = [str(k) for k in lock]
        values = {str(k): float(v) for k, v in lock.items()}
        bad = {k: v for k, v in values.items() if not math.isfinite(v)}
        if bad:
            raise InvalidArgument("lock", f"joint positions must be finite [rad or m]; got {bad}")
        return names, values
    names = [str(k) for k in lock]
    return names, {}


def _gravity_vector(gravity: ArrayLike) -> FloatArray:
    g = np.asarray(gravity, dtype=np.float64)
    if g.ndim == 0:
        g = np.array([0.0, 0.0, -float(g)])
    if g.shape != (3,) or not np.isfinite(g).all():
        raise ValueError(
            f"gravity must be a finite scalar g [m/s²] (meaning (0, 0, -g)) or a 3-vector; got {gravity!r}"
        )
    return g


def _with_captured_stderr(call: Callable[[], Any]) -> tuple[str, Any, BaseException | None]:
    """Run ``call()`` with file descriptor 2 redirected to a temporary file (C-level output such
    as urdfdom's included); returns ``(captured text, result or None, exception or None)``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        result: Any = None
        error: BaseException | None = None
        try:
            result = call()
        except (RuntimeError, ValueError) as exc:
            error = exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        sink.seek(0)
        text = sink.read().decode("utf-8", "replace")
    return text, result, error


def _build_pinocchio_model(path: str | os.PathLike[str]) -> pin.Model:
    """``pin.buildModelFromUrdf`` with urdfdom's ``Error:`` lines treated as fatal.

    urdfdom reports parse problems only on the C-level stderr (and for some it carries on with a
    default value), so that output is captured for the call: any ``Error:`` line becomes an
    :class:`InvalidModel` that quotes it; other output is passed on to stderr unchanged.
    """
    captured, model, error = _with_captured_stderr(lambda: pin.buildModelFromUrdf(str(path)))
    reasons = [line.strip()[len("Error:"):].strip() for line in captured.splitlines()
               if line.strip().startswith("Error:")]
    if reasons or error is not None:
        detail = "; ".join(reasons) if reasons else str(error)
        raise InvalidModel(
            f"urdfdom / Pinocchio could not read URDF '{path}': {detail}; fix the element it names"
        ) from error
    if captured:
        sys.stderr.write(captured)
    return model


def _reduce(full: pin.Model, src: str, lock_names: list[str], lock_values: Mapping[str, float]) -> pin.Model:
    """``full`` with the joints ``lock_names`` fixed at neutral (or at ``lock_values``)."""
    q_ref = pin.neutral(full)
    for name, value in lock_values.items():
        jid = full.getJointId(name)
        jm = full.joints[jid]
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
    return model


def links_from_urdf(
    path: str | os.PathLike[str],
    *,
    lock: Sequence[str] | Mapping[str, float] = (),
    gravity: ArrayLike | None = None,
    source: str | None = None,
    root: ET.Element | None = None,
) -> PinocchioLinks:
    """Build the link side of a fixed-base arm from a URDF file, checked.

    Parameters
    ----------
    path
        URDF file. Parsed with a fixed base (no free-flyer is added).
    lock
        Joint names to fix (a reduced model, ``pin.buildReducedModel``), at the neutral
        configuration; or a mapping ``{name: position}`` [rad or m] for other positions.
    gravity
        World gravity [m/s²]: a scalar ``g`` (gravity ``(0, 0, −g)``) or a 3-vector.
        ``None`` keeps Pinocchio's default ``(0, 0, −9.81)``.
    source
        Name used in messages (defaults to the path).
    root
        The already parsed ``<robot>`` element (parsed here when ``None``).

    Raises
    ------
    FileNotFoundError
        Missing file.
    InvalidModel
        What :func:`check_urdf_values` and :func:`check_physical_model` reject; malformed XML.
    ValueError
        A floating base; joints with nq ≠ nv or of another unsupported type, or mimic joints,
        that were not locked; unknown names in ``lock``.
    """
    root = parse_urdf(path) if root is None else root
    src = str(path) if source is None else source
    check_urdf_values(path, root)
    full = _build_pinocchio_model(path)
    lock_names, lock_values = _normalize_lock(lock)
    names = list(full.names)[1:]
    unknown = [name for name in lock_names if name not in names]
    if unknown:
        raise ValueError(f"lock names joints that '{src}' does not have: {unknown}; its joints are {names}")
    remaining_mimic = {j: m for j, m in _mimic_joints(root).items() if j not in lock_names}
    check_supported_joints(full, src, mimic=remaining_mimic, skip=set(lock_names))
    model = _reduce(full, src, lock_names, lock_values) if lock_names else full
    if model.nv == 0:
        raise ValueError(f"URDF '{src}' has no movable joints")
    check_physical_model(model, path)
    if gravity is not None:
        model.gravity = pin.Motion(_gravity_vector(gravity), np.zeros(3))
    links = PinocchioLinks(model, source=src)
    links.urdf_path = Path(path).resolve()
    return links


# --------------------------------------------------------------------------------------------
# sources → robots
# --------------------------------------------------------------------------------------------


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


def _closed_form_source(
    source: str, lock: Sequence[str] | Mapping[str, float], gravity: ArrayLike | None
) -> tuple[str, LinkModel, dict[str, dict[str, float]]]:
    if tuple(lock):
        raise ValueError(f"'{source}' is a closed-form two-link robot: it has no joints to lock (got lock={lock!r})")
    params = dict(TABLE1_LINK_PARAMS)
    params["g"] = _closed_form_gravity(gravity, params["g"])
    kind = "paper-printed" if source == "paper-printed" else "two-link-physical"
    links: LinkModel = ClosedFormLinks(kind, params)
    table1 = {j: dict(TABLE1_SPRING_MOTOR) for j in links.joint_names}
    return source, links, table1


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
        return _closed_form_source(source, lock, gravity)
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
    links = links_from_urdf(path, lock=lock, gravity=g, source=name, root=root)
    return name, links, per_joint


def load_links(
    source: str | os.PathLike[str] | None = None,
    *,
    lock: Sequence[str] | Mapping[str, float] = (),
    gravity: ArrayLike | None = None,
) -> LinkModel:
    """The link side only of :func:`load` (no spring–motor data needed); same arguments."""
    return _resolve(source, lock, gravity)[1]


def _spring_motor(
    name: str, links: LinkModel, per_joint: Mapping[str, Mapping[str, float]], given: Mapping[str, Any]
) -> dict[str, FloatArray]:
    """K, J, B per joint: the call's value, else the source's; :class:`MissingParameterError`
    naming every joint and parameter that has neither."""
    values: dict[str, FloatArray] = {}
    missing: dict[str, list[str]] = {}
    for key in SPRING_KEYS:
        if given[key] is not None:
            values[key] = spring_array(key, given[key], links.joint_names)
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
            parts.append(f"{key} ({SPRING_SYMBOL[key]} [{SPRING_UNIT[key]}], {which})")
        example = ", ".join(f"{k}=..." for k in missing)
        raise MissingParameterError(
            f"robot '{name}' carries no spring–motor data for: " + "; ".join(parts)
            + f". Pass them to load(), e.g. flexjoint.load({name!r}, {example}) (a scalar broadcasts, "
            f"or one value per joint in the order {links.joint_names}), or add "
            "<flexjoint:transmission .../> elements to the URDF.",
            missing,
        )
    return values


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
    InvalidModel
        Malformed XML, or a URDF that is not a physical arm (see the module docstring).
    ValueError
        An unknown name (the message lists the valid ones); a floating base; joints with nq ≠ nv
        or mimic joints that were not locked; non-positive K or J, negative B, wrong array
        lengths; and :class:`MissingParameterError` (a ``ValueError``) when the source carries no
        spring–motor data for some joints and the call gives none.

    Examples
    --------
    >>> robot = load()                                   # the Table 1 two-link, physical
    >>> ur5 = load("ur5", stiffness=1000, motor_inertia=0.5, motor_damping=1.0)
    >>> panda = load("panda", stiffness=1000, motor_inertia=0.5, motor_damping=1.0,
    ...              lock=("panda_finger_joint1", "panda_finger_joint2"))
    """
    name, links, per_joint = _resolve(source, lock, gravity)
    given = {"stiffness": stiffness, "motor_inertia": motor_inertia, "motor_damping": motor_damping}
    values = _spring_motor(name, links, per_joint, given)
    return FlexibleJointRobot(
        links, values["stiffness"], values["motor_inertia"], values["motor_damping"], name=name
    )
