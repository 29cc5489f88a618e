"""Closed-loop scenarios: reference, disturbances, true-parameter variation, limits, timing.

A :class:`Scenario` holds :mod:`flexjoint.signals` objects; :meth:`Scenario.sample` evaluates all
of them on a time grid (vectorized) into the arrays the simulator's compiled loop consumes; it is
the only sampler of a scenario's signals (the simulator calls it per chunk, for the initial state
and for the logged samples).
The parameter signals give the *true* plant value at time t and are named as the arguments of
``flexjoint.TruePlant`` (``mass_scale``, ``stiffness``, ``motor_inertia``); ``None`` = nominal.

:func:`paper_scenario` is the paper's Section 4 test (written out in ``docs/MODEL.md``);
:func:`nominal_scenario` has no disturbance and true = nominal; :func:`arm_scenario` is the
paper's test sized to any arm. :data:`SCENARIOS` names the three (the names a
:class:`~flexjoint.experiments.Case` and ``flexjoint simulate --scenario`` take), and
:func:`torque_limit_of` is the one reading of a torque-limit setting ("urdf", a number, one per
joint, 0 = unlimited).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from . import rules
from .errors import InvalidArgument
from .signals import Constant, PaperBump, Piecewise, Scaled, Signal, Sinusoids
from .robot import TruePlant

__all__ = ["Scenario", "ScenarioSamples", "paper_scenario", "nominal_scenario", "sinusoid_reference", "STARTS",
           "SCENARIOS", "paper_variation_problem", "torque_limit_of"]

#: Accepted initial conditions: plant at rest at q = q_r(0), or on the reference (flatness map).
STARTS = ("rest", "reference")
#: The scenarios by name: the paper's Section 4 test (:func:`paper_scenario`), no disturbance and
#: nominal parameters (:func:`nominal_scenario`), the paper's test sized to an arm
#: (:func:`arm_scenario`).
SCENARIOS = ("paper", "nominal", "arm")
#: Relative amplitude of the arm scenario's K, J and mass variation (±10 %).
ARM_VARIATION = 0.1


class ScenarioSamples(NamedTuple):
    """A scenario on a time grid of N samples (joints last).

    Attributes
    ----------
    t : (N,) s
    reference_jets : (5, N, n) or None
        ``q_r, q̇_r, q̈_r, q⃛_r, q_r⁗`` (rad·s⁻ᵏ); None when not asked for.
    d1_jets : (d1_order + 1, N, n), default (3, N, n)
        Link-side disturbance ``d1, ḋ1, d̈1`` (N·m·s⁻ᵏ); jets piecewise (steps not differentiated).
    d2 : (N, n)
        Motor-side disturbance (N·m).
    stiffness : (N, n) or None
        True K(t) (N·m/rad).
    motor_inertia : (N, n) or None
        True J(t) (kg·m²).
    mass_scale : (N, n_bodies) or None
        True per-body mass factor (1 = nominal). The three are None when not asked for.
    """

    t: np.ndarray
    reference_jets: np.ndarray
    d1_jets: np.ndarray
    d2: np.ndarray
    stiffness: np.ndarray
    motor_inertia: np.ndarray
    mass_scale: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """One closed-loop test.

    Parameters
    ----------
    reference : Signal, shape (n,)
        ``q_r(t)`` (rad), with exact jets to 4th order (Assumption 2).
    d1, d2 : Signal, shape (n,), optional
        Link- and motor-side disturbance torques of eq. (1) (N·m); None = zero.
    mass_scale : Signal, shape (n_bodies,), optional
        True per-body mass (and rotational inertia) factor; None = 1.
    stiffness : Signal, shape (n,), optional
        True joint stiffness K(t) (N·m/rad); None = the robot's nominal K.
    motor_inertia : Signal, shape (n,), optional
        True motor inertia J(t) (kg·m²); None = nominal J.
    torque_limit : float or array_like (n,) or None
        Saturation ``|τ_j| ≤ τ_max,j`` (N·m); None = unlimited. Paper: 100.
    duration : float
        Simulated time (s); an integer multiple of ``dt``.
    dt : float
        Sampling period (s); paper 1e-4.
    start : {"rest", "reference"}
        Initial plant state: at rest at ``q = q_r(0)`` (θ from the static flatness map), or on the
        reference (full flatness map of the reference jets at t = 0).
    name : str
    """

    reference: Signal
    d1: Signal | None = None
    d2: Signal | None = None
    mass_scale: Signal | None = None
    stiffness: Signal | None = None
    motor_inertia: Signal | None = None
    torque_limit: Any = 100.0
    duration: float = 50.0
    dt: float = 1e-4
    start: str = "rest"
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.reference, Signal) or len(self.reference.shape) != 1:
            raise ValueError(f"reference must be a Signal of shape (n,), got {self.reference!r}")
        n = self.reference.shape[0]
        for field in ("d1", "d2", "stiffness", "motor_inertia"):
            sig = getattr(self, field)
            if sig is not None and (not isinstance(sig, Signal) or sig.shape != (n,)):
                raise ValueError(f"{field} must be None or a Signal of shape ({n},), got {sig!r}")
        if self.mass_scale is not None and (not isinstance(self.mass_scale, Signal) or len(self.mass_scale.shape) != 1):
            raise ValueError(f"mass_scale must be None or a Signal of shape (n_bodies,), got {self.mass_scale!r}")
        for field in ("duration", "dt"):
            v = np.asarray(getattr(self, field), dtype=float)
            if v.ndim != 0 or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{field} must be a finite scalar > 0 (s), got {getattr(self, field)!r}")
        rules.periods(float(self.duration), float(self.dt))
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {self.start!r}")
        if self.torque_limit is not None:
            lim = np.asarray(self.torque_limit, dtype=float)
            if lim.ndim > 1 or (lim.ndim == 1 and lim.shape != (n,)) or np.any(np.isnan(lim)) or np.any(lim <= 0):
                raise ValueError(f"torque_limit must be None, a scalar or shape ({n},), all > 0 (N·m), got {self.torque_limit!r}")

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.reference.shape[0]

    @property
    def steps(self) -> int:
        """Number of sampling periods, ``duration / dt`` (:func:`flexjoint.rules.periods`)."""
        return rules.periods(float(self.duration), float(self.dt))

    @property
    def torque_limits(self) -> np.ndarray:
        """Per-joint saturation τ_max, float64 (n,), N·m (``inf`` if unlimited)."""
        if self.torque_limit is None:
            return np.full(self.n, np.inf)
        return np.broadcast_to(np.asarray(self.torque_limit, dtype=float), (self.n,)).copy()

    def true_plant(self, robot: Any) -> Any:
        """``flexjoint.TruePlant(robot, mass_scale=…, stiffness=…, motor_inertia=…)`` of this scenario."""
        return TruePlant(robot, mass_scale=self.mass_scale, stiffness=self.stiffness, motor_inertia=self.motor_inertia)

    def time_grid(self) -> np.ndarray:
        """Sample times ``k dt``, k = 0 … steps (s), shape (steps + 1,)."""
        return np.arange(self.steps + 1) * self.dt

    def sample(self, t: ArrayLike, robot: Any, *, reference: bool = True, plant: bool = True,
               d1_order: int = 2) -> ScenarioSamples:
        """All signals on the time grid ``t`` (N,), for ``robot`` (``.n``, ``.K``, ``.J``, ``.links.n_bodies``).

        The one sampler of a scenario: the simulator calls it for each chunk's period grid
        (reference) and RK4 half-step grid (plant signals), for the initial state and for the
        logged samples.

        Parameters
        ----------
        t : array_like (N,)
            Times [s].
        robot
            The nominal robot (nominal K, J where the scenario has no variation).
        reference : bool
            Evaluate the reference jets (else ``reference_jets`` is None).
        plant : bool
            Evaluate the true parameters (else ``stiffness``, ``motor_inertia``, ``mass_scale`` are
            None). The disturbances are always evaluated.
        d1_order : int
            Highest derivative of d1 in ``d1_jets`` (0…2; the loop needs only the value).

        Returns
        -------
        ScenarioSamples
            Shapes: reference_jets (5, N, n), d1_jets (d1_order + 1, N, n), d2 (N, n), stiffness
            (N, n), motor_inertia (N, n), mass_scale (N, n_bodies); all float64.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.ndim != 1:
            raise ValueError(f"t must be 1-D, got shape {t.shape}")
        if d1_order not in (0, 1, 2):
            raise ValueError(f"d1_order must be 0, 1 or 2, got {d1_order!r}")
        n = self.n
        if robot.n != n:
            raise ValueError(f"scenario is for n={n} joints, robot has n={robot.n}")
        nb = int(robot.links.n_bodies)
        if self.mass_scale is not None and self.mass_scale.shape != (nb,):
            raise ValueError(f"mass_scale has shape {self.mass_scale.shape}, robot has {nb} bodies")

        def values(sig: Signal | None, nominal: ArrayLike, width: int) -> np.ndarray:
            if sig is None:
                return np.broadcast_to(np.asarray(nominal, dtype=float), (t.size, width)).copy()
            return sig(t)

        d1 = (self.d1.jets(t, d1_order) if self.d1 is not None
              else np.zeros((d1_order + 1, t.size, n)))
        return ScenarioSamples(
            t=t,
            reference_jets=self.reference.jets(t, 4) if reference else None,
            d1_jets=d1,
            d2=values(self.d2, 0.0, n),
            stiffness=values(self.stiffness, robot.K, n) if plant else None,
            motor_inertia=values(self.motor_inertia, robot.J, n) if plant else None,
            mass_scale=values(self.mass_scale, 1.0, nb) if plant else None,
        )


def sinusoid_reference(n: int, amplitude: ArrayLike = 1.0) -> Sinusoids:
    """The paper's references, generalized to n joints (rad).

    Joint j (0-based) follows ``a_j sin t`` for even j and ``a_j (0.5 sin t + 0.5 sin 1.5t)`` for
    odd j; for n = 2 and ``amplitude = 1`` these are exactly ``q_r1 = sin t``,
    ``q_r2 = 0.5 sin t + 0.5 sin 1.5t`` (Section 4).

    Parameters
    ----------
    n : int
    amplitude : float or array_like (n,)
        Per-joint amplitude ``a_j`` (rad).
    """
    a = np.broadcast_to(np.asarray(amplitude, dtype=float), (n,))
    pattern = np.array([[1.0, 0.0], [0.5, 0.5]])[np.arange(n) % 2]
    return Sinusoids(a[:, None] * pattern, [1.0, 1.5])


def paper_scenario(
    robot: Any,
    *,
    amplitude: ArrayLike = 1.0,
    disturbance_scale: ArrayLike = 1.0,
    variation: str | None = "paper",
    torque_limit: Any = 100.0,
    duration: float = 50.0,
    dt: float = 1e-4,
    start: str = "rest",
) -> Scenario:
    """The paper's Section 4 scenario (``docs/MODEL.md``), for any robot with ``.n, .K, .J, .links.body_masses``.

    - True parameters (``variation="paper"``): ``K + 5 cos(0.5t)`` N·m/rad, ``J + 0.2 sin(0.2t)``
      kg·m², every body mass ``m_b + 0.2 sin(0.5t)`` kg, i.e. ``mass_scale_b = 1 + 0.2 sin(0.5t)/m_b``.
      ``variation="relative"`` keeps the paper's relative sizes for the two-link robot as fractions
      of each nominal value — ``K(1 + 0.05 cos 0.5t)``, ``J(1 + 0.2 sin 0.2t)``,
      ``m_b(1 + 0.08 sin 0.5t)`` — for arms where the absolute values make no sense (a UR5 wrist
      body of 0.19 kg); None: no variation.
    - ``d1 = s·[2; …]`` N·m on 10 ≤ t < 20, ``s·[2d; …]`` on 20 ≤ t < 30; ``d2 = s·[7; …]`` on
      30 ≤ t < 40, ``s·[7d; …]`` on 40 ≤ t < 50; zero elsewhere; ``d = exp(−sin²(10t)) cos²(5t)``,
      ``s`` = ``disturbance_scale`` (scalar or per joint).
    - References :func:`sinusoid_reference` (``amplitude`` scalar or per joint).
    - τ ∈ [−100, 100] N·m, 50 s, dt = 1e-4 s.

    For n = 2 with the defaults this is exactly the paper's test.

    Raises
    ------
    ValueError
        If ``variation="paper"`` would make a true K, J or mass non-positive (use "relative").
    """
    n = int(robot.n)
    K = np.asarray(robot.K, dtype=float)
    J = np.asarray(robot.J, dtype=float)
    masses = np.asarray(robot.links.body_masses, dtype=float)
    nb = masses.size
    if variation == "paper":
        problem = paper_variation_problem(robot)
        if problem is not None:
            raise ValueError(f"{problem}: use variation='relative'")
        stiffness = Sinusoids(np.full((n, 1), 5.0), 0.5, np.pi / 2, offset=K)  # 5 cos(0.5t)
        motor_inertia = Sinusoids(np.full((n, 1), 0.2), 0.2, 0.0, offset=J)
        mass_scale = Sinusoids((0.2 / masses)[:, None], 0.5, 0.0, offset=np.ones(nb))
    elif variation == "relative":
        stiffness = Sinusoids((0.05 * K)[:, None], 0.5, np.pi / 2, offset=K)
        motor_inertia = Sinusoids((0.2 * J)[:, None], 0.2, 0.0, offset=J)
        mass_scale = Sinusoids(np.full((nb, 1), 0.08), 0.5, 0.0, offset=np.ones(nb))
    elif variation is None:
        stiffness = motor_inertia = mass_scale = None
    else:
        raise ValueError(f"variation must be 'paper', 'relative' or None, got {variation!r}")
    s = np.broadcast_to(np.asarray(disturbance_scale, dtype=float), (n,))
    if not np.all(np.isfinite(s)):
        raise ValueError(f"disturbance_scale must be finite, got {disturbance_scale!r}")
    bump = PaperBump()
    d1 = Piecewise([(10.0, 20.0, Constant(2.0 * s)), (20.0, 30.0, Scaled(bump, 2.0 * s))], shape=(n,))
    d2 = Piecewise([(30.0, 40.0, Constant(7.0 * s)), (40.0, 50.0, Scaled(bump, 7.0 * s))], shape=(n,))
    return Scenario(
        reference=sinusoid_reference(n, amplitude),
        d1=d1,
        d2=d2,
        mass_scale=mass_scale,
        stiffness=stiffness,
        motor_inertia=motor_inertia,
        torque_limit=torque_limit,
        duration=duration,
        dt=dt,
        start=start,
        name="paper",
    )


def paper_variation_problem(robot: Any) -> str | None:
    """Why the paper's absolute variation (ΔK = 5 N·m/rad, ΔJ = 0.2 kg·m², Δm = 0.2 kg) cannot be
    applied to ``robot`` (a true K, J or body mass would become non-positive), or None when it can.
    ``variation="auto"`` of a :class:`~flexjoint.experiments.Case` and ``flexjoint simulate`` is
    "paper" when this is None, else "relative"."""
    K = np.asarray(robot.K, dtype=float)
    J = np.asarray(robot.J, dtype=float)
    masses = np.asarray(robot.links.body_masses, dtype=float)
    for label, nominal, delta in (("K", K, 5.0), ("J", J, 0.2), ("body mass", masses, 0.2)):
        if np.any(nominal - delta <= 0):
            return (f"variation='paper' makes a true {label} non-positive (nominal {nominal.tolist()}, "
                    f"variation ±{delta})")
    return None


def nominal_scenario(
    robot: Any,
    *,
    reference: Signal | None = None,
    amplitude: ArrayLike = 1.0,
    torque_limit: Any = 100.0,
    duration: float = 10.0,
    dt: float = 1e-4,
    start: str = "rest",
) -> Scenario:
    """No disturbance, true parameters = nominal; reference default :func:`sinusoid_reference`.

    Parameters
    ----------
    robot : object with ``.n`` (or an int n)
    reference : Signal (n,), optional
        E.g. a :class:`~flexjoint.signals.SmoothPointToPoint` motion.
    """
    n = int(robot) if isinstance(robot, (int, np.integer)) else int(robot.n)
    ref = reference if reference is not None else sinusoid_reference(n, amplitude)
    return Scenario(reference=ref, torque_limit=torque_limit, duration=duration, dt=dt, start=start, name="nominal")


# --------------------------------------------------------------------------------------------
# the arm scenario: the paper's test shapes, sized to any arm
# --------------------------------------------------------------------------------------------

#: Position range [rad or m] assumed for a joint whose model gives no finite limits.
DEFAULT_JOINT_RANGE = (-np.pi, np.pi)
#: Limits of magnitude beyond this are "no limit" (Pinocchio fills absent URDF limits with huge values).
_NO_LIMIT = 1e10


def joint_limits(robot: Any) -> tuple[np.ndarray, np.ndarray]:
    """Position limits ``(lower, upper)`` per joint, each float64 (n,) [rad or m].

    From the URDF through the Pinocchio model (``lowerPositionLimit``/``upperPositionLimit``)
    where the link backend has one and the limits are finite; :data:`DEFAULT_JOINT_RANGE`
    otherwise (closed-form backends, joints without limits).
    """
    n = int(robot.n)
    lo = np.full(n, DEFAULT_JOINT_RANGE[0])
    hi = np.full(n, DEFAULT_JOINT_RANGE[1])
    model = getattr(robot.links, "model", None)
    if model is not None and hasattr(model, "lowerPositionLimit"):
        ml = np.asarray(model.lowerPositionLimit, dtype=float)
        mu = np.asarray(model.upperPositionLimit, dtype=float)
        if ml.shape == (n,) and mu.shape == (n,):
            ok = np.isfinite(ml) & np.isfinite(mu) & (np.abs(ml) < _NO_LIMIT) & (np.abs(mu) < _NO_LIMIT) & (mu > ml)
            lo[ok], hi[ok] = ml[ok], mu[ok]
    return lo, hi


def effort_limits(robot: Any) -> np.ndarray:
    """Effort limits per joint from the URDF (Pinocchio ``effortLimit``), float64 (n,) [N·m or N];
    ``inf`` where the model has none (absent, zero, or a closed-form backend)."""
    n = int(robot.n)
    out = np.full(n, np.inf)
    model = getattr(robot.links, "model", None)
    if model is not None and hasattr(model, "effortLimit"):
        e = np.asarray(model.effortLimit, dtype=float)
        if e.shape == (n,):
            ok = np.isfinite(e) & (e > 0) & (e < _NO_LIMIT)
            out[ok] = e[ok]
    return out


def nominal_configuration(robot: Any) -> np.ndarray:
    """The middle of each joint's range (:func:`joint_limits`), float64 (n,) [rad or m]: the
    configuration the arm scenario moves around, as far from the limits as the limits allow."""
    lo, hi = joint_limits(robot)
    return 0.5 * (lo + hi)


def load_scale(robot: Any, reference: Signal, t: ArrayLike) -> np.ndarray:
    r"""Per-joint load along a reference [N·m or N], float64 (n,): ``max_t |τ_s,j(t)|``, the torque
    the joint's spring carries when the link side follows ``q_r`` exactly,

    .. math:: τ_s = K(θ_r − q_r) = M(q_r)\,\ddot q_r + C(q_r, \dot q_r)\,\dot q_r + G(q_r)

    (eq. 1's link row, nominal parameters), over the times ``t`` [s]. Gravity and the motion's
    inertia both count, so a joint whose axis is vertical still has the load of what it moves,
    and a light wrist has the small load it really carries. The arm scenario sizes its
    disturbances on it (:func:`arm_scenario`). A joint with no load at all (it neither moves nor
    holds anything) gets the smallest positive load of the others, or 1 N·m when no joint has one.
    """
    jets = reference.jets(np.asarray(t, dtype=float), 2)  # (3, T, n)
    load = np.abs(np.array([robot.inverse_dynamics(q, v, a) for q, v, a in zip(jets[0], jets[1], jets[2])]))
    s = load.max(axis=0)
    positive = s[s > 0]
    return np.where(s > 0, s, positive.min() if positive.size else 1.0)


#: The share of its effort limit that gravity may take on any joint along the arm scenario's
#: reference around the range middle before :func:`arm_configuration` moves the reference
#: (the physical two-link, stretched horizontally at its middle, takes 0.78 and stays).
GRAVITY_EFFORT_TRIGGER = 0.8
#: The share a moved reference keeps to: half of every effort limit is left to the motion, the
#: disturbances and the parameter variation.
GRAVITY_EFFORT_SHARE = 0.5


def _arm_swing(n: int, amplitude: np.ndarray, offset: ArrayLike = 0.0) -> Sinusoids:
    """The arm scenario's reference: ``offset + a_j sin t`` on even joints, ``offset + a_j (0.5 sin t
    + 0.5 sin 1.5t)`` on odd ones (the paper's shapes, :func:`sinusoid_reference`)."""
    shape = np.array([[1.0, 0.0], [0.5, 0.5]])[np.arange(n) % 2]
    return Sinusoids(np.asarray(amplitude, dtype=float)[:, None] * shape, [1.0, 1.5], offset=offset)


def arm_configuration(robot: Any, amplitude: ArrayLike) -> np.ndarray:
    r"""The configuration ``q_0`` [rad or m], float64 (n,), the arm scenario moves around.

    The middle of each joint's range (:func:`nominal_configuration`) when gravity along the
    reference ``q_0 + a_j p_j(t)`` takes at most :data:`GRAVITY_EFFORT_TRIGGER` of every joint's
    effort limit (:func:`effort_limits`; joints without one do not count). Otherwise the middle
    asks too much of the motors (a stretched arm whose actuators are sized for a bent one, or an
    underwater arm modelled without its buoyancy), and ``q_0`` moves from the middle toward
    ``q_*``, the configuration of least gravity load inside ``[lower + a, upper − a]`` (the
    reference stays within the limits): it minimizes ``Σ_j (G_j(q)/τ_max,j)²`` (L-BFGS-B from the
    middle and from eight seeded points of that box, the best end kept). Then
    ``q_0 = q_mid + s (q_* − q_mid)`` with the smallest ``s`` in ``[0, 1]`` (bisection, 1 % of the
    segment) whose gravity share is at most :data:`GRAVITY_EFFORT_SHARE`; ``q_*`` itself when
    none is. The gravity share is checked on 32 samples of the reference's 4π s period.

    Parameters
    ----------
    robot : FlexibleJointRobot
    amplitude : array_like (n,)
        The reference amplitude ``a_j`` per joint [rad or m].
    """
    n = int(robot.n)
    lo, hi = joint_limits(robot)
    mid = 0.5 * (lo + hi)
    eff = effort_limits(robot)
    limited = np.isfinite(eff)
    if not limited.any():
        return mid
    a = np.broadcast_to(np.abs(np.asarray(amplitude, dtype=float)), (n,))
    swing = _arm_swing(n, a)(np.linspace(0.0, 4.0 * np.pi, 32))  # (32, n)

    def share(q0: np.ndarray) -> float:
        G = np.abs(np.array([robot.gravity(q0 + dq) for dq in swing]))[:, limited]
        return float((G / eff[limited]).max())

    if share(mid) <= GRAVITY_EFFORT_TRIGGER:
        return mid
    from scipy.optimize import minimize  # lazy: only an arm whose range middle asks too much needs it

    lower, upper = np.minimum(lo + a, mid), np.maximum(hi - a, mid)
    w = np.where(limited, 1.0 / np.where(limited, eff, 1.0), 0.0)

    def cost(q: np.ndarray) -> float:
        return float(np.sum((w * robot.gravity(q)) ** 2))

    # the middle can be a stationary point of the cost (a stretched arm is its maximum), so the
    # search also starts from seeded points of the box and keeps the best end
    starts = [mid] + list(np.random.default_rng(0).uniform(lower, upper, (8, n)))
    ends = [minimize(cost, x0, method="L-BFGS-B", bounds=list(zip(lower, upper))).x for x0 in starts]
    q_star = np.clip(min(ends, key=cost), lower, upper)
    if share(q_star) > GRAVITY_EFFORT_SHARE:
        return q_star
    s_lo, s_hi = 0.0, 1.0
    while s_hi - s_lo > 0.01:
        s = 0.5 * (s_lo + s_hi)
        s_lo, s_hi = (s_lo, s) if share(mid + s * (q_star - mid)) <= GRAVITY_EFFORT_SHARE else (s, s_hi)
    return mid + s_hi * (q_star - mid)


def arm_scenario(
    robot: Any,
    *,
    range_fraction: float = 0.1,
    max_amplitude: float = 0.5,
    d1_fraction: float = 0.025,
    d2_fraction: float = 0.09,
    variation: float = ARM_VARIATION,
    torque_limit: Any = "urdf",
    duration: float = 10.0,
    dt: float = 1e-4,
    start: str = "rest",
    amplitude: ArrayLike | None = None,
) -> Scenario:
    """The paper's Section 4 test sized to any arm (n joints, from its URDF).

    - **Reference**: ``q_r = q_0 + a_j p_j(t)`` with ``q_0`` the middle of each joint's range
      (:func:`nominal_configuration`), or, where gravity there takes more than
      :data:`GRAVITY_EFFORT_TRIGGER` of an effort limit, the nearest configuration toward the
      least-gravity one that leaves half of every limit (:func:`arm_configuration`); ``p_j`` the
      paper's shapes (``sin t`` on even joints, ``0.5 sin t + 0.5 sin 1.5t`` on odd ones, :func:`sinusoid_reference`) and
      ``a_j = min(range_fraction · (upper_j − lower_j), max_amplitude)``, or ``amplitude`` when
      given; exact jets to any order (:class:`~flexjoint.signals.Sinusoids`).
    - **Torque limits**: the URDF's effort limits where present (``inf`` elsewhere,
      :func:`effort_limits`), unless ``torque_limit`` is given (:func:`torque_limit_of`).
    - **Disturbances**: the paper's patterns (constant then ``d(t) = exp(−sin²10t) cos²5t``, first
      on the link side, then on the motor side) on the paper's windows scaled to ``duration``
      (d1 on [0.2T, 0.4T) and [0.4T, 0.6T), d2 on [0.6T, 0.8T) and [0.8T, T)), with amplitudes
      ``d1_fraction`` and ``d2_fraction`` of the joint's load along the reference (the torque
      its spring carries, gravity and inertia, :func:`load_scale`); the defaults are the paper's
      ratios on its physical two-link (2 and 7 N·m against ≈ 78 N·m of gravity on joint 1). A
      light wrist gets the small disturbance of what it carries: sized instead on a share of the
      arm's largest gravity torque (as this scenario did before), a link-side step of a few
      tenths of a N·m on a wrist of ≈ 10⁻³ kg·m² is an acceleration step the observer's
      bandwidth turns into a torque peak far past the wrist's effort limit
      (≈ J ω_o² d1 / K), and ur10, xarm7 and so101 lost tracking from it.
    - **Parameter variation**: the paper's time shapes as relative changes of ±``variation``:
      ``K (1 + v cos 0.5t)``, ``J (1 + v sin 0.2t)``, every body mass ``× (1 + v sin 0.5t)``.

    Parameters
    ----------
    robot : FlexibleJointRobot
    range_fraction : float
        Reference amplitude as a fraction of each joint's range (> 0).
    max_amplitude : float
        Cap on the amplitude [rad or m] (> 0).
    d1_fraction, d2_fraction : float
        Disturbance amplitudes as fractions of each joint's load (:func:`load_scale`, ≥ 0).
    variation : float
        Relative amplitude of the K, J and mass variation, in [0, 1).
    torque_limit : "urdf", None, float or array_like (n,)
        Saturation [N·m]; "urdf" (default) reads the effort limits; 0 (or a 0 entry) is
        unlimited (on that joint), as :func:`torque_limit_of` reads it.
    duration, dt : float
        Simulated time and sampling period [s].
    start : {"rest", "reference"}
    amplitude : float or array_like (n,), optional
        Reference amplitude ``a_j`` per joint [rad or m], finite; replaces ``range_fraction`` and
        ``max_amplitude`` (None: from the joint ranges).
    """
    for name, value, low_ok in (("range_fraction", range_fraction, False), ("max_amplitude", max_amplitude, False),
                                ("d1_fraction", d1_fraction, True), ("d2_fraction", d2_fraction, True)):
        v = float(value)
        if not np.isfinite(v) or v < 0 or (v == 0 and not low_ok):
            raise InvalidArgument(name, f"must be finite and {'≥' if low_ok else '>'} 0, got {value!r}")
    if not (0.0 <= float(variation) < 1.0):
        raise InvalidArgument("variation", f"must be in [0, 1) (a relative amplitude), got {variation!r}")
    n = int(robot.n)
    lo, hi = joint_limits(robot)
    if amplitude is None:
        a = np.minimum(range_fraction * (hi - lo), max_amplitude)
    else:
        a = np.asarray(amplitude, dtype=float)
        if a.ndim > 1 or (a.ndim == 1 and a.shape != (n,)) or not np.all(np.isfinite(a)):
            raise InvalidArgument("amplitude", f"must be a finite number or {n} of them (one per joint), "
                                               f"got {amplitude!r}")
        a = np.broadcast_to(a, (n,))
    reference = _arm_swing(n, a, offset=arm_configuration(robot, a))
    t_probe = np.linspace(0.0, 4.0 * np.pi, 64)  # both components repeat within 4π s
    g = load_scale(robot, reference, t_probe)
    T = float(duration)
    bump = PaperBump()
    d1 = Piecewise([(0.2 * T, 0.4 * T, Constant(d1_fraction * g)), (0.4 * T, 0.6 * T, Scaled(bump, d1_fraction * g))], shape=(n,))
    d2 = Piecewise([(0.6 * T, 0.8 * T, Constant(d2_fraction * g)), (0.8 * T, 1.0 * T, Scaled(bump, d2_fraction * g))], shape=(n,))
    v = float(variation)
    if v > 0:
        K = np.asarray(robot.K, dtype=float)
        J = np.asarray(robot.J, dtype=float)
        nb = int(robot.links.n_bodies)
        stiffness = Sinusoids((v * K)[:, None], 0.5, np.pi / 2, offset=K)  # K (1 + v cos 0.5t)
        motor_inertia = Sinusoids((v * J)[:, None], 0.2, 0.0, offset=J)
        mass_scale = Sinusoids(np.full((nb, 1), v), 0.5, 0.0, offset=np.ones(nb))
    else:
        stiffness = motor_inertia = mass_scale = None
    return Scenario(reference=reference, d1=d1, d2=d2, mass_scale=mass_scale, stiffness=stiffness,
                    motor_inertia=motor_inertia, torque_limit=torque_limit_of(robot, torque_limit),
                    duration=duration, dt=dt, start=start, name="arm")


def torque_limit_of(robot: Any, limit: Any) -> float | np.ndarray | list | None:
    """The saturation ``|τ_j| ≤ τ_max,j`` a torque-limit setting asks for, as a
    :class:`Scenario` takes it: the one reading of that setting (``flexjoint simulate
    --torque-limit``, a :class:`~flexjoint.experiments.Case`, :func:`arm_scenario`).

    Parameters
    ----------
    robot : FlexibleJointRobot
        For "urdf" (:func:`effort_limits`).
    limit : "urdf", None, float or sequence of float (n,)
        "urdf": the URDF's effort limits (``inf`` on joints without one; None when no joint has
        one); None: unlimited; a number [N·m] (0: unlimited); one number per joint, a 0 entry
        unlimited on that joint (``inf``), all 0: unlimited.

    Returns
    -------
    None, float or (n,) float
        None = unlimited; a sequence is returned as a list of floats.
    """
    if isinstance(limit, str):
        if limit != "urdf":
            raise InvalidArgument("torque_limit", f"must be 'urdf', None, a number or one per joint, got {limit!r}")
        eff = effort_limits(robot)
        return None if np.all(np.isinf(eff)) else eff
    if limit is None:
        return None
    values = np.atleast_1d(np.asarray(limit, dtype=float))
    if np.all(values == 0):
        return None
    if np.ndim(limit) == 0:
        return float(values[0])
    return np.where(values == 0, np.inf, values).tolist()


__all__ += ["arm_scenario", "joint_limits", "effort_limits", "nominal_configuration",
            "DEFAULT_JOINT_RANGE", "ARM_VARIATION", "load_scale", "arm_configuration", "GRAVITY_EFFORT_TRIGGER",
            "GRAVITY_EFFORT_SHARE"]
