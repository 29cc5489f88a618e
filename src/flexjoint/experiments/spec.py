"""``flexjoint sweep`` spec files (TOML) → a :class:`~flexjoint.experiments.case.Plan`.

A spec is validated completely before anything runs: an unknown key, a value of the wrong type,
an empty grid list or a bad range is one :class:`~flexjoint.errors.InvalidArgument` that names the
key. Layout::

    robot = "ur5"                 # flexjoint.load source (default "two-link")
    stiffness = 1000              # robot options: stiffness, motor_inertia, motor_damping, lock, gravity
    motor_inertia = 0.5
    motor_damping = 1.0
    scheme = ["csmc", "adrc"]     # one name or a list: csmc, adrc, smc, blsmc
    scenario = "paper"            # paper, nominal, arm
    duration = 5.0                # s
    # optional, any case field as a constant: dt, log_every, discretization, variation,
    # torque_limit (0 = unlimited), amplitude, start, omega_o, omega_c, order, lam, anti_windup,
    # eta, phi, disturbance_scale, stiffness_scale, motor_inertia_scale, mass_scale, noise_std, seed

    [grid]                        # Cartesian product of lists
    omega_o = [40, 80]
    input_gain_scale = [0.5, 1.0, 2.0]   # r = α/α0 through J: motor_inertia_scale = 1/r

    [random]                      # n draws, uniform in [low, high], seeded
    n = 200
    seed = 1
    stiffness_scale = [0.8, 1.2]

    [study]                       # optional: which shipped renderer draws the figures
    name = "montecarlo"

The plan is schemes × grid points × random draws; every scheme and grid point sees the same draws
(common random numbers), so schemes are compared on the same plants.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import paper
from ..errors import InvalidArgument, InvalidArgumentType
from .case import Case, Plan

try:  # Python ≥ 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml

__all__ = ["load_spec", "parse_spec", "plan_from_spec", "GRID_KEYS", "RANDOM_KEYS", "TOP_KEYS"]

_ROBOT_KEYS = ("robot", "stiffness", "motor_inertia", "motor_damping", "lock", "gravity")
#: Keys [grid] accepts (lists of values).
GRID_KEYS = ("omega_o", "omega_c", "order", "lam", "disturbance_scale", "start", "stiffness_scale",
             "motor_inertia_scale", "mass_scale", "input_gain_scale", "scenario")
#: Keys [random] accepts as [low, high] ranges (numbers only).
RANDOM_KEYS = ("omega_o", "omega_c", "lam", "disturbance_scale", "stiffness_scale", "motor_inertia_scale",
               "mass_scale", "input_gain_scale")
_CONSTANT_KEYS = ("dt", "log_every", "discretization", "variation", "torque_limit", "amplitude", "start",
                  "omega_o", "omega_c", "order", "lam", "anti_windup", "eta", "phi", "disturbance_scale",
                  "stiffness_scale", "motor_inertia_scale", "mass_scale", "noise_std", "seed", "windows")
#: Top-level keys.
TOP_KEYS = (*_ROBOT_KEYS, "scheme", "scenario", "duration", *_CONSTANT_KEYS, "grid", "random", "study", "name")

_NUMBER = (int, float)
_TYPES: dict[str, tuple[type, ...]] = {
    "robot": (str,), "lock": (list,), "gravity": _NUMBER, "scenario": (str,), "duration": _NUMBER,
    "dt": _NUMBER, "log_every": (int,), "discretization": (str,), "variation": (str,), "torque_limit": _NUMBER,
    "amplitude": _NUMBER, "start": (str,), "omega_o": _NUMBER, "omega_c": _NUMBER, "order": (int,),
    "lam": _NUMBER, "anti_windup": (str,), "eta": _NUMBER, "phi": _NUMBER, "disturbance_scale": _NUMBER,
    "stiffness_scale": _NUMBER, "motor_inertia_scale": _NUMBER, "mass_scale": _NUMBER, "noise_std": _NUMBER,
    "seed": (int,), "name": (str,), "input_gain_scale": _NUMBER, "windows": (list,),
}


def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _check_type(section: str, key: str, value: Any) -> None:
    types = _TYPES.get(key)
    if types is None:
        return
    ok = isinstance(value, types) and not isinstance(value, bool)
    if not ok:
        names = " or ".join("number" if t in (int, float) else t.__name__ for t in dict.fromkeys(types))
        raise InvalidArgumentType(_where(section, key), f"expected {names}, got {value!r}")


def _spring(key: str, value: Any) -> tuple[float, ...]:
    vals = value if isinstance(value, list) else [value]
    if not vals or not all(isinstance(v, _NUMBER) and not isinstance(v, bool) for v in vals):
        raise InvalidArgumentType(key, f"expected a number or a list of numbers, got {value!r}")
    return tuple(float(v) for v in vals)


def _unknown(section: str, given: dict, allowed: tuple[str, ...]) -> None:
    bad = [k for k in given if k not in allowed]
    if bad:
        raise InvalidArgument(_where(section, bad[0]), f"unknown key; valid keys{' in [' + section + ']' if section else ''}: "
                                                      f"{', '.join(sorted(set(allowed)))}")


def _case_kwargs(key: str, value: Any) -> dict[str, Any]:
    """A spec key/value → Case keyword arguments (``input_gain_scale`` r → J scale 1/r; a
    ``torque_limit`` of 0 → unlimited)."""
    if key == "input_gain_scale":
        if not value > 0:
            raise InvalidArgument("input_gain_scale", f"must be > 0, got {value!r}")
        return {"motor_inertia_scale": 1.0 / float(value)}
    if key == "torque_limit":
        return {"torque_limit": None if value == 0 else float(value)}
    if key == "windows":
        return {"windows": tuple(tuple(w) for w in value)}
    if key == "lock":
        return {"lock": tuple(value)}
    return {key: value}


def parse_spec(spec: dict[str, Any], *, source: str = "spec") -> dict[str, Any]:
    """Validate a spec mapping; returns it normalised (``scheme`` a list, ``grid``/``random``
    dicts, ``study`` a dict). Raises InvalidArgument / InvalidArgumentType naming the key."""
    if not isinstance(spec, dict):
        raise InvalidArgumentType(source, "a spec is a TOML table of keys")
    _unknown("", spec, TOP_KEYS)
    for k, v in spec.items():
        if k in ("stiffness", "motor_inertia", "motor_damping"):
            _spring(k, v)
        elif k == "scheme":
            names = v if isinstance(v, list) else [v]
            if not names or not all(isinstance(s, str) for s in names):
                raise InvalidArgumentType("scheme", f"expected a scheme name or a list of names, got {v!r}")
            for s in names:
                if s not in paper.SCHEMES:
                    raise InvalidArgument("scheme", f"unknown scheme {s!r}; valid: {', '.join(paper.SCHEMES)}")
        elif k not in ("grid", "random", "study"):
            _check_type("", k, v)
    grid = spec.get("grid", {})
    if not isinstance(grid, dict):
        raise InvalidArgumentType("grid", "expected a [grid] table")
    _unknown("grid", grid, GRID_KEYS)
    for k, vals in grid.items():
        if not isinstance(vals, list):
            raise InvalidArgumentType(f"grid.{k}", f"expected a list of values, got {vals!r}")
        if not vals:
            raise InvalidArgument(f"grid.{k}", "empty list: give at least one value")
        for v in vals:
            _check_type("grid", k, v)
    rnd = spec.get("random", {})
    if not isinstance(rnd, dict):
        raise InvalidArgumentType("random", "expected a [random] table")
    _unknown("random", rnd, ("n", "seed", *RANDOM_KEYS))
    if rnd:
        n = rnd.get("n")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InvalidArgument("random.n", f"the number of draws must be an integer ≥ 1, got {n!r}")
        seed = rnd.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InvalidArgument("random.seed", f"must be an integer ≥ 0, got {seed!r}")
        ranges = {k: v for k, v in rnd.items() if k not in ("n", "seed")}
        if not ranges:
            raise InvalidArgument("random", "no key to draw: add e.g. stiffness_scale = [0.8, 1.2]")
        for k, v in ranges.items():
            if (not isinstance(v, list) or len(v) != 2
                    or not all(isinstance(x, _NUMBER) and not isinstance(x, bool) and math.isfinite(x) for x in v)
                    or not v[0] <= v[1]):
                raise InvalidArgument(f"random.{k}", f"expected [low, high] with low ≤ high, got {v!r}")
            if k in grid:
                raise InvalidArgument(f"random.{k}", "also in [grid]: a key is either swept or drawn")
    study = spec.get("study", {})
    if not isinstance(study, dict):
        raise InvalidArgumentType("study", "expected a [study] table")
    from .studies import STUDY_KEYS

    _unknown("study", study, STUDY_KEYS)
    out = dict(spec)
    out["scheme"] = spec["scheme"] if isinstance(spec.get("scheme"), list) else [spec.get("scheme", "csmc")]
    out["grid"], out["random"], out["study"] = grid, rnd, study
    plan_from_spec(out)  # every case constructs (values in range, duration a multiple of dt, …)
    return out


def load_spec(path: str | os.PathLike) -> tuple[dict[str, Any], str]:
    """Read and validate a spec file; returns ``(spec, text)``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidArgument("SPEC", f"{p}: no such file") from None
    except OSError as exc:
        raise InvalidArgument("SPEC", f"{p}: cannot read ({exc.strerror})") from None
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise InvalidArgument("SPEC", f"{p}: not valid TOML ({exc})") from None
    return parse_spec(data, source=str(p)), text


def _draws(rnd: dict[str, Any]) -> list[dict[str, float]]:
    if not rnd:
        return [{}]
    rng = np.random.default_rng(int(rnd.get("seed", 0)))
    keys = sorted(k for k in rnd if k not in ("n", "seed"))
    values = {k: rng.uniform(rnd[k][0], rnd[k][1], size=int(rnd["n"])) for k in keys}
    return [{k: float(values[k][i]) for k in keys} for i in range(int(rnd["n"]))]


def plan_from_spec(spec: dict[str, Any]) -> Plan:
    """The plan of a validated spec: schemes × grid × random draws."""
    base: dict[str, Any] = {}
    for k in ("robot", *_CONSTANT_KEYS, "scenario", "duration", "lock", "gravity"):
        if k in spec:
            base.update(_case_kwargs(k, spec[k]))
    for k in ("stiffness", "motor_inertia", "motor_damping"):
        if k in spec:
            base[k] = _spring(k, spec[k])
    grid = spec.get("grid", {})
    gkeys = list(grid)
    cases = []
    draws = _draws(spec.get("random", {}))
    schemes = spec["scheme"] if isinstance(spec.get("scheme"), list) else [spec.get("scheme", "csmc")]
    for scheme in schemes:
        for point in itertools.product(*(grid[k] for k in gkeys)):
            for draw in draws:
                kw = dict(base, scheme=scheme)
                for k, v in [*zip(gkeys, point), *draw.items()]:
                    kw.update(_case_kwargs(k, v))
                try:
                    cases.append(Case(**kw))
                except (InvalidArgument, InvalidArgumentType):
                    raise
                except (TypeError, ValueError) as exc:
                    raise InvalidArgument("spec", f"{exc}") from None
    return Plan.of(cases, name=str(spec.get("name") or spec.get("study", {}).get("name") or "sweep"))
