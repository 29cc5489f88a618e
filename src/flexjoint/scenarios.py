"""Closed-loop scenarios: reference, disturbances, true-parameter variation, limits, timing.

A :class:`Scenario` holds :mod:`flexjoint.signals` objects; :meth:`Scenario.sample` evaluates all
of them on a time grid (vectorized) into the arrays the simulator's compiled loop consumes; it is
the only sampler of a scenario's signals (the simulator calls it per chunk, for the initial state
and for the logged samples).
The parameter signals give the *true* plant value at time t and are named as the arguments of
``flexjoint.TruePlant`` (``mass_scale``, ``stiffness``, ``motor_inertia``); ``None`` = nominal.

:func:`paper_scenario` is the paper's Section 4 test (``shared/DESIGN.md`` §3);
:func:`nominal_scenario` has no disturbance and true = nominal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .signals import Constant, PaperBump, Piecewise, Scaled, Signal, Sinusoids

__all__ = ["Scenario", "ScenarioSamples", "paper_scenario", "nominal_scenario", "sinusoid_reference", "STARTS"]

#: Accepted initial conditions: plant at rest at q = q_r(0), or on the reference (flatness map).
STARTS = ("rest", "reference")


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
        steps = round(self.duration / self.dt)
        if abs(steps * self.dt - self.duration) > 1e-9 * self.duration:
            raise ValueError(f"duration ({self.duration} s) must be an integer multiple of dt ({self.dt} s)")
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
        """Number of sampling periods, ``duration / dt``."""
        return round(self.duration / self.dt)

    @property
    def torque_limits(self) -> np.ndarray:
        """Per-joint saturation τ_max, float64 (n,), N·m (``inf`` if unlimited)."""
        if self.torque_limit is None:
            return np.full(self.n, np.inf)
        return np.broadcast_to(np.asarray(self.torque_limit, dtype=float), (self.n,)).copy()

    def true_plant(self, robot: Any) -> Any:
        """``flexjoint.TruePlant(robot, mass_scale=…, stiffness=…, motor_inertia=…)`` of this scenario."""
        from .robot import TruePlant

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
    """The paper's Section 4 scenario (DESIGN.md §3), for any robot with ``.n, .K, .J, .links.body_masses``.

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
        for label, nominal, delta in (("K", K, 5.0), ("J", J, 0.2), ("body mass", masses, 0.2)):
            if np.any(nominal - delta <= 0):
                raise ValueError(
                    f"variation='paper' makes a true {label} non-positive (nominal {nominal.tolist()}, "
                    f"variation ±{delta}): use variation='relative'"
                )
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
