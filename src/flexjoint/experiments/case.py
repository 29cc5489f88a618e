"""One run as plain data: :class:`Case` (frozen, hashable, JSON-serialisable) and :class:`Plan`.

A case names everything that decides a closed-loop run: the robot (``flexjoint.load`` source,
spring–motor data, locked joints, gravity), the scheme and its gains, the scenario and its
parameters, constant parameter errors (true = nominal × scale), start, duration, dt, logging and
seed. Its :attr:`Case.case_id` is a hash of its canonical JSON, so the same run has the same id
in every process, on every machine and in every result file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator, Sequence

from .. import paper
from ..errors import InvalidArgument, InvalidArgumentType

__all__ = ["Case", "Plan", "SCENARIOS", "VARIATIONS", "DISCRETIZATIONS", "STARTS", "CASE_FIELDS"]

#: Scenario names: the paper's Section 4 test, no disturbance and nominal parameters, the arm
#: scenario of the design module (``flexjoint.scenarios.arm_scenario``).
SCENARIOS = ("paper", "nominal", "arm")
#: Parameter variation of the paper scenario: the paper's absolute ΔK, ΔJ, Δm ("paper"), the
#: same without ΔJ ("paper-no-dJ"), the relative variant for arms ("relative"), none.
VARIATIONS = ("paper", "paper-no-dJ", "relative", "none")
DISCRETIZATIONS = ("matched", "zoh", "euler")
STARTS = ("rest", "reference")


def _floats(name: str, value: Any) -> tuple[float, ...] | None:
    if value is None:
        return None
    seq = value if isinstance(value, (list, tuple)) else (value,)
    try:
        out = tuple(float(v) for v in seq)
    except (TypeError, ValueError):
        raise InvalidArgumentType(name, f"expected a number or a list of numbers, got {value!r}") from None
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise InvalidArgument(name, f"expected finite values > 0, got {value!r}")
    return out


@dataclass(frozen=True)
class Case:
    """One closed-loop run.

    Attributes
    ----------
    robot : str
        ``flexjoint.load`` source: "two-link" (the physical Table 1 arm), "paper-printed", an
        example-robot-data name or a URDF path.
    stiffness, motor_inertia, motor_damping : tuple of float, optional
        K [N·m/rad], J [kg·m²], B [N·m·s/rad] (one value broadcasts); None: the source's.
    lock : tuple of str
        Joints fixed at their neutral position.
    gravity : float, optional
        Gravity magnitude [m/s²] along −z (Pinocchio robots); None: the source's.
    scheme : {"csmc", "adrc", "smc", "blsmc"}
    order : int
        GPIO order m (default the scheme's: 5, or 1 for ADRC).
    omega_o, omega_c : float
        Observer and tracking bandwidths [rad/s].
    lam : float
        CSMC gain λ (eq. 13). ``anti_windup`` ("none" or "clamp") is CSMC's too.
    eta, phi : float
        SMC/BLSMC switching gain and BLSMC boundary layer.
    discretization : {"matched", "zoh", "euler"}
        GPIO discretization.
    scenario : {"paper", "nominal", "arm"}
    variation : {"paper", "paper-no-dJ", "relative", "none"}
        The paper scenario's parameter variation (ignored by the others).
    torque_limit : float, optional
        |τ| limit [N·m]; None: unlimited.
    amplitude : float
        Reference amplitude [rad].
    disturbance_scale : float
        Factor on the paper's d1, d2 (0: no external disturbance).
    stiffness_scale, motor_inertia_scale, mass_scale : float
        Constant parameter errors: true K, J, body masses = nominal × scale (the paper's
        variation, if any, acts on top).
    start : {"rest", "reference"}
    duration, dt : float
        Simulated time and sampling period [s].
    log_every : int
        Log every k-th control period (the metrics integrate the logged samples).
    noise_std : float
        Measurement noise standard deviation [rad]; ``seed`` seeds it.
    windows : tuple of (t0, t1), optional
        Metric windows [s]; None: Table 2's for the paper scenario, else the whole run.
    """

    robot: str = "two-link"
    stiffness: tuple[float, ...] | None = None
    motor_inertia: tuple[float, ...] | None = None
    motor_damping: tuple[float, ...] | None = None
    lock: tuple[str, ...] = ()
    gravity: float | None = None
    scheme: str = "csmc"
    order: int | None = None
    omega_o: float = paper.GAINS["omega_o"]
    omega_c: float = paper.GAINS["omega_c"]
    lam: float = paper.GAINS["lam"]
    anti_windup: str = "none"
    eta: float = paper.GAINS["eta"]
    phi: float = paper.GAINS["phi"]
    discretization: str = "matched"
    scenario: str = "paper"
    variation: str = "paper"
    torque_limit: float | None = paper.SECTION4["torque_limit"]
    amplitude: float = 1.0
    disturbance_scale: float = 1.0
    stiffness_scale: float = 1.0
    motor_inertia_scale: float = 1.0
    mass_scale: float = 1.0
    start: str = "rest"
    duration: float = paper.SECTION4["duration"]
    dt: float = paper.SECTION4["dt"]
    log_every: int = 10
    noise_std: float = 0.0
    seed: int = 0
    windows: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen: normalise once)
        if not isinstance(self.robot, str) or not self.robot:
            raise InvalidArgumentType("robot", f"expected a robot name or URDF path, got {self.robot!r}")
        for k in ("stiffness", "motor_inertia", "motor_damping"):
            set_(k, _floats(k, getattr(self, k)))
        set_("lock", tuple(str(j) for j in self.lock))
        scheme = paper.scheme(self.scheme)
        set_("scheme", scheme.name)
        set_("order", int(scheme.order if self.order is None else self.order))
        if not 1 <= self.order <= 8:
            raise InvalidArgument("order", f"GPIO order must be an integer in 1…8, got {self.order}")
        for k, allowed in (("anti_windup", ("none", "clamp")), ("discretization", DISCRETIZATIONS),
                           ("scenario", SCENARIOS), ("variation", VARIATIONS), ("start", STARTS)):
            v = getattr(self, k)
            v = "none" if v is None else v
            if v not in allowed:
                raise InvalidArgument(k, f"must be one of {', '.join(allowed)}, got {v!r}")
            set_(k, v)
        for k in ("omega_o", "omega_c", "lam", "eta", "phi", "duration", "dt", "amplitude",
                  "stiffness_scale", "motor_inertia_scale", "mass_scale"):
            v = self._number(k)
            if not v > 0:
                raise InvalidArgument(k, f"must be > 0, got {v!r}")
        self._number("disturbance_scale")
        if self._number("noise_std") < 0:
            raise InvalidArgument("noise_std", f"must be ≥ 0 rad, got {self.noise_std!r}")
        if self.gravity is not None:
            self._number("gravity")
        if self.torque_limit is not None:
            if self._number("torque_limit") <= 0:
                raise InvalidArgument("torque_limit", f"must be > 0 N·m or None (unlimited), got {self.torque_limit!r}")
        for k in ("log_every", "seed"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or (k == "log_every" and v < 1):
                raise InvalidArgument(k, f"must be an integer{' ≥ 1' if k == 'log_every' else ''}, got {v!r}")
        steps = round(self.duration / self.dt)
        if steps < 1 or abs(steps * self.dt - self.duration) > 1e-9 * self.duration:
            raise InvalidArgument("duration", f"must be a positive integer multiple of dt = {self.dt} s, "
                                              f"got {self.duration} s")
        if self.windows is not None:
            w = tuple((float(a), float(b)) for a, b in self.windows)
            if not w or any(not (0 <= a < b) for a, b in w):
                raise InvalidArgument("windows", f"expected [t0, t1) pairs with 0 ≤ t0 < t1, got {self.windows!r}")
            set_("windows", w)

    def _number(self, k: str) -> float:
        v = getattr(self, k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InvalidArgumentType(k, f"expected a finite number, got {v!r}")
        object.__setattr__(self, k, float(v))
        return float(v)

    # ------------------------------------------------------------------ identity
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples become lists)."""
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = [list(x) if isinstance(x, tuple) else x for x in v]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Case":
        """Inverse of :meth:`to_dict` (unknown keys raise :class:`InvalidArgument`)."""
        unknown = set(d) - set(CASE_FIELDS)
        if unknown:
            raise InvalidArgument("case", f"unknown field(s) {sorted(unknown)}; valid: {', '.join(CASE_FIELDS)}")
        kw = dict(d)
        for k in ("stiffness", "motor_inertia", "motor_damping", "lock"):
            if kw.get(k) is not None:
                kw[k] = tuple(kw[k])
        if kw.get("windows") is not None:
            kw["windows"] = tuple(tuple(w) for w in kw["windows"])
        return cls(**kw)

    def to_json(self) -> str:
        """Canonical JSON: sorted keys, no spaces, floats as Python's shortest repr."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)

    @property
    def case_id(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`to_json` (stable across processes and runs)."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> "Case":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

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
        return (self.robot, self.stiffness, self.motor_inertia, self.motor_damping, self.lock, self.gravity)


#: Field names of :class:`Case`, in order (also the case columns of a results table).
CASE_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Case))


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
