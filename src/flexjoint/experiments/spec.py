"""``flexjoint sweep`` spec files (TOML) → a :class:`~flexjoint.experiments.case.Plan`.

A spec can set any :class:`~flexjoint.experiments.case.Case` field, as a constant at the top,
swept in ``[grid]`` or (numbers) drawn in ``[random]``; the fields it leaves out take the case's
defaults, the same as ``flexjoint simulate`` (on the paper's arm its scenario and gains, on any
other robot the arm scenario and the design). A spec is validated completely before anything
runs: an unknown key, a value of the wrong type or out of range, an empty grid list, a bad range,
an unknown study is one :class:`~flexjoint.errors.InvalidArgument` (or
:class:`~flexjoint.errors.InvalidArgumentType`) that names the key as written (``duration``,
``grid.omega_o``, ``random.stiffness_scale``, ``study.name``). Layout::

    robot = "ur5"                 # any case field as a constant: robot, stiffness, motor_inertia,
    stiffness = 1000              # motor_damping, lock, gravity, gains, order, omega_o, omega_c,
    motor_inertia = 0.5           # lam, compensation, scenario, variation, torque_limit ("urdf",
    motor_damping = 1.0           # 0 = unlimited), amplitude, start, duration, dt, substeps,
    scheme = ["csmc", "adrc"]     # quantization, noise_std, seed, windows, … (scheme: one name or
    scenario = "arm"              # a list, swept like a [grid] key)
    duration = 5.0                # s

    [grid]                        # Cartesian product of lists (any case field)
    omega_o = [40, 80]
    input_gain_scale = [0.5, 1.0, 2.0]   # r = α/α0 through J: motor_inertia_scale = 1/r

    [random]                      # n draws, uniform in [low, high], seeded (numeric fields)
    n = 200
    seed = 1
    stiffness_scale = [0.8, 1.2]

    [study]                       # optional: which shipped renderer draws the figures
    name = "montecarlo"           # robustness, montecarlo or tuning

The plan is schemes × grid points × random draws; every scheme and grid point sees the same draws
(common random numbers), so schemes are compared on the same plants. Its size is counted from the
spec before any case is made (:func:`plan_size`) and refused above :data:`MAX_CASES` (split such a
study into several specs, each a slice of one [grid] list or of the draws, with its own --out);
the grid points are generated one at a time.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..errors import InvalidArgument, InvalidArgumentType
from .case import CASE_FIELDS, FIELD_KINDS, Case, Plan, check_field
from .studies import STUDY_KEYS, check_study

try:  # Python ≥ 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as _toml

__all__ = ["load_spec", "load_plan", "parse_spec", "plan_from_spec", "plan_size", "GRID_KEYS", "RANDOM_KEYS",
           "TOP_KEYS", "MAX_CASES"]

#: The largest plan a spec may describe (cases): above it the spec is refused before any case is
#: made. At ~0.1 ms to make and check a case and ≥ 0.1 s to run one, 10⁵ cases are hours of
#: compute; split a larger study into several specs (one slice of a [grid] list each).
MAX_CASES = 100_000

#: The spec's own key for the input-gain ratio r = α/α0, set through the motor inertia (J0/r).
INPUT_GAIN = "input_gain_scale"
#: Keys [grid] accepts (lists of values): every case field, and :data:`INPUT_GAIN`.
GRID_KEYS = (*CASE_FIELDS, INPUT_GAIN)
#: Keys [random] accepts as [low, high] ranges: the case's numeric fields, and :data:`INPUT_GAIN`.
RANDOM_KEYS = (*(k for k in CASE_FIELDS if FIELD_KINDS[k] == "float"), "amplitude", "disturbance_scale",
               INPUT_GAIN)
#: Top-level keys: every case field (constants; ``scheme`` may be a list), :data:`INPUT_GAIN`,
#: the plan's ``name`` and the tables.
TOP_KEYS = (*CASE_FIELDS, INPUT_GAIN, "name", "grid", "random", "study")
_TABLES = ("grid", "random", "study")


def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _unknown(section: str, given: dict, allowed: tuple[str, ...]) -> None:
    bad = [k for k in given if k not in allowed]
    if bad:
        raise InvalidArgument(_where(section, bad[0]), f"unknown key; valid keys{' in [' + section + ']' if section else ''}: "
                                                      f"{', '.join(sorted(set(allowed)))}")


def _check_value(key: str, value: Any, arg: str) -> None:
    """One value of ``key`` (a case field or :data:`INPUT_GAIN`), its error naming ``arg``."""
    if key == INPUT_GAIN:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidArgumentType(arg, f"expected a number (r = α/α0), got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise InvalidArgument(arg, f"must be finite and > 0, got {value!r}")
    else:
        check_field(key, value, arg)


def _table(spec: dict[str, Any], name: str) -> dict[str, Any]:
    t = spec.get(name, {})
    if not isinstance(t, dict):
        raise InvalidArgumentType(name, f"expected a [{name}] table, got {t!r}")
    return t


def _check_top(spec: dict[str, Any]) -> None:
    for k, v in spec.items():
        if k in _TABLES:
            continue
        if k == "name":
            if not isinstance(v, str):
                raise InvalidArgumentType("name", f"expected a text, got {v!r}")
        elif k == "scheme" and isinstance(v, list):
            if not v:
                raise InvalidArgument("scheme", "an empty list: give at least one scheme")
            for s in v:
                check_field("scheme", s, "scheme")
        else:
            _check_value(k, v, k)


def _check_grid(grid: dict[str, Any], top: dict[str, Any]) -> None:
    _unknown("grid", grid, GRID_KEYS)
    for k, vals in grid.items():
        if not isinstance(vals, list):
            raise InvalidArgumentType(f"grid.{k}", f"expected a list of values, got {vals!r}")
        if not vals:
            raise InvalidArgument(f"grid.{k}", "empty list: give at least one value")
        if k in top:
            raise InvalidArgument(f"grid.{k}", f"also given at the top ({k} = {top[k]!r}): a key is either "
                                               "constant or swept")
        for v in vals:
            _check_value(k, v, f"grid.{k}")


def _check_random(rnd: dict[str, Any], grid: dict[str, Any], top: dict[str, Any]) -> None:
    _unknown("random", rnd, ("n", "seed", *RANDOM_KEYS))
    if not rnd:
        return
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
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
                or not v[0] <= v[1]):
            raise InvalidArgument(f"random.{k}", f"expected [low, high] with low ≤ high, got {v!r}")
        for x in v:
            _check_value(k, float(x), f"random.{k}")
        if k in grid or k in top:
            raise InvalidArgument(f"random.{k}", f"also in {'[grid]' if k in grid else 'the top'}: a key is "
                                                 "either constant, swept or drawn")


def plan_size(spec: dict[str, Any]) -> int:
    """The number of cases a checked spec describes (schemes × grid points × draws), counted
    without making any."""
    schemes = spec.get("scheme", "csmc")
    n = len(schemes) if isinstance(schemes, list) else 1
    for vals in spec.get("grid", {}).values():
        n *= len(vals)
    return n * int(spec.get("random", {}).get("n", 1) or 1)


def _check_size(spec: dict[str, Any]) -> None:
    n = plan_size(spec)
    if n <= MAX_CASES:
        return
    grid = spec.get("grid", {})
    sizes = {f"grid.{k}": len(v) for k, v in grid.items()}
    if spec.get("random"):
        sizes["random.n"] = int(spec["random"]["n"])
    if isinstance(spec.get("scheme"), list):
        sizes["scheme"] = len(spec["scheme"])
    key = max(sizes, key=sizes.get) if sizes else "grid"
    raise InvalidArgument(key, f"the spec describes {n:,} cases (schemes × grid × draws), more than one sweep "
                               f"takes ({MAX_CASES:,}); split it into several specs, each with a slice of {key} "
                               "and its own --out")


def parse_spec(spec: dict[str, Any], *, source: str = "spec", cases: bool = True) -> dict[str, Any]:
    """Validate a spec mapping; returns it normalised (``scheme`` a list, ``grid``/``random``
    dicts, ``study`` a dict). Raises InvalidArgument / InvalidArgumentType naming the key.

    ``cases=False`` skips making every case (:func:`plan_from_spec` makes and checks them; for a
    caller that builds the plan next anyway, :func:`load_plan`)."""
    if not isinstance(spec, dict):
        raise InvalidArgumentType(source, "a spec is a TOML table of keys")
    _unknown("", spec, TOP_KEYS)
    _check_top(spec)
    top = {k: v for k, v in spec.items() if k not in (*_TABLES, "name")}
    grid, rnd, study = _table(spec, "grid"), _table(spec, "random"), _table(spec, "study")
    _check_grid(grid, top)
    _check_random(rnd, grid, top)
    _unknown("study", study, STUDY_KEYS)
    check_study({"study": study})
    out = dict(spec)
    out["scheme"] = spec["scheme"] if isinstance(spec.get("scheme"), list) else [spec.get("scheme", "csmc")]
    out["grid"], out["random"], out["study"] = grid, rnd, study
    _check_size(out)
    if cases:
        for _ in _cases(out):  # every case constructs (the rules between fields, defaults resolved)
            pass
    return out


def load_spec(path: str | os.PathLike, *, cases: bool = True) -> tuple[dict[str, Any], str]:
    """Read and validate a spec file; returns ``(spec, text)`` (``cases``: as :func:`parse_spec`).

    Raises
    ------
    InvalidArgument, InvalidArgumentType
        Naming ``SPEC`` and the file (missing, unreadable, not UTF-8, not TOML), or the key."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidArgument("SPEC", f"{p}: no such file") from None
    except UnicodeDecodeError as exc:
        raise InvalidArgument("SPEC", f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:  # a folder, no permission
        raise InvalidArgument("SPEC", f"{p}: cannot read ({exc.strerror})") from None
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise InvalidArgument("SPEC", f"{p}: not valid TOML ({exc})") from None
    return parse_spec(data, source=str(p), cases=cases), text


def load_plan(path: str | os.PathLike) -> tuple[dict[str, Any], str, Plan]:
    """Read and validate a spec file and make its plan, each case once: ``(spec, text, plan)``."""
    spec, text = load_spec(path, cases=False)
    return spec, text, plan_from_spec(spec)


def _draws(rnd: dict[str, Any]) -> list[dict[str, float]]:
    if not rnd:
        return [{}]
    rng = np.random.default_rng(int(rnd.get("seed", 0)))
    keys = sorted(k for k in rnd if k not in ("n", "seed"))
    values = {k: rng.uniform(rnd[k][0], rnd[k][1], size=int(rnd["n"])) for k in keys}
    return [{k: float(values[k][i]) for k in keys} for i in range(int(rnd["n"]))]


def _field(key: str, value: Any) -> tuple[str, Any]:
    """A spec key/value → the case field it sets (``input_gain_scale`` r → J scale 1/r)."""
    if key == INPUT_GAIN:
        return "motor_inertia_scale", 1.0 / float(value)
    return key, value


def _cases(spec: dict[str, Any]) -> Iterator[Case]:
    """The cases of a validated spec, generated lazily in plan order."""
    base: dict[str, Any] = {}
    names: dict[str, str] = {}
    for k, v in spec.items():
        if k not in (*_TABLES, "name", "scheme"):
            f, x = _field(k, v)
            base[f], names[f] = x, k
    grid, draws = spec.get("grid", {}), _draws(spec.get("random", {}))
    names.update({_field(k, 1.0)[0]: f"grid.{k}" for k in grid})
    names.update({_field(k, 1.0)[0]: f"random.{k}" for k in spec.get("random", {}) if k not in ("n", "seed")})
    schemes = spec["scheme"] if isinstance(spec.get("scheme"), list) else [spec.get("scheme", "csmc")]
    gkeys = list(grid)
    for scheme in schemes:
        for point in itertools.product(*(grid[k] for k in gkeys)):  # one grid point at a time
            for draw in draws:
                kw = dict(base, scheme=scheme)
                kw.update(_field(k, v) for k, v in [*zip(gkeys, point), *draw.items()])
                yield Case.named(kw, names)


def plan_from_spec(spec: dict[str, Any]) -> Plan:
    """The plan of a validated spec: schemes × grid × random draws; each case's errors name the
    spec key that set the field.

    Raises
    ------
    InvalidArgument
        The plan would hold more than :data:`MAX_CASES` cases (counted first), or a case the
        rules between fields refuse (naming the key)."""
    _check_size(spec)
    return Plan.of(_cases(spec), name=str(spec.get("name") or spec.get("study", {}).get("name") or "sweep"))
