"""One run as plain data: :class:`Case` (frozen, hashable, JSON-serialisable) and :class:`Plan`.

A case names everything that decides a closed-loop run, i.e. everything ``flexjoint simulate``
can run: the robot (``flexjoint.load`` source, spring–motor data, locked joints, gravity) and the
plant, the scheme and its gains, the scenario and its parameters, constant parameter errors
(true = nominal × scale), start, duration, dt, substeps, measurement, logging and seed. Every
field is checked here, by type and range, once (:meth:`Case.named` words the messages for a
command line or a spec file); :func:`flexjoint.experiments.build` turns a case into a run.

Defaults that depend on the robot are resolved here, when the case is made, from the robot's
*name* (no robot is loaded): on the paper's arm (:data:`PAPER_ARMS`) the paper scenario and the
paper's gains; on any other robot the arm scenario and the design's gains
(:func:`flexjoint.design.design`); then the duration (50 s; 10 s for the arm scenario), the
torque limit (100 N·m; the URDF's effort limits for the arm scenario), the reference amplitude
(1 rad; the arm scenario's own, from the joint ranges), the GPIO order (the scheme's) and, with
the paper's gains, ω_o, ω_c, λ and dt (the paper's 0.1 ms). A case holds the resolved values, so two cases that mean the
same run are equal and share a :attr:`Case.case_id` whether a default was written out or not
(``Case(robot="ur5")`` is ``Case(robot="ur5", scenario="arm", gains="design", duration=10.0,
torque_limit="urdf")``). What cannot be resolved without loading the robot stays as asked:
``variation="auto"`` (decided by the robot's K, J and masses in the builder), the design's
gains (None: chosen by the design) and, with the design's gains, dt (None: the design's own
period, :func:`flexjoint.design.design_with_dt`: 0.1 ms when it carries the gains, else the
smaller one the design proposes; chosen by the builder, which says so in
``Setup.dt_from_design``). The checks that need dt (a whole number of periods, the log's
rows) use 0.1 ms for an unset dt: every period the design proposes divides it. :meth:`Case.replace`
resolves the defaults again for the
fields that were defaulted, so ``case.replace(robot="ur5")`` gets ur5's scenario and gains.

The :attr:`Case.case_id` is a hash of the canonical JSON of the resolved fields, the same in
every process, on every machine and in every result file.

(A little over 600 lines: the field checks are the definition of a case and stay beside it.)
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import math
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from .. import paper, rules
from ..design import BASE_DT
from ..errors import InvalidArgument, InvalidArgumentType
from ..inertias import INERTIA_MODES
from ..loading import TWO_LINK_URDF
from ..plant import PLANTS
from ..gains import DISCRETIZATIONS
from ..scenarios import SCENARIOS, STARTS

__all__ = ["Case", "Plan", "CASE_FIELDS", "FIELD_KINDS", "SCENARIOS", "VARIATIONS", "DISCRETIZATIONS",
           "STARTS", "GAINS", "PLANTS", "PAPER_ARMS", "is_paper_arm", "check_field"]

#: The paper's Section 4 arm under its built-in names: these get the paper's scenario and gains.
PAPER_ARMS = ("two-link", "two-link-closed-form", "paper-printed")

#: Where the gains come from: the paper's (ω_o = 40, ω_c = 9, λ = 2500) or
#: :func:`flexjoint.design.design` (from the arm's elastic modes); explicit ω_o, ω_c, λ override
#: either.
GAINS = ("paper", "design")
#: Parameter variation of the paper scenario: "auto" ("paper" when the paper's absolute ΔK, ΔJ,
#: Δm keep K, J and the masses positive on the robot, else "relative"), the paper's absolute
#: variation, the same without ΔJ, the relative variant for arms, none.
VARIATIONS = ("auto", "paper", "paper-no-dJ", "relative", "none")
ANTI_WINDUP = ("none", "clamp")
COMPENSATIONS = ("none", "model")
#: Default duration [s] per scenario.
DEFAULT_DURATION = {"paper": float(paper.SECTION4["duration"]), "nominal": float(paper.SECTION4["duration"]),
                    "arm": 10.0}
#: Default torque limit per scenario: the paper's 100 N·m, the URDF's effort limits for an arm.
DEFAULT_TORQUE_LIMIT = {"paper": float(paper.SECTION4["torque_limit"]),
                        "nominal": float(paper.SECTION4["torque_limit"]), "arm": "urdf"}
#: Default reference amplitude [rad] per scenario (None: the arm scenario's own).
DEFAULT_AMPLITUDE = {"paper": 1.0, "nominal": 1.0, "arm": None}
#: The fields a case resolves from others when they are left at these values (see the module
#: docstring); :meth:`Case.replace` resets defaulted ones to them.
UNRESOLVED: Mapping[str, Any] = {"scenario": None, "gains": None, "order": None, "omega_o": None,
                                 "omega_c": None, "lam": None, "duration": None, "torque_limit": "auto",
                                 "amplitude": None, "dt": None}

Name = Callable[[str], str]
_NOTHING = object()


def is_paper_arm(robot: str) -> bool:
    """Whether a ``flexjoint.load`` source is the paper's two-link (:data:`PAPER_ARMS`, or a path
    to the packaged ``models/two_link_fj.urdf``, which the loader names "two-link")."""
    if robot in PAPER_ARMS:
        return True
    if not (robot.lower().endswith(".urdf") or "/" in robot or os.sep in robot):
        return False
    p = Path(robot)
    if not p.exists() and not p.is_absolute():  # the loader's fallback: a path inside the package
        p = TWO_LINK_URDF.parents[1] / p
    return p.is_file() and p.resolve() == TWO_LINK_URDF


# ---------------------------------------------------------------------------------------------
# single fields: value → normalised value, or an error naming the argument


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _real(v: Any, arg: str, *, low: float | None = None, strict: bool = True, unit: str = "") -> float:
    """A finite number (``low``: > low, or ≥ low when not ``strict``)."""
    if not _is_number(v):
        raise InvalidArgumentType(arg, f"expected a number{unit and ' [' + unit + ']'}, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise InvalidArgument(arg, f"must be finite, got {v!r}")
    if low is not None and (x <= low if strict else x < low):
        raise InvalidArgument(arg, f"must be {'>' if strict else '≥'} {low:g}{unit and ' ' + unit}, got {v!r}")
    return x


def _integer(v: Any, arg: str, low: int, high: int | None = None) -> int:
    """An integer (not a bool, a float or a string) in [low, high]."""
    if not isinstance(v, numbers.Integral) or isinstance(v, bool):
        raise InvalidArgumentType(arg, f"expected an integer, got {v!r}")
    if v < low or (high is not None and v > high):
        rng = f"in {low}…{high}" if high is not None else f"≥ {low}"
        raise InvalidArgument(arg, f"must be an integer {rng}, got {v!r}")
    return int(v)


def _choice(v: Any, arg: str, allowed: Sequence[str]) -> str:
    if not isinstance(v, str) or v not in allowed:
        raise InvalidArgument(arg, f"must be one of {', '.join(allowed)}, got {v!r}")
    return v


def _sequence(v: Any, arg: str, what: str) -> list:
    """``v`` as a list when it is a list, tuple or array (a string is not a sequence here)."""
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)) and not hasattr(v, "__array__"):
        raise InvalidArgumentType(arg, f"expected {what}, got {v!r}")
    return list(v.tolist() if hasattr(v, "tolist") else v)


def _per_joint(v: Any, arg: str, *, low: float | None = None, strict: bool = True,
               unit: str = "") -> float | tuple[float, ...]:
    """A number, or one per joint (a tuple; a single value is the number)."""
    if _is_number(v):
        return _real(v, arg, low=low, strict=strict, unit=unit)
    seq = _sequence(v, arg, "a number or a list of numbers (one per joint)")
    if not seq:
        raise InvalidArgument(arg, "an empty list: give one value or one per joint")
    out = tuple(_real(x, arg, low=low, strict=strict, unit=unit) for x in seq)
    return out[0] if len(out) == 1 else out


def _springs(v: Any, arg: str) -> tuple[float, ...] | None:
    """K, J or B: None (the source's), a number or one per joint, all finite and > 0 (a tuple)."""
    if v is None:
        return None
    out = _per_joint(v, arg, low=0.0)
    return out if isinstance(out, tuple) else (out,)


def _robot(v: Any, arg: str) -> str:
    if isinstance(v, os.PathLike):
        v = os.fspath(v)
    if not isinstance(v, str) or not v:
        raise InvalidArgumentType(arg, f"expected a robot name or a URDF path, got {v!r}")
    return v


def _lock_entry(item: Any, arg: str) -> str:
    """A ``lock`` entry as ``"JOINT"`` or ``"JOINT=POS"`` (the command line's syntax)."""
    if isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[0], str) and item[0]:
        name, pos = item
        return name if pos is None else f"{name}={_real(pos, arg, unit='rad or m')!r}"
    if isinstance(item, str) and item and not item.startswith("="):
        name, sep, pos = item.partition("=")
        if not sep:
            return name
        try:
            return f"{name}={_real(float(pos), arg, unit='rad or m')!r}"
        except ValueError:
            pass
    raise InvalidArgumentType(arg, f"expected joint names, JOINT=POSITION strings or (name, position) "
                                   f"pairs, got {item!r}")


def lock_names(lock: Sequence[str]) -> list[str]:
    """The joint names of a normalised ``lock`` (``"JOINT=POS"`` → ``"JOINT"``)."""
    return [item.partition("=")[0] for item in lock]


def loader_lock(lock: Sequence[str]) -> tuple[str, ...] | dict[str, float | None]:
    """A normalised ``lock`` as ``flexjoint.load``'s ``lock=``: names, or ``{name: position or
    None}`` when a position was given."""
    if not any("=" in item for item in lock):
        return tuple(lock)
    return {name: (float(pos) if sep else None) for name, sep, pos in (item.partition("=") for item in lock)}


def _lock(v: Any, arg: str) -> tuple[str, ...]:
    if isinstance(v, str):
        raise InvalidArgumentType(arg, f"expected a list of joint names, got the string {v!r} "
                                       f"(one joint: ({v!r},))")
    if isinstance(v, Mapping):
        v = list(v.items())
    items = tuple(_lock_entry(item, arg) for item in _sequence(v, arg, "a list of joint names"))
    names = lock_names(items)
    twice = sorted({j for j in names if names.count(j) > 1})
    if twice:
        raise InvalidArgument(arg, f"joint {twice[0]!r} is listed twice: name each joint once")
    return items


def _as_tuple(v: Any) -> tuple:
    return v if isinstance(v, tuple) else (v,)


def _optional(check: Callable[[Any, str], Any]) -> Callable[[Any, str], Any]:
    return lambda v, arg: None if v is None else check(v, arg)


def _torque_limit(v: Any, arg: str) -> float | tuple[float, ...] | str | None:
    """"urdf", None (unlimited), a number ≥ 0 or one per joint (0: unlimited on that joint; all
    0: None)."""
    if v is None or v == "urdf":
        return v
    if isinstance(v, str):
        raise InvalidArgument(arg, f"must be 'urdf', None (unlimited), a number ≥ 0 N·m or one per joint "
                                   f"(0: unlimited), got {v!r}")
    out = _per_joint(v, arg, low=0.0, strict=False, unit="N·m")
    return None if all(x == 0 for x in _as_tuple(out)) else out


def _windows(v: Any, arg: str) -> tuple[tuple[float, float], ...] | None:
    """None, or (t0, t1) pairs with 0 ≤ t0 < t1, finite [s]."""
    if v is None:
        return None
    pairs = _sequence(v, arg, "a list of [t0, t1] windows [s]")
    out = []
    for w in pairs:
        if isinstance(w, str) or not hasattr(w, "__len__") or len(w) != 2 or not all(map(_is_number, w)):
            raise InvalidArgument(arg, f"each window is a pair [t0, t1] of numbers [s], got {w!r} in {v!r}")
        a, b = float(w[0]), float(w[1])
        if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
            raise InvalidArgument(arg, f"each window [t0, t1) needs finite 0 ≤ t0 < t1 [s], got {list(w)!r}")
        out.append((a, b))
    if not out:
        raise InvalidArgument(arg, "an empty list of windows: give at least one [t0, t1], or none at all")
    return tuple(out)


def _plant(v: Any, arg: str) -> str:
    if v not in PLANTS:
        raise InvalidArgument(arg, f"must be one of {', '.join(PLANTS)} (flexjoint's RK4 integration of "
                                   f"eq. 1, or MuJoCo's), got {v!r}")
    if v == "mujoco" and importlib.util.find_spec("mujoco") is None:
        raise InvalidArgument(arg, "'mujoco' needs the mujoco package: pip install 'flexjoint[mujoco]'")
    return v


def _scheme(v: Any, arg: str) -> paper.Scheme:
    """The scheme called ``v`` (Table 2's row names accepted)."""
    if not isinstance(v, str):
        raise InvalidArgumentType(arg, f"expected a scheme name ({', '.join(paper.SCHEMES)}), got {v!r}")
    try:
        return paper.scheme(v)
    except InvalidArgument as exc:
        raise InvalidArgument(arg, str(exc).split(": ", 1)[1]) from None


def _bool(v: Any, arg: str) -> bool:
    if not isinstance(v, bool):
        raise InvalidArgumentType(arg, f"expected true or false, got {v!r}")
    return v


def _positive(unit: str = "") -> Callable[[Any, str], float]:
    return lambda v, arg: _real(v, arg, low=0.0, unit=unit)


def _nonnegative(unit: str = "") -> Callable[[Any, str], float]:
    return lambda v, arg: _real(v, arg, low=0.0, strict=False, unit=unit)


#: Per field: its check (value, argument name) → normalised value (after the defaults are
#: resolved), and its column kind in a results table.
_FIELDS: Mapping[str, tuple[Callable[[Any, str], Any], str]] = {
    "robot": (_robot, "text"),
    "stiffness": (_springs, "text"),
    "motor_inertia": (_springs, "text"),
    "motor_damping": (_springs, "text"),
    "lock": (_lock, "text"),
    "inertia": (lambda v, a: _choice(v, a, INERTIA_MODES), "text"),
    "gravity": (_optional(lambda v, a: _real(v, a, unit="m/s²")), "float"),
    "plant": (lambda v, a: _plant(v, a), "text"),
    "scheme": (lambda v, a: _scheme(v, a).name, "text"),
    "gains": (lambda v, a: _choice(v, a, GAINS), "text"),
    "order": (lambda v, a: _integer(v, a, 1, 8), "int"),
    "omega_o": (_optional(_positive("rad/s")), "float"),
    "omega_c": (_optional(_positive("rad/s")), "float"),
    "lam": (_optional(_positive("rad/s⁵")), "float"),
    "anti_windup": (lambda v, a: _choice(v, a, ANTI_WINDUP), "text"),
    "compensation": (lambda v, a: _choice(v, a, COMPENSATIONS), "text"),
    "eta": (_positive("rad/s⁴"), "float"),
    "phi": (_positive("rad/s³"), "float"),
    "discretization": (lambda v, a: _choice(v, a, DISCRETIZATIONS), "text"),
    "scenario": (lambda v, a: _choice(v, a, SCENARIOS), "text"),
    "variation": (lambda v, a: _choice(v, a, VARIATIONS), "text"),
    "torque_limit": (_torque_limit, "text"),
    "amplitude": (_optional(lambda v, a: _per_joint(v, a, unit="rad")), "text"),
    "disturbance_scale": (lambda v, a: _per_joint(v, a), "text"),
    "stiffness_scale": (_positive(), "float"),
    "motor_inertia_scale": (_positive(), "float"),
    "mass_scale": (_positive(), "float"),
    "start": (lambda v, a: _choice(v, a, STARTS), "text"),
    "duration": (_positive("s"), "float"),
    "dt": (_optional(_positive("s")), "float"),
    "substeps": (lambda v, a: _integer(v, a, 1), "int"),
    "log_every": (lambda v, a: _integer(v, a, 1), "int"),
    "quantization": (_nonnegative("rad"), "float"),
    "noise_std": (_nonnegative("rad"), "float"),
    "seed": (lambda v, a: _integer(v, a, 0), "int"),
    "state_bound": (_positive(), "float"),
    "compute_xi": (_bool, "bool"),
    "windows": (_windows, "text"),
}


# ---------------------------------------------------------------------------------------------
# the whole case: defaults, then every field, then the rules between fields


def check_field(field: str, value: Any, arg: str | None = None) -> Any:
    """One field's own check (type and range; not the rules between fields, which need the whole
    case): the normalised value, or an error naming ``arg`` (default the field). The values a
    case resolves (:data:`UNRESOLVED`: None, "auto") pass as they are."""
    arg = field if arg is None else arg
    if field not in _FIELDS:
        raise InvalidArgument(arg, f"not a case field; valid: {', '.join(_FIELDS)}")
    sentinel = UNRESOLVED.get(field, _NOTHING)
    if value is sentinel or (isinstance(value, str) and isinstance(sentinel, str) and value == sentinel):
        return value
    return _FIELDS[field][0](value, arg)


def _resolve(d: dict[str, Any], name: Name) -> set[str]:
    """Fill the robot- and scenario-dependent defaults in ``d`` (see the module docstring);
    returns the names of the fields it filled."""
    filled = {k for k, v in UNRESOLVED.items() if d[k] is v or (isinstance(d[k], str) and d[k] == v)}
    robot = _robot(d["robot"], name("robot"))
    paper_arm = is_paper_arm(robot)
    if d["scenario"] is None:
        d["scenario"] = "paper" if paper_arm else "arm"
    if d["gains"] is None:
        d["gains"] = "paper" if paper_arm else "design"
    scenario = _choice(d["scenario"], name("scenario"), SCENARIOS)
    if d["duration"] is None:
        d["duration"] = DEFAULT_DURATION[scenario]
    if isinstance(d["torque_limit"], str) and d["torque_limit"] == "auto":
        d["torque_limit"] = DEFAULT_TORQUE_LIMIT[scenario]
    if d["amplitude"] is None:
        d["amplitude"] = DEFAULT_AMPLITUDE[scenario]
    if d["order"] is None:
        d["order"] = _scheme(d["scheme"], name("scheme")).order
    if d["gains"] == "paper":
        for k in ("omega_o", "omega_c", "lam"):
            if d[k] is None:
                d[k] = float(paper.GAINS[k])
        if d["dt"] is None:
            d["dt"] = float(paper.SECTION4["dt"])
    return filled


def checked_dt(dt: float | None) -> float:
    """The period [s] a case's checks use: its dt, or for an unset dt (the design's, chosen when
    the case is built) :data:`flexjoint.design.BASE_DT`, which every period the design proposes
    divides."""
    return BASE_DT if dt is None else dt


def _cross_checks(d: dict[str, Any], name: Name) -> None:
    """The rules between fields: the run's length, what only some schemes and scenarios use."""
    dt = checked_dt(d["dt"])
    steps = rules.periods(d["duration"], dt, duration_arg=name("duration"), dt_arg=name("dt"))
    rules.check_log_rows(steps, d["log_every"], duration=d["duration"], dt=dt,
                         log_every_arg=name("log_every"), duration_arg=name("duration"), dt_arg=name("dt"))
    if d["compensation"] != "none" and d["scheme"] not in ("csmc", "adrc"):
        raise InvalidArgument(name("compensation"), f"'{d['compensation']}' is built for csmc and adrc, "
                                                    f"not {d['scheme']}")
    if d["scenario"] != "paper":
        what = {"nominal": "has no disturbance and no parameter variation",
                "arm": "has its own (d1, d2 from the arm's gravity torques, K, J and masses ±10 %)"}[d["scenario"]]
        if d["variation"] != "auto":
            raise InvalidArgument(name("variation"), f"{d['variation']!r} applies to the paper scenario only; "
                                                     f"the {d['scenario']} scenario {what}")
        if any(x != 1.0 for x in _as_tuple(d["disturbance_scale"])):
            raise InvalidArgument(name("disturbance_scale"), f"scales the paper scenario's d1, d2 only; the "
                                                             f"{d['scenario']} scenario {what}")


def _normalise(given: Mapping[str, Any], name: Name) -> tuple[dict[str, Any], frozenset[str]]:
    """Every field of a case, resolved and checked: (values, the fields filled by defaults)."""
    unknown = [k for k in given if k not in _FIELDS]
    if unknown:
        raise InvalidArgument(name(unknown[0]), f"not a case field; valid: {', '.join(_FIELDS)}")
    d = {k: given.get(k, f.default) for k, f in _DEFAULTS.items()}
    filled = _resolve(d, name)
    out = {k: check(d[k], name(k)) for k, (check, _) in _FIELDS.items()}
    _cross_checks(out, name)
    return out, frozenset(filled)


@dataclass(frozen=True)
class Case:
    """One closed-loop run (defaults that depend on the robot: module docstring).

    Attributes
    ----------
    robot : str
        ``flexjoint.load`` source: "two-link" (the physical Table 1 arm), "paper-printed",
        "two-link-closed-form", an example-robot-data name or a URDF path.
    stiffness, motor_inertia, motor_damping : tuple of float, optional
        K [N·m/rad], J [kg·m²], B [N·m·s/rad], > 0 (one value broadcasts); None: the source's.
    lock : tuple of str
        Joints fixed at their neutral position, ``"JOINT"``, or at a position [rad or m],
        ``"JOINT=POS"`` (given as a list of names, of such strings, of ``(name, position)`` pairs
        or a mapping; a bare string is refused).
    inertia : str
        A link inertia that breaks the triangle inequality: "warn" (use it as given, default),
        "repair" (the nearest physical inertia) or "strict" (refuse the robot).
    gravity : float, optional
        Gravity magnitude [m/s²] along −z (Pinocchio robots); None: the source's.
    plant : {"flexjoint"}
        What integrates eq. (1): flexjoint's RK4 plant.
    scheme : {"csmc", "adrc", "smc", "blsmc"}
        The law (Table 2's "proposed" and "ADRC" are accepted and stored as csmc, adrc).
    gains : {"paper", "design"}
        Where ω_o, ω_c, λ come from: the paper's, or :func:`flexjoint.design.design` for the
        robot and scenario (default: "paper" on the paper's arm, else "design").
    order : int
        GPIO order m in 1…8 (default the scheme's: 5, or 1 for ADRC).
    omega_o, omega_c : float, optional
        Observer and tracking bandwidths [rad/s]; given, they override the gains' (with
        "paper" they are filled with 40 and 9; with "design" None lets the design choose).
    lam : float, optional
        CSMC gain λ [rad/s⁵] (eq. 13); "paper": 2500; "design": its rule R4.
    anti_windup : {"none", "clamp"}
        CSMC's.
    compensation : {"none", "model"}
        CSMC/ADRC beyond the paper: remove the nominal model's share −α0Γ̂ of ξ.
    eta, phi : float
        SMC/BLSMC switching gain η [rad/s⁴] and BLSMC boundary layer φ [rad/s³].
    discretization : {"zoh", "euler", "matched"}
        GPIO discretization (:data:`flexjoint.observers.DISCRETIZATIONS`).
    scenario : {"paper", "nominal", "arm"}
        :data:`flexjoint.scenarios.SCENARIOS` (default: "paper" on the paper's arm, else
        "arm"). The scenario without disturbances is "nominal" (``flexjoint simulate --scenario
        none`` is read as nominal).
    variation : {"auto", "paper", "paper-no-dJ", "relative", "none"}
        The paper scenario's parameter variation (:data:`VARIATIONS`); the other scenarios take
        only "auto".
    torque_limit : "urdf", float, tuple of float or None
        |τ| limit [N·m]: a number or one per joint (0: unlimited on that joint), "urdf" (the
        URDF's effort limits), None: unlimited (default: 100, "urdf" for the arm scenario).
    amplitude : float or tuple of float, optional
        Reference amplitude [rad], scalar or per joint, any finite value (default 1; the arm
        scenario: None, its own from the joint ranges).
    disturbance_scale : float or tuple of float
        Factor on the paper scenario's d1, d2 (0: no external disturbance); other scenarios
        take only 1.
    stiffness_scale, motor_inertia_scale, mass_scale : float
        Constant parameter errors, > 0: true K, J, body masses = nominal × scale (a scenario's
        variation, if any, acts on top).
    start : {"rest", "reference"}
    duration : float
        Simulated time [s], a whole number of dt (default 50 s; 10 s for the arm scenario).
    dt : float, optional
        Sampling period [s]. Default: the paper's 0.1 ms with the paper's gains; with the
        design's gains None, the design's own period (module docstring), chosen by the builder.
    substeps : int
        RK4 steps per control period (≥ 1).
    log_every : int
        Log every k-th control period; at least two samples must be logged.
    quantization, noise_std : float
        Measurement quantization step and noise standard deviation [rad], ≥ 0; ``seed`` (≥ 0)
        seeds the noise.
    state_bound : float
        A run stops ("diverged") when any |state| exceeds it.
    compute_xi : bool
        Compute the true ξ after the run (reverse flatness map) for the result.
    windows : tuple of (t0, t1), optional
        Metric windows [s]; None: Table 2's for the paper scenario, else the whole run.
    """

    robot: str = "two-link"
    stiffness: tuple[float, ...] | None = None
    motor_inertia: tuple[float, ...] | None = None
    motor_damping: tuple[float, ...] | None = None
    lock: tuple[str, ...] = ()
    inertia: str = "warn"
    gravity: float | None = None
    plant: str = "flexjoint"
    scheme: str = "csmc"
    gains: str | None = None
    order: int | None = None
    omega_o: float | None = None
    omega_c: float | None = None
    lam: float | None = None
    anti_windup: str = "none"
    compensation: str = "none"
    eta: float = paper.GAINS["eta"]
    phi: float = paper.GAINS["phi"]
    discretization: str = "matched"
    scenario: str | None = None
    variation: str = "auto"
    torque_limit: Any = "auto"
    amplitude: float | tuple[float, ...] | None = None
    disturbance_scale: float | tuple[float, ...] = 1.0
    stiffness_scale: float = 1.0
    motor_inertia_scale: float = 1.0
    mass_scale: float = 1.0
    start: str = "rest"
    duration: float | None = None
    dt: float | None = None
    substeps: int = 1
    log_every: int = 10
    quantization: float = 0.0
    noise_std: float = 0.0
    seed: int = 0
    state_bound: float = 1e6
    compute_xi: bool = True
    windows: tuple[tuple[float, float], ...] | None = None
    _defaulted: frozenset = field(default=frozenset(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        values, filled = _normalise({k: getattr(self, k) for k in CASE_FIELDS}, str)
        for k, v in values.items():  # frozen: the normalised values are set once, here
            object.__setattr__(self, k, v)
        object.__setattr__(self, "_defaulted", filled)

    @classmethod
    def named(cls, fields: Mapping[str, Any], names: Mapping[str, str]) -> "Case":
        """``Case(**fields)``, with every error naming the field as ``names`` maps it (a
        command's options, ``{"duration": "--duration"}``; a spec's keys, ``"grid.omega_o"``);
        unmapped fields keep their own names."""
        _normalise(fields, lambda k: names.get(k, k))
        return cls(**fields)

    # ------------------------------------------------------------------ identity
    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON types (tuples become lists)."""
        d = {k: getattr(self, k) for k in CASE_FIELDS}
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = [list(x) if isinstance(x, tuple) else x for x in v]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Case":
        """Inverse of :meth:`to_dict` (an unknown key raises :class:`InvalidArgument`)."""
        if not isinstance(d, Mapping):
            raise InvalidArgumentType("case", f"expected a mapping of case fields, got {type(d).__name__}")
        _normalise(d, str)
        return cls(**d)

    def to_json(self) -> str:
        """Canonical JSON: sorted keys, no spaces, floats as Python's shortest repr."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)

    @property
    def case_id(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`to_json` (stable across processes and runs)."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> "Case":
        """A copy with some fields changed, validated again; the fields this case got by default
        are resolved again (``replace(robot="ur5")`` gets ur5's scenario, gains, duration)."""
        kw = {k: (UNRESOLVED[k] if k in self._defaulted else getattr(self, k)) for k in CASE_FIELDS}
        kw.update(changes)
        return Case.named(kw, {})

    @property
    def steps(self) -> int:
        """Control periods of the run (:func:`flexjoint.rules.periods`); for an unset dt those at
        0.1 ms, the fewest the design's period can give (the builder counts them at its dt)."""
        return rules.periods(self.duration, checked_dt(self.dt))

    @property
    def metric_windows(self) -> tuple[tuple[float, float], ...]:
        """The windows the metrics are computed on (:attr:`windows`, or the default)."""
        if self.windows is not None:
            return self.windows
        if self.scenario == "paper":
            return paper.WINDOWS
        return ((0.0, self.duration),)

    def robot_key(self) -> tuple:
        """The fields that decide the loaded robot."""
        return (self.robot, self.stiffness, self.motor_inertia, self.motor_damping, self.lock, self.inertia,
                self.gravity)

    def check_robot(self, robot: Any, names: Mapping[str, str] | None = None) -> None:
        """The per-joint fields (amplitude, disturbance_scale, torque_limit) against ``robot``'s
        joint count (``names``: as :meth:`named`).

        Raises
        ------
        InvalidArgument
            A list whose length is not one value or one per joint.
        """
        names = names or {}
        for k in ("amplitude", "disturbance_scale", "torque_limit"):
            v = getattr(self, k)
            if isinstance(v, tuple) and len(v) != robot.n:
                raise InvalidArgument(names.get(k, k), (
                    f"got {len(v)} values ({','.join(f'{x:g}' for x in v)}) but '{robot.name}' has "
                    f"{robot.n} joints: give one value or {robot.n}, one per joint"))


#: Field names of :class:`Case`, in order (also the case columns of a results table).
CASE_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Case) if f.init)
_DEFAULTS = {f.name: f for f in dataclasses.fields(Case) if f.init}
#: Per field, its column type in a results table: "text", "int", "float" or "bool".
FIELD_KINDS: Mapping[str, str] = {k: _FIELDS[k][1] for k in CASE_FIELDS}
assert set(CASE_FIELDS) == set(_FIELDS), "every Case field has a check"


@dataclass(frozen=True)
class Plan:
    """An ordered list of distinct cases (duplicates are dropped, first kept).

    Attributes
    ----------
    cases : tuple of Case
    name : str
        A name for reports and progress bars.
    """

    cases: tuple[Case, ...] = ()
    name: str = "plan"
    _ids: tuple[str, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.cases, (str, bytes, Case)) or not isinstance(self.cases, Iterable):
            raise InvalidArgumentType("plan", f"expected a sequence of Case objects, got {type(self.cases).__name__}")
        seen: dict[str, Case] = {}
        for c in self.cases:
            if not isinstance(c, Case):
                raise InvalidArgumentType("plan", f"expected Case objects, got {type(c).__name__}")
            seen.setdefault(c.case_id, c)
        object.__setattr__(self, "cases", tuple(seen.values()))
        object.__setattr__(self, "_ids", tuple(seen))

    @classmethod
    def of(cls, cases: Iterable[Case], name: str = "plan") -> "Plan":
        return cls(tuple(cases), name)

    def __len__(self) -> int:
        return len(self.cases)

    def __iter__(self) -> Iterator[Case]:
        return iter(self.cases)

    @property
    def case_ids(self) -> tuple[str, ...]:
        return self._ids

    def without(self, done: Sequence[str] | set[str]) -> "Plan":
        """The cases whose id is not in ``done`` (for resuming)."""
        done = set(done)
        return Plan(tuple(c for c, i in zip(self.cases, self._ids) if i not in done), self.name)

    def __add__(self, other: "Plan") -> "Plan":
        return Plan(self.cases + tuple(other.cases), self.name)
