"""Reading a URDF: its XML, the checks on its text, its mimic relations and link inertias, the
flexjoint extension (spring–motor data, gravity), and Pinocchio's model of it.

urdfdom (the parser under Pinocchio) prints ``Error:`` on a mass of ``"nan"`` or of text and goes
on with 0, and accepts a zero axis and a link that is the child of two joints; so flexjoint reads
the file first (:func:`parse_urdf`, :func:`check_urdf_values`), each problem an
:class:`~flexjoint.errors.InvalidModel` naming the file, the link or joint and the fix.

Link inertias (:func:`check_link_inertias`): a rotational inertia that is not positive
semi-definite is refused; one that is but breaks the triangle inequality ``I1 + I2 ≥ I3`` of its
principal moments (CAD exports of nearly rod-like links do, by a fraction of a percent) is
handled by the policy ``inertia=`` (:data:`flexjoint.inertias.INERTIA_MODES`): used as given with
a warning (default), repaired to the nearest physical inertia with a warning
(:func:`flexjoint.inertias.nearest_physical_inertia`), or refused.
"""

from __future__ import annotations

import copy
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import InvalidArgument, InvalidModel
from .inertias import (INERTIA_MODES, InertiaNote, excess, inertia_problem, nearest_physical_inertia,
                       triangle_violation)
from .joints import Mimic
from .robot import SPRING_KEYS

__all__ = [
    "parse_urdf",
    "check_urdf_values",
    "check_link_inertias",
    "check_inertia_mode",
    "mimic_relations",
    "build_model",
    "read_extension",
    "FLEXJOINT_URDF_NS",
    "INERTIA_RTOL",
    "INERTIA_ATOL",
]

FloatArray = NDArray[np.float64]

#: Relative tolerance of the inertia checks: a principal moment may be negative, and the triangle
#: inequality ``I1 + I2 ≥ I3`` may fail, by this much times the sum of the moments (rounding in the
#: URDF's printed digits and in Pinocchio's merging of welded links), plus
#: :data:`INERTIA_ATOL` [kg·m²] so that a point mass whose moments round to ±1e-35 passes.
INERTIA_RTOL = 1e-9
INERTIA_ATOL = 1e-12

_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")

#: XML namespace of the flexjoint URDF extension (``<flexjoint:transmission>``, ``<flexjoint:gravity>``).
FLEXJOINT_URDF_NS = "urn:flexjoint:urdf:1"


# --------------------------------------------------------------------------------------------
# the XML and the checks on its text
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
# mimic relations
# --------------------------------------------------------------------------------------------


def mimic_relations(path: str | os.PathLike[str], root: ET.Element) -> dict[str, Mimic]:
    """The moving joints of a URDF that carry a ``<mimic>`` element → their relation
    (:class:`flexjoint.joints.Mimic`), in document order (a fixed joint's ``<mimic>`` is ignored).

    A relation may name a joint the URDF does not have (some vendor files do; urdfdom accepts
    them): it is kept, and the loader locks the mimic joint where the relation puts it with that
    joint at 0.

    Raises
    ------
    InvalidModel
        A ``<mimic>`` without ``joint=``, or whose multiplier or offset is not a finite number.
    """
    p = Path(path)
    out: dict[str, Mimic] = {}
    for joint in root.findall("joint"):
        el = joint.find("mimic")
        if el is None or joint.get("type") == "fixed":  # a fixed joint's <mimic> moves nothing
            continue
        name = joint.get("name", "?")
        where = f"joint '{name}'"
        target = el.get("joint")
        if not target:
            raise InvalidModel(f"'{p}': {where} has a <mimic> without joint=\"...\"; name the joint it mimics")
        mult = _numbers(p, where, "<mimic multiplier", el.get("multiplier"), 1, "1")[0]
        offset = _numbers(p, where, "<mimic offset", el.get("offset"), 1, "0")[0]
        out[name] = Mimic(str(target), float(mult), float(offset))
    return out


# --------------------------------------------------------------------------------------------
# link inertias
# --------------------------------------------------------------------------------------------


def check_inertia_mode(inertia: Any) -> str:
    """``inertia`` if it is one of :data:`~flexjoint.inertias.INERTIA_MODES`, else
    :class:`~flexjoint.errors.InvalidArgument` naming the valid ones."""
    if not isinstance(inertia, str) or inertia not in INERTIA_MODES:
        raise InvalidArgument("inertia", f"must be one of {', '.join(map(repr, INERTIA_MODES))} (what to do "
                                         f"with a link inertia that breaks the triangle inequality); "
                                         f"got {inertia!r}")
    return inertia


def _link_inertia(link: ET.Element) -> FloatArray | None:
    """A link's ``<inertia>`` as a matrix [kg·m²] (``None`` without one); its numbers were
    checked by :func:`check_urdf_values`."""
    el = link.find("inertial/inertia")
    if el is None:
        return None
    v = {k: float(el.get(k, "0")) for k in _INERTIA_KEYS}
    return np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                     [v["ixz"], v["iyz"], v["izz"]]])


def _moving_links(root: ET.Element) -> set[str]:
    """The links with a moving (non-fixed) joint between them and the root link: the others are
    welded to the fixed base and never enter the dynamics."""
    parent = {}
    for joint in root.findall("joint"):
        child, par = joint.find("child"), joint.find("parent")
        if child is not None and par is not None:
            parent[child.get("link")] = (joint.get("type"), par.get("link"))
    moving: dict[str, bool] = {}

    def moves(link: str | None) -> bool:
        seen, result = [], False
        while link in parent:
            if link in moving:
                result = moving[link]
                break
            seen.append(link)
            kind, link = parent[link]
            if kind != "fixed":
                result = True
                break
        for name in seen:
            moving[name] = result
        return result

    return {str(link.get("name")) for link in root.findall("link") if moves(link.get("name"))}


def _strict_message(path: Path, notes: list[InertiaNote]) -> str:
    parts = []
    for note in notes:
        moments = ", ".join(f"{m:.6g}" for m in note.moments)
        parts.append(f"link '{note.link}' has a rotational inertia that breaks the triangle inequality "
                     f"I1 + I2 >= I3 (principal moments ({moments}) kg·m², {excess(note.violation)})")
    return (f"'{path}': " + "; ".join(parts) + ", which no real body has; fix the <inertia> (each "
            "principal moment at most the sum of the other two), or pass inertia='warn' to use it as "
            "given or inertia='repair' to use the nearest physical inertia")


def check_link_inertias(
    path: str | os.PathLike[str], root: ET.Element, inertia: str = "warn"
) -> tuple[ET.Element, tuple[InertiaNote, ...]]:
    """Check every link's rotational inertia; apply the policy ``inertia`` to those that break
    the triangle inequality.

    Parameters
    ----------
    path
        The URDF file (for the messages).
    root
        Its ``<robot>`` element (:func:`parse_urdf`), its numbers already checked by
        :func:`check_urdf_values`.
    inertia
        ``"warn"``, ``"repair"`` or ``"strict"`` (:data:`~flexjoint.inertias.INERTIA_MODES`).

    Links welded to the fixed base (no moving joint between them and the root link) are not
    checked: they never move, so their inertia enters no dynamics.

    Returns
    -------
    root : xml.etree.ElementTree.Element
        ``root`` itself, or with ``"repair"`` and a link repaired, a copy whose ``<inertia>``
        elements hold the repaired tensors (full double precision).
    notes : tuple of InertiaNote
        One per link that breaks the triangle inequality (beyond :data:`INERTIA_RTOL` of its
        moments plus :data:`INERTIA_ATOL`), in document order.

    Raises
    ------
    InvalidModel
        An inertia that is not positive semi-definite (any mode); with ``"strict"``, one that
        breaks the triangle inequality (every such link named).
    """
    p = Path(path)
    mode = check_inertia_mode(inertia)
    notes: list[InertiaNote] = []
    repairs: dict[str, FloatArray] = {}
    moving = _moving_links(root)
    for link in root.findall("link"):
        name = str(link.get("name"))
        matrix = _link_inertia(link) if name in moving else None
        if matrix is None:
            continue
        problem = inertia_problem(matrix, rtol=INERTIA_RTOL, atol=INERTIA_ATOL, allow_singular=True)
        if problem is None:
            continue
        moments = tuple(float(m) for m in np.linalg.eigvalsh(matrix))
        if "triangle" not in problem:
            raise InvalidModel(
                f"'{p}': link '{name}' has a rotational inertia that {problem} (principal moments "
                f"{np.round(moments, 12).tolist()} kg·m²), which no real body has; fix its <inertia> "
                "(every principal moment >= 0 and each at most the sum of the other two)")
        repaired = nearest_physical_inertia(matrix) if mode == "repair" else None
        if repaired is not None:
            repairs[name] = repaired
        notes.append(InertiaNote(name, moments, triangle_violation(matrix),  # type: ignore[arg-type]
                                 None if repaired is None else tuple(np.linalg.eigvalsh(repaired).tolist())))
    if mode == "strict" and notes:
        raise InvalidModel(_strict_message(p, notes))
    if repairs:
        root = copy.deepcopy(root)
        for link in root.findall("link"):
            if link.get("name") in repairs:
                _write_inertia(link, repairs[str(link.get("name"))])
    return root, tuple(notes)


def _write_inertia(link: ET.Element, matrix: FloatArray) -> None:
    """Set a link's ``<inertia>`` attributes to ``matrix`` (``repr``: exact round trip)."""
    el = link.find("inertial/inertia")
    assert el is not None
    index = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    for key, (i, j) in index.items():
        el.set(key, repr(float(matrix[i, j])))


# --------------------------------------------------------------------------------------------
# the spring–motor extension
# --------------------------------------------------------------------------------------------


def read_extension(root: ET.Element, path: Path) -> tuple[dict[str, dict[str, float]], FloatArray | None]:
    """Spring–motor data and gravity from the flexjoint URDF extension (:data:`FLEXJOINT_URDF_NS`).

    Returns
    -------
    per_joint : dict
        Joint name → ``{"stiffness" [N·m/rad], "motor_inertia" [kg·m²], "motor_damping"
        [N·m·s/rad]}`` (the keys given).
    gravity : numpy.ndarray or None
        ``<flexjoint:gravity value="gx gy gz"/>`` [m/s²], ``None`` without one.

    Raises
    ------
    InvalidModel
        An element without ``joint=``, a value that is not a number, gravity that is not 3 finite
        numbers, or data for a joint the URDF does not have.
    """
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


# --------------------------------------------------------------------------------------------
# Pinocchio's model of it
# --------------------------------------------------------------------------------------------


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


def build_model(path: str | os.PathLike[str], root: ET.Element | None = None) -> pin.Model:
    """Pinocchio's model of a URDF (fixed base), with urdfdom's ``Error:`` lines treated as fatal.

    Parameters
    ----------
    path
        The URDF file, read by ``pin.buildModelFromUrdf`` (and named in the messages).
    root
        When given (a copy :func:`check_link_inertias` repaired), the model is built from this
        element's XML instead (``pin.buildModelFromXML``).

    Notes
    -----
    urdfdom reports parse problems only on the C-level stderr (and for some it carries on with a
    default value), so that output is captured for the call: any ``Error:`` line becomes an
    :class:`InvalidModel` that quotes it; other output is passed on to stderr unchanged.
    """
    if root is None:
        build: Callable[[], Any] = lambda: pin.buildModelFromUrdf(str(path))  # noqa: E731
    else:
        xml = ET.tostring(root, encoding="unicode")
        build = lambda: pin.buildModelFromXML(xml)  # noqa: E731
    captured, model, error = _with_captured_stderr(build)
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
