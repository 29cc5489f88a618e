"""Loading a flexible-joint robot: names, the steps a URDF goes through, the spring–motor extension.

:func:`load` turns a *source* into a :class:`~flexjoint.robot.FlexibleJointRobot` (eq. 1):

- ``None`` or ``"two-link"``: the packaged physical two-link arm of Table 1
  (``models/two_link_fj.urdf`` on Pinocchio);
- ``"paper-printed"`` / ``"two-link-closed-form"``: the closed-form two-link plants
  (:class:`~flexjoint.links.ClosedFormLinks`);
- a path to a URDF file, or an example-robot-data name (``"ur5"``, ``"panda"``, ...; see
  :func:`available_robots`), always with a fixed base;
- ``"planar-chain-N"`` / ``"spatial-chain-N"``: the generated chain family, one arm cut into
  ``N`` links with its springs and motors sized to it (:func:`flexjoint.chains.family_parameters`).

A URDF goes through these steps, each raising :class:`flexjoint.errors.InvalidModel` with the
file, the link or joint and the fix:

1. :func:`~flexjoint.urdf.parse_urdf` reads the XML and :func:`~flexjoint.urdf.check_urdf_values`
   parses every number urdfdom would read, checks the kinematic tree and the joint axes, and
   rejects negative masses (:mod:`flexjoint.urdf`);
2. :func:`~flexjoint.urdf.check_link_inertias` refuses a link inertia that is not positive
   semi-definite and applies ``inertia=`` (warn / repair / strict) to one that breaks the triangle
   inequality;
3. Pinocchio builds the model; continuous joints become revolute joints without position limits
   (:func:`flexjoint.joints.revolute_for_continuous`);
4. locked joints are removed (``pinocchio.buildReducedModel``): those of ``lock=`` and, unless
   ``lock=`` names them, every mimic joint together with the joint it mimics (a gripper's fingers:
   a mimic joint has no motor of its own, and flexjoint models no mimic coupling), at the
   positions :func:`~flexjoint.joints.mimic_lock_positions` gives; then the joints that move no
   mass at all (:func:`~flexjoint.model_checks.massless_joints`: removing them changes nothing in
   the dynamics of the others);
5. :func:`~flexjoint.model_checks.check_physical_model` checks the rigid bodies the dynamics uses
   (links welded by fixed or locked joints merged): every moving joint moves some mass, every
   body's rotational inertia is positive semi-definite (a point mass, zero inertia, is allowed),
   and the link-side ``M(q)`` is positive definite (a singular one is reported with the joints
   that move no inertia and which to lock).

What the loader locked itself, and the link inertias that break the triangle inequality, are
recorded on the link side (``robot.links.locked``, ``.auto_locked``, ``.inertia_notes``) and said
as :class:`~flexjoint.errors.ModelWarning` lines, one per kind of lock and one per link.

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
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Union

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from . import chains
from .errors import InvalidArgument, InvalidModel, ModelWarning
from .inertias import INERTIA_MODES
from .joints import joint_kind, lock_joints, mimic_lock_positions, revolute_for_continuous
from .links import (
    TABLE1_LINK_PARAMS,
    ClosedFormLinks,
    LinkModel,
    PinocchioLinks,
    check_supported_joints,
)
from .model_checks import MASS_MATRIX_RTOL, check_physical_model, massless_joints
from .robot import SPRING_KEYS, SPRING_SYMBOL, SPRING_UNIT, FlexibleJointRobot, spring_array
from .urdf import (
    FLEXJOINT_URDF_NS,
    INERTIA_ATOL,
    INERTIA_RTOL,
    build_model,
    check_inertia_mode,
    check_link_inertias,
    check_urdf_values,
    mimic_relations,
    parse_urdf,
    read_extension,
)

__all__ = [
    "load",
    "load_links",
    "links_from_urdf",
    "available_robots",
    "mimic_lock_positions",
    "parse_urdf",
    "check_urdf_values",
    "check_physical_model",
    "MissingParameterError",
    "TABLE1_SPRING_MOTOR",
    "BUILTIN_ROBOTS",
    "TWO_LINK_URDF",
    "FLEXJOINT_URDF_NS",
    "INERTIA_MODES",
    "INERTIA_RTOL",
    "INERTIA_ATOL",
    "MASS_MATRIX_RTOL",
]

FloatArray = NDArray[np.float64]
#: ``lock=``: joint names (locked at their neutral position) or ``{name: position or None}``.
LockSpec = Union[Sequence[str], Mapping[str, Union[float, None]]]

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


def _normalize_lock(lock: LockSpec) -> tuple[list[str], dict[str, float]]:
    """``lock=`` as (the names to lock, the positions given for some of them [rad or m])."""
    if isinstance(lock, str):
        raise ValueError(f"lock must be a sequence of joint names, e.g. lock=({lock!r},); got the string {lock!r}")
    if isinstance(lock, Mapping):
        names = [str(k) for k in lock]
        try:
            values = {str(k): float(v) for k, v in lock.items() if v is not None}
        except (TypeError, ValueError):
            raise InvalidArgument("lock", f"joint positions must be numbers [rad or m] (or None for the "
                                          f"neutral position); got {dict(lock)!r}") from None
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


#: Why the loader locked a joint itself (``robot.links.auto_locked`` values).
MIMICKED, MASSLESS = "mimicked", "moves no mass"


def _lock(full: pin.Model, root: ET.Element, path: str | os.PathLike[str], src: str,
          lock: LockSpec) -> tuple[pin.Model, dict[str, float], dict[str, str]]:
    """The model with ``lock=`` and the mimic groups locked; the locked joints → positions; the
    joints the mimic rule added → why (``"mimics 'j'"``, or :data:`MIMICKED`)."""
    lock_names, lock_values = _normalize_lock(lock)
    names = list(full.names)[1:]
    unknown = [name for name in lock_names if name not in names]
    if unknown:
        raise ValueError(f"lock names joints that '{src}' does not have: {unknown}; its joints are {names}")
    mimic = mimic_relations(path, root)
    auto = {name: q for name, q in mimic_lock_positions(mimic, lock_names, lock_values, str(path)).items()
            if name in names}  # a joint mimicked may be a fixed one, or missing
    lock_names = lock_names + list(auto)
    lock_values = {**auto, **lock_values}
    check_supported_joints(full, src, skip=set(lock_names))
    if not lock_names:
        return full, {}, {}
    model, positions = lock_joints(full, src, lock_names, lock_values)
    why = {}
    for name in auto:
        of = mimic[name].joint if name in mimic else None
        missing = "" if of is None or of in names else ", not a moving joint of the URDF"
        why[name] = MIMICKED if of is None else f"mimics '{of}'{missing}"
    return model, positions, why


def _lock_massless(model: pin.Model, src: str) -> tuple[pin.Model, dict[str, float], dict[str, str]]:
    """``model`` with the joints that move no mass locked (:func:`massless_joints`: exactly no
    change to the dynamics of the others), unless that would lock every joint."""
    massless = massless_joints(model)
    if not massless or len(massless) == model.nv:
        return model, {}, {}
    reduced, positions = lock_joints(model, src, massless, {})
    return reduced, positions, {name: MASSLESS for name in massless}


def _notes(links: PinocchioLinks, mode: str) -> list[str]:
    """The :class:`~flexjoint.errors.ModelWarning` lines of a loaded link side."""
    src = links.source
    out = []
    mimic = {n: why for n, why in links.auto_locked.items() if why != MASSLESS}
    if mimic:
        parts = ", ".join(f"{name} = {links.locked[name]:g}" + ("" if why == MIMICKED else f" ({why})")
                          for name, why in mimic.items())
        first, why = next(iter(mimic.items()))
        of = re.match(r"mimics '([^']*)'", why)
        example = of.group(1) if of and of.group(1) in links.locked else first  # the joint followed
        out.append(f"robot '{src}': locked {parts} [rad or m]: a mimic joint has no motor of its own and "
                   "flexjoint models no mimic coupling, so it is locked with the joint it mimics; to lock "
                   f"them at other positions pass lock={{'{example}': POSITION}}")
    massless = [n for n, why in links.auto_locked.items() if why == MASSLESS]
    if massless:
        out.append(f"robot '{src}': locked {', '.join(massless)}: they move no mass (their links and every "
                   "link below them have mass 0 and no inertia), so they take no part in the dynamics; give "
                   "those links a <mass> and an <inertia> to keep them")
    other = {"warn": "inertia='repair' uses the nearest physical inertia, inertia='strict' refuses it",
             "repair": "inertia='warn' uses it as given, inertia='strict' refuses it"}.get(mode, "")
    for note in links.inertia_notes:
        out.append(f"robot '{src}': {note.describe()} ({other})")
    return out


def _warn(links: LinkModel, mode: str, stacklevel: int) -> None:
    if isinstance(links, PinocchioLinks):
        for line in _notes(links, mode):
            warnings.warn(line, ModelWarning, stacklevel=stacklevel + 1)


def _links_from_urdf(
    path: str | os.PathLike[str], lock: LockSpec, gravity: ArrayLike | None, source: str | None,
    root: ET.Element | None, inertia: str,
) -> PinocchioLinks:
    """:func:`links_from_urdf` without the warnings."""
    root = parse_urdf(path) if root is None else root
    src = str(path) if source is None else source
    mode = check_inertia_mode(inertia)
    check_urdf_values(path, root)
    built_root, inertia_notes = check_link_inertias(path, root, mode)
    original = build_model(path, None if built_root is root else built_root)
    full = revolute_for_continuous(original)
    if full.nv == 0:
        raise InvalidModel(f"URDF '{src}' has no movable joints (every joint is fixed); flexjoint models arms "
                           "with at least one revolute, continuous or prismatic joint")
    model, locked, auto = _lock(full, root, path, src, lock)
    model, more, massless = _lock_massless(model, src)
    check_physical_model(model, path, inertia=mode)
    if gravity is not None:
        model.gravity = pin.Motion(_gravity_vector(gravity), np.zeros(3))
    kinds_by_name = {str(original.names[j]): k for j, k in enumerate(_kinds(original), start=1)}
    kinds = [kinds_by_name[str(model.names[j])] for j in range(1, model.njoints)]
    return PinocchioLinks(model, source=src, joint_kinds=kinds, urdf_path=Path(path).resolve(),
                          locked={**locked, **more}, auto_locked={**auto, **massless},
                          inertia_notes=inertia_notes)


def links_from_urdf(
    path: str | os.PathLike[str],
    *,
    lock: LockSpec = (),
    gravity: ArrayLike | None = None,
    source: str | None = None,
    root: ET.Element | None = None,
    inertia: str = "warn",
) -> PinocchioLinks:
    """Build the link side of a fixed-base arm from a URDF file, checked (module docstring).

    Parameters
    ----------
    path
        URDF file. Parsed with a fixed base (no free-flyer is added).
    lock
        Joint names to fix (a reduced model, ``pin.buildReducedModel``) at their neutral position;
        or a mapping ``{name: position}`` [rad or m] (``None``: neutral). Mimic joints and the
        joints they mimic that ``lock`` leaves out are locked too
        (:func:`~flexjoint.joints.mimic_lock_positions`).
    gravity
        World gravity [m/s²]: a scalar ``g`` (gravity ``(0, 0, −g)``) or a 3-vector.
        ``None`` keeps Pinocchio's default ``(0, 0, −9.81)``.
    source
        Name used in messages (defaults to the path).
    root
        The already parsed ``<robot>`` element (parsed here when ``None``).
    inertia
        What to do with a link inertia that breaks the triangle inequality ``I1 + I2 ≥ I3``:
        ``"warn"`` (use it as given), ``"repair"`` (the nearest physical inertia,
        :func:`flexjoint.inertias.nearest_physical_inertia`) or ``"strict"`` (refuse it).

    Warns
    -----
    ModelWarning
        One line for the mimic joints locked, one per link inertia used as given or repaired.

    Raises
    ------
    FileNotFoundError
        Missing file.
    InvalidModel
        What :func:`check_urdf_values`, :func:`~flexjoint.urdf.check_link_inertias` and
        :func:`check_physical_model` reject; malformed XML; no movable joint.
    InvalidArgument
        ``inertia`` not one of ``"warn"``, ``"repair"``, ``"strict"``; a lock position that is
        not a finite number.
    ValueError
        A floating base or a joint of another unsupported type that was not locked; unknown
        names in ``lock``.
    """
    links = _links_from_urdf(path, lock, gravity, source, root, inertia)
    _warn(links, inertia, stacklevel=2)
    return links


def _kinds(model: pin.Model) -> list[str]:
    """The joint kinds of a model as built from its URDF (unsupported joints: their type)."""
    return [joint_kind(model.joints[j]) or model.joints[j].shortname() for j in range(1, model.njoints)]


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
    source: str, lock: LockSpec, gravity: ArrayLike | None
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
    lock: LockSpec,
    gravity: ArrayLike | None,
    inertia: str,
) -> tuple[str, LinkModel, dict[str, dict[str, float]]]:
    """(name, links, per-joint spring–motor data carried by the source)."""
    check_inertia_mode(inertia)
    if source is None:
        source = "two-link"
    if not isinstance(source, (str, os.PathLike)):
        raise ValueError(f"source must be a URDF path or a robot name; got {type(source).__name__}")
    if isinstance(source, str) and source in ("paper-printed", "two-link-closed-form"):
        return _closed_form_source(source, lock, gravity)
    if isinstance(source, str) and source == "two-link":
        path, name = TWO_LINK_URDF, "two-link"
    elif chains.parse_family_name(source) is not None:
        path, name = chains.family_urdf_path(source), str(source)
    elif _looks_like_path(source):
        path = _resolve_path(source)
        name = "two-link" if path.exists() and path.resolve() == TWO_LINK_URDF else Path(path).stem
    else:
        name = str(source)
        if name not in _erd_loaders():
            raise ValueError(
                f"unknown robot '{name}' (and not a path to a .urdf file); valid names: "
                + ", ".join(available_robots()) + ", and the chain family planar-chain-N, spatial-chain-N (N ≥ 1)"
            )
        path = _erd_urdf_path(name)
    root = parse_urdf(path)
    per_joint, file_gravity = read_extension(root, path)
    g = gravity if gravity is not None else file_gravity
    links = _links_from_urdf(path, lock, g, name, root, inertia)
    return name, links, per_joint


def load_links(
    source: str | os.PathLike[str] | None = None,
    *,
    lock: LockSpec = (),
    gravity: ArrayLike | None = None,
    inertia: str = "warn",
) -> LinkModel:
    """The link side only of :func:`load` (no spring–motor data needed); same arguments."""
    links = _resolve(source, lock, gravity, inertia)[1]
    _warn(links, inertia, stacklevel=2)
    return links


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
    lock: LockSpec = (),
    gravity: ArrayLike | None = None,
    inertia: str = "warn",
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
        ``{name: position}`` [rad or m] (``None``: neutral). The spring–motor parameters apply to
        the joints that remain. Mimic joints (a gripper's fingers) and the joints they mimic are
        locked whenever ``lock`` leaves them out — the joint they mimic at 0 (or its position
        here), each mimic joint where its relation puts it
        (:func:`~flexjoint.joints.mimic_lock_positions`) — and a
        :class:`~flexjoint.errors.ModelWarning` line says so: ``load("panda", ...)`` is the
        7-joint arm.
    gravity
        World gravity [m/s²]: scalar ``g`` (meaning ``(0, 0, −g)``) or a 3-vector (Pinocchio
        backends). ``None``: the source's value (``<flexjoint:gravity>``; Table 1's 9.8 for the
        built-ins), else Pinocchio's default ``(0, 0, −9.81)``.
    inertia
        A link inertia that is positive semi-definite but breaks the triangle inequality
        ``I1 + I2 ≥ I3`` (CAD exports): ``"warn"`` (default) uses it as given with one
        :class:`~flexjoint.errors.ModelWarning` line per link (link, principal moments, relative
        violation); ``"repair"`` uses the nearest physical inertia
        (:func:`flexjoint.inertias.nearest_physical_inertia`, moments moved by a third of the
        deficit each), one line per link; ``"strict"`` refuses it (:class:`InvalidModel`).

    Returns
    -------
    FlexibleJointRobot
        Continuous joints are revolute joints without position limits
        (``robot.joint_kinds`` says ``"continuous"``); ``robot.links.locked``,
        ``.auto_locked`` and ``.inertia_notes`` record what the loader locked and warned about.

    Warns
    -----
    ModelWarning
        Mimic joints locked; link inertias used as given or repaired.

    Raises
    ------
    FileNotFoundError
        A URDF path that does not exist.
    InvalidModel
        Malformed XML, or a URDF that is not a physical arm (see the module docstring).
    InvalidArgument
        ``inertia`` not one of ``"warn"``, ``"repair"``, ``"strict"``; a lock position that is not
        a finite number.
    ValueError
        An unknown name (the message lists the valid ones); a floating base or a spherical or
        planar joint that was not locked; non-positive K or J, negative B, wrong array lengths;
        and :class:`MissingParameterError` (a ``ValueError``) when the source carries no
        spring–motor data for some joints and the call gives none.

    Examples
    --------
    >>> robot = load()                                   # the Table 1 two-link, physical
    >>> ur5 = load("ur5", stiffness=1000, motor_inertia=0.5, motor_damping=1.0)
    >>> panda = load("panda", stiffness=1000, motor_inertia=0.5, motor_damping=1.0,
    ...              lock={"panda_finger_joint1": 0.02})    # fingers half open; both locked
    """
    name, links, per_joint = _resolve(source, lock, gravity, inertia)
    _warn(links, inertia, stacklevel=2)
    given = {"stiffness": stiffness, "motor_inertia": motor_inertia, "motor_damping": motor_damping}
    values = _spring_motor(name, links, per_joint, given)
    return FlexibleJointRobot(
        links, values["stiffness"], values["motor_inertia"], values["motor_damping"], name=name
    )
