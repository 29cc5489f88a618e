r"""Output-feedback tracking laws on GPIO estimates: CSMC (eqs. 12–13), ADRC (eq. 22), SMC, BLSMC.

All built-ins share the form of eq. (13)

.. math::

    τ = α_0^{-1}(τ_{eq} + τ_v), \qquad
    τ_{eq} = Λ_r^{(4)} + \sum_{i=1}^{3} H_i (Λ_r^{(i)} − \hat Λ_i) + H_0 (Λ_r − Λ_0) − \hat ξ_0 ,

where ``Λ_0 = q`` is the *measured* link position (not ``Λ̂_0``), ``Λ̂_i``, ``ξ̂_0`` come from the
GPIO (:mod:`flexjoint.observers`) and ``α_0 = M_0(q)⁻¹ K_0 J_0⁻¹`` (n×n). They differ in ``τ_v``:

=========  ==========================================================================  ========
law        ``τ_v``                                                                     code
=========  ==========================================================================  ========
ADRC       0 (eq. 22; with the ESO, m = 1)                                              0
CSMC       ``τ̇_v = λ sign(S)``, ``S`` of eq. (12) with the applied torque               1
SMC        ``η sign(σ)``                                                                2
BLSMC      ``η sat(σ/φ)``                                                               3
=========  ==========================================================================  ========

with ``σ = Ê_3 + c_2 Ê_2 + c_1 Ê_1 + c_0 E_0`` (``Ê_i = Λ_r^(i) − Λ̂_i``, ``E_0 = Λ_r − q``) and
``c`` from ``(s + ω_c)^3``. Ignoring estimation errors, ``(D + ω_c) σ = H(D) E_0 = −τ_v`` when
``H = (s + ω_c)^4``, so ``σ̇ = −ω_c σ − τ_v``: the switching term forces ``σ = 0``, on which the
error dynamics are ``(s + ω_c)^3`` — the same linear part as CSMC.

CSMC within one sample (the order the compiled loop must follow)
    1. ``τ = α_0⁻¹(τ_eq + τ_v)`` with the current ``τ_v`` (:func:`law_command`);
    2. the simulator saturates it, ``τ_a = clip(τ, −τ_max, τ_max)``;
    3. ``S = Λ_r⁗ − (α_0 τ_a + ξ̂_0) + Σ H_i Ê_i + H_0 E_0 = τ_eq − α_0 τ_a`` (eq. 12, applied
       torque), then ``τ_v ← τ_v + dt λ sign(S)`` (:func:`law_update`).

    Unsaturated, ``α_0 τ_a = τ_eq + τ_v`` and ``S = −τ_v`` (eq. 14, up to rounding): ``τ_v`` is
    driven to zero and then chatters by ±λ dt around it (±0.25 rad/s⁴ with the paper's λ = 2500,
    dt = 1e-4). Saturated, ``S ≠ −τ_v`` and ``τ_v`` winds up. ``anti_windup="clamp"`` is
    conditional integration: joint j's ``τ_v`` is frozen while ``τ_a,j ≠ τ_j`` and ``sign(S_j)``
    has the sign of the excess ``τ_j − τ_a,j`` (it would push further into saturation; this uses
    ``diag(α_0⁻¹) = diag(J_0 K_0⁻¹ M_0) > 0``). The faithful law (``None``) is the default.

Model compensation (``compensation="model"``, CSMC and ADRC; beyond the paper)
    ξ = q⁗ − α_0 τ holds −α_0 Γ even with an exact model and no disturbance (Γ of
    ``τ = J K⁻¹ M(q) q⁗ + Γ``, the flatness map of :mod:`flexjoint.flatness`): gravity, Coriolis,
    damping and the elastic terms of order ω_e² q̈, which move as fast as the elastic modes. With
    compensation the law removes the nominal model's share: ``Γ̂ = Γ(y, Λ̂_1, Λ̂_2, Λ̂_3)`` from the
    exact flatness map with the nominal parameters (no disturbance), the command is
    ``τ = α_0⁻¹(τ_eq + τ_v) + Γ̂`` and the observer input is ``u = α_0 (τ_a − Γ̂)``, so the GPIO
    estimates only ``ξ + α_0 Γ̂`` (the model mismatch and the disturbances; ≈ 0 with an exact model)
    and ``S = τ_eq − u``. The simulator computes Γ̂ each period (:mod:`flexjoint.simulate`); the
    Python methods take it as ``gamma_hat``.

Disturbance lead (``disturbance_lead``, GPIO order m ≥ 2; beyond the paper)
    The command is computed from the samples at ``t_k`` and held over ``[t_k, t_k + dt)``, while
    ξ moves during the period: the cancellation ``−ξ̂_0(t_k)`` is late by half a period on
    average, an error ≈ (dt/2) ξ̇ that the loop cannot remove (it does not depend on the
    observer's bandwidth). It is small where ξ is small (the paper's arm: Table 2 uses ξ̂_0) and
    dominates where ξ is large and fast: on the chain family ``planar-chain-8`` (dt = 1e-4 s)
    the nominal error is 8.1e-3 rad with ξ̂_0, 1.9e-5 rad with ``ξ̂_0 + (dt/2) ξ̂_1`` (the GPIO's
    ξ̇ estimate), 8.0e-3 rad with a whole period's lead. ``disturbance_lead = a`` (in control
    periods) uses ``ξ̂_0 + a·dt·ξ̂_1`` in ``τ_eq`` (and so in ``S``); ``a = 0.5`` cancels the
    hold's mean lag to first order. The designs of :mod:`flexjoint.design` use 0.5.

The observer's start (``observer_start``; beyond the paper)
    The GPIO starts at ``Λ̂_0 = y_0`` with every other estimate zero (``"zero"``, the paper's).
    Where ξ is large at rest that is a large initial estimation error: ξ = q⁗ − α_0 τ holds
    −α_0 G (the springs carry the weight), and until the observer has found it the law commands
    the wrong torque; on ``spatial-chain-32`` the first 20 ms of saturated commands lose tracking.
    ``"gravity"`` starts ``ξ̂_0`` at the nominal model's value at rest at the first measurement,
    ``−α_0(y_0) G_0(y_0) = −M_0⁻¹ (K_0/J_0 ∘ G_0)`` (with ``compensation="model"`` Γ̂ already
    holds gravity and ξ̂_0 starts at zero). :meth:`Controller.initial_observer_state` builds the
    state; the designs of :mod:`flexjoint.design` use ``"gravity"``.

Numeric description for the compiled loop
    ``law_code`` (int, table above; ``LAW_PYTHON = −1`` for a user law), ``params`` float64
    ``(N_PARAMS, n)`` with rows ``P_H0…P_H3`` = H_0…H_3, ``P_C0…P_C2`` = c_0…c_2, ``P_LAMBDA``,
    ``P_ANTI_WINDUP`` (0 none, 1 clamp), ``P_ETA``, ``P_PHI``, ``P_COMPENSATION`` (0 none, 1
    model), ``P_XI_LEAD`` (the disturbance lead: in control periods in :attr:`Controller.params`,
    in seconds in what the kernels read, :func:`params_at`) (unused rows are 0), controller state
    float64 ``(N_STATE, n)`` (row ``S_TAU_V`` = τ_v), and the observer from
    :meth:`Controller.make_observer`.

    One implementation serves the Python API and the compiled loop: :func:`law_virtual_input`
    (``v = τ_eq + τ_v``, rad/s⁴, into a buffer) and :func:`law_state_update` (the post-saturation
    update from the observer input ``u``) allocate nothing; the loop maps ``v`` to a torque with
    the nominal mass matrix (``α_0⁻¹ v = diag(J_0/K_0) M_0 v``, no solve). :func:`law_command` and
    :func:`law_update` are the same functions in the matrix form the Python methods use (given
    ``α_0``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike

from .gains import ControllerGains, ObserverGains, binomial, hurwitz_check
from .errors import InvalidArgument
from .observers import GPIO

__all__ = [
    "Controller",
    "ADRC",
    "CSMC",
    "SMC",
    "BLSMC",
    "chattering_index",
    "law_command",
    "law_update",
    "law_virtual_input",
    "law_state_update",
    "params_at",
    "check_disturbance_lead",
    "check_observer_start",
    "COMPENSATIONS",
    "OBSERVER_STARTS",
    "LAW_PYTHON",
    "LAW_ADRC",
    "LAW_CSMC",
    "LAW_SMC",
    "LAW_BLSMC",
    "N_PARAMS",
    "N_STATE",
]

LAW_PYTHON, LAW_ADRC, LAW_CSMC, LAW_SMC, LAW_BLSMC = -1, 0, 1, 2, 3
P_H0, P_H1, P_H2, P_H3, P_C0, P_C1, P_C2, P_LAMBDA, P_ANTI_WINDUP, P_ETA, P_PHI, P_COMPENSATION, P_XI_LEAD = range(13)
N_PARAMS = 13
S_TAU_V = 0
N_STATE = 1
_ANTI_WINDUP = {None: 0.0, "clamp": 1.0}
#: Accepted ``compensation`` values of CSMC and ADRC (None: the paper's law).
COMPENSATIONS = (None, "model")
#: Accepted ``observer_start`` values ("zero": the paper's).
OBSERVER_STARTS = ("zero", "gravity")


# --------------------------------------------------------------------------------------------
# numba kernels (one implementation for the Python API and the compiled loop)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _tau_eq_j(params, j, y, ref_jets, z):
    """τ_eq of eq. (13) for joint j (rad/s⁴), with ``ξ̂`` taken ``params[P_XI_LEAD, j]`` seconds
    ahead, ``ξ̂_0 + lead ξ̂_1`` (the GPIO's ξ̇ estimate; zero lead: the paper's ``ξ̂_0``)."""
    xi = z[j, 4]
    lead = params[P_XI_LEAD, j]
    if lead != 0.0:
        xi += lead * z[j, 5]
    return (
        ref_jets[4, j]
        + params[P_H3, j] * (ref_jets[3, j] - z[j, 3])
        + params[P_H2, j] * (ref_jets[2, j] - z[j, 2])
        + params[P_H1, j] * (ref_jets[1, j] - z[j, 1])
        + params[P_H0, j] * (ref_jets[0, j] - y[j])
        - xi
    )


@numba.njit(cache=True)
def _tau_eq(params, y, ref_jets, z, out):
    """τ_eq of eq. (13) per joint into ``out`` (n,), rad/s⁴."""
    for j in range(y.shape[0]):
        out[j] = _tau_eq_j(params, j, y, ref_jets, z)


@numba.njit(cache=True, inline="always")
def _sigma(params, j, y, ref_jets, z):
    """σ_j = Ê_3 + c_2 Ê_2 + c_1 Ê_1 + c_0 E_0 (rad/s³)."""
    return (
        (ref_jets[3, j] - z[j, 3])
        + params[P_C2, j] * (ref_jets[2, j] - z[j, 2])
        + params[P_C1, j] * (ref_jets[1, j] - z[j, 1])
        + params[P_C0, j] * (ref_jets[0, j] - y[j])
    )


@numba.njit(cache=True)
def law_virtual_input(code, params, y, ref_jets, z, state, out):
    """Virtual input ``v = τ_eq + τ_v`` of eq. (13) (rad/s⁴) into ``out`` (n,); allocates nothing.

    The torque command is ``τ = α_0⁻¹ v`` (plus ``Γ̂`` with model compensation).

    Parameters
    ----------
    code : int
        ``LAW_ADRC``, ``LAW_CSMC``, ``LAW_SMC`` or ``LAW_BLSMC``.
    params : float64 (N_PARAMS, n)
    y : float64 (n,)
        Measured link positions q (rad).
    ref_jets : float64 (5, n)
        ``Λ_r, Λ̇_r, …, Λ_r⁗`` at this sample.
    z : float64 (n, m+4)
        GPIO state, row j = joint j's ``(Λ̂_0…Λ̂_3, ξ̂_0, …)``.
    state : float64 (N_STATE, n)
        Controller state (row ``S_TAU_V`` = τ_v for CSMC).
    out : float64 (n,)
    """
    n = y.shape[0]
    for j in range(n):
        v = _tau_eq_j(params, j, y, ref_jets, z)
        if code == LAW_CSMC:
            v += state[S_TAU_V, j]
        elif code == LAW_SMC:
            v += params[P_ETA, j] * np.sign(_sigma(params, j, y, ref_jets, z))
        elif code == LAW_BLSMC:
            r = _sigma(params, j, y, ref_jets, z) / params[P_PHI, j]
            v += params[P_ETA, j] * min(1.0, max(-1.0, r))
        out[j] = v


def law_command(code, params, y, ref_jets, z, alpha0, state):
    """Torque command ``τ = α_0⁻¹(τ_eq + τ_v)`` (N·m, before saturation), matrix form.

    The compiled :func:`law_virtual_input` followed by LAPACK's solve (NumPy's ``gesv``) with
    ``alpha0`` (n, n), ``α_0(q) = M_0(q)⁻¹ K_0 J_0⁻¹`` (1/(kg·m²)); the other arguments as
    there (float64, C-ordered). Model compensation adds Γ̂ outside
    (:meth:`Controller.compute`). Returns float64 (n,). Called from Python only (the compiled
    loop never forms α_0): a compiled version would compile numba's own LAPACK binding, ≈ 5 s
    of first run, for a call Python makes anyway.
    """
    v = np.empty(y.shape[0])
    law_virtual_input(code, params, y, ref_jets, z, state, v)
    return np.linalg.solve(alpha0, v)


@numba.njit(cache=True)
def law_state_update(code, params, dt, y, ref_jets, z, u, tau_command, tau_applied, state):
    """Post-saturation update of the controller state, in place; allocates nothing (numba).

    Only CSMC has state: ``S = τ_eq − u`` (eq. 12 with the applied torque; ``u = α_0 τ_applied``,
    or ``α_0(τ_applied − Γ̂)`` with model compensation: the observer's input) and
    ``τ_v ← τ_v + dt λ sign(S)``, frozen per joint by ``anti_windup = clamp`` while saturated and
    pushing further (see the module docstring). Other laws: no-op. Arguments as in
    :func:`law_virtual_input`, plus ``dt`` (s), ``u`` (n,) rad/s⁴, ``tau_command`` and
    ``tau_applied`` (n,) N·m.
    """
    # one exit, no early return: numba then prunes the reference counting of the arguments
    n = y.shape[0] if code == LAW_CSMC else 0
    for j in range(n):
        sg = np.sign(_tau_eq_j(params, j, y, ref_jets, z) - u[j])
        frozen = False
        if params[P_ANTI_WINDUP, j] != 0.0:
            excess = tau_command[j] - tau_applied[j]
            frozen = excess != 0.0 and sg * excess > 0.0
        if not frozen:
            state[S_TAU_V, j] += dt * params[P_LAMBDA, j] * sg


@numba.njit(cache=True)
def law_update(code, params, dt, y, ref_jets, z, alpha0, tau_command, tau_applied, state):
    """:func:`law_state_update` in matrix form: ``u = alpha0 @ tau_applied`` (no compensation)."""
    law_state_update(code, params, dt, y, ref_jets, z, alpha0 @ tau_applied, tau_command,
                     tau_applied, state)


# --------------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------------


def check_disturbance_lead(lead: Any, m: int) -> float:
    """``lead`` (control periods) as a float, checked: finite, ≥ 0, and 0 unless the GPIO's order
    ``m ≥ 2`` (the ξ̇ estimate it needs); else :class:`InvalidArgument` naming
    ``disturbance_lead``."""
    try:
        a = float(lead)
    except (TypeError, ValueError):
        raise InvalidArgument("disturbance_lead", f"must be a number of control periods ≥ 0 "
                              f"(0.5: half a period), got {lead!r}") from None
    if not math.isfinite(a) or a < 0:
        raise InvalidArgument("disturbance_lead", f"must be a finite number of control periods "
                              f"≥ 0 (0.5: half a period), got {lead!r}")
    if a != 0.0 and m < 2:
        raise InvalidArgument("disturbance_lead", f"needs the GPIO's ξ̇ estimate, which an observer "
                              f"of order m ≥ 2 has; this one has m = {m} (use 0, or m ≥ 2)")
    return a


def check_observer_start(start: Any) -> str:
    """``start``, checked against :data:`OBSERVER_STARTS`; else :class:`InvalidArgument` naming
    ``observer_start``."""
    if start not in OBSERVER_STARTS:
        raise InvalidArgument("observer_start", f"must be one of {OBSERVER_STARTS} (the GPIO's ξ̂_0 at "
                              f"the first sample: zero, or the nominal gravity share at rest), "
                              f"got {start!r}")
    return start


def params_at(params: np.ndarray, dt: float) -> np.ndarray:
    """A copy of a law's ``params`` (:attr:`Controller.params`) with the ``P_XI_LEAD`` row from
    control periods into seconds at the period ``dt`` [s]: what the kernels read."""
    out = np.array(params, dtype=float)
    out[P_XI_LEAD] *= dt
    return out


class Controller(ABC):
    """A tracking law on GPIO estimates; implement :meth:`compute` (and :meth:`update` if stateful).

    Per sample the simulator calls, in this order::

        tau = ctrl.compute(t, y, ref_jets, z, alpha0, state)      # command, N·m
        tau_applied = clip(tau, -tau_max, tau_max)                  # simulator
        state = ctrl.update(t, y, ref_jets, z, alpha0, tau, tau_applied, state, dt)

    Arguments: ``t`` time (s); ``y`` measured q (n,), rad; ``ref_jets`` (5, n) reference
    derivatives 0…4; ``z`` GPIO state (n, m+4) (row j: Λ̂_0…Λ̂_3, ξ̂_0… of joint j); ``alpha0`` (n, n) nominal
    ``α_0(q)``; ``state`` the array returned by :meth:`reset` / the last :meth:`update`.

    A user law keeps ``law_code = LAW_PYTHON`` (the simulator then calls it from Python); the
    built-ins set a code and :attr:`params` for the compiled loop. A law whose
    :attr:`compensation` is ``"model"`` also receives ``gamma_hat=Γ̂`` (n,) N·m in both calls, and
    the observer is fed ``u = α_0(τ_applied − Γ̂)`` (module docstring).

    Attributes
    ----------
    observer_gains : ObserverGains
        The GPIO this law needs (``make_observer`` builds it for a sampling period).
    law_code : int
    """

    law_code: int = LAW_PYTHON
    observer_gains: ObserverGains
    #: ``None`` (the paper's law) or ``"model"`` (see the module docstring).
    compensation: str | None = None
    #: ξ̂'s lead in control periods (0: the paper's law; module docstring).
    disturbance_lead: float = 0.0
    #: The GPIO's start: ``"zero"`` (the paper's) or ``"gravity"`` (module docstring).
    observer_start: str = "zero"

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.observer_gains.n

    def make_observer(self, n: int, dt: float, discretization: str = "matched") -> GPIO:
        """The GPIO (eq. 6) this law runs on for ``n`` joints, sampling period ``dt`` (s)."""
        if n != self.n:
            raise ValueError(f"controller is built for n={self.n} joints, observer asked for n={n}")
        return GPIO(self.n, self.observer_gains.m, self.observer_gains, dt, discretization)

    def initial_observer_state(self, observer: GPIO, robot: Any, y0: ArrayLike) -> np.ndarray:
        """The GPIO's state at the first sample (n, m+4): ``Λ̂_0 = y0`` [rad], the rest zero; with
        ``observer_start="gravity"`` (and no model compensation) ``ξ̂_0 = −M_0(y0)⁻¹ (K_0/J_0 ∘
        G_0(y0))`` [rad/s⁴], the nominal ``robot``'s ξ at rest at ``y0``."""
        z = observer.initial_state(y0)
        if self.observer_start == "gravity" and self.compensation is None:
            q = np.asarray(y0, dtype=float)
            k_over_j = np.asarray(robot.K, dtype=float) / np.asarray(robot.J, dtype=float)
            z[:, 4] = -np.linalg.solve(robot.mass_matrix(q), k_over_j * robot.gravity(q))
        return z

    def reset(self, n: int) -> np.ndarray:
        """Initial controller state, float64 (N_STATE, n) (zeros)."""
        if n != self.n:
            raise ValueError(f"controller is built for n={self.n} joints, reset asked for n={n}")
        return np.zeros((N_STATE, n))

    @abstractmethod
    def compute(
        self, t: float, y: np.ndarray, ref_jets: np.ndarray, z: np.ndarray, alpha0: np.ndarray, state: np.ndarray
    ) -> np.ndarray:
        """Torque command τ (n,), N·m, before saturation."""

    def __call__(self, t, y, ref_jets, z, alpha0, state) -> np.ndarray:
        """Same as :meth:`compute`."""
        return self.compute(t, y, ref_jets, z, alpha0, state)

    def update(
        self,
        t: float,
        y: np.ndarray,
        ref_jets: np.ndarray,
        z: np.ndarray,
        alpha0: np.ndarray,
        tau_command: np.ndarray,
        tau_applied: np.ndarray,
        state: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """New controller state after the applied (saturated) torque is known; default: unchanged."""
        return state

    @property
    def params(self) -> np.ndarray:
        """Numeric parameters for the compiled loop, float64 (N_PARAMS, n) (zeros for a user law)."""
        return np.zeros((N_PARAMS, self.n))


class _EquivalentControl(Controller):
    """Shared part of the built-ins: eq. (13)'s ``τ_eq`` with gains H on a GPIO with gains L."""

    def __init__(self, H: ControllerGains, L: ObserverGains) -> None:
        if not isinstance(H, ControllerGains) or not isinstance(L, ObserverGains):
            raise ValueError("H must be ControllerGains and L ObserverGains (see flexjoint.gains)")
        if H.n != L.n:
            raise ValueError(f"H is for n={H.n} joints, L for n={L.n}")
        self.H = H
        self.observer_gains = L
        self._params = np.zeros((N_PARAMS, H.n))
        self._params[P_H0 : P_H3 + 1] = H.H

    @property
    def params(self) -> np.ndarray:
        return self._params.copy()

    def _gamma(self, gamma_hat) -> np.ndarray:
        """Γ̂ (n,) N·m: required with ``compensation="model"``, ignored (zero) otherwise."""
        if self.compensation is None:
            return np.zeros(self.n)
        if gamma_hat is None:
            raise InvalidArgument("gamma_hat", f"{type(self).__name__} with compensation='model' needs Γ̂ "
                                  "(n,) N·m, the nominal flatness map's Γ at (y, Λ̂1, Λ̂2, Λ̂3); "
                                  "flexjoint.simulate computes it in the loop")
        g = np.asarray(gamma_hat, dtype=float)
        if g.shape != (self.n,) or not np.all(np.isfinite(g)):
            raise InvalidArgument("gamma_hat", f"must be finite with shape ({self.n},), got shape {g.shape}")
        return g

    def compute(self, t, y, ref_jets, z, alpha0, state, gamma_hat=None, dt=None):
        """Torque command (n,) N·m; ``gamma_hat`` (n,) N·m is Γ̂ for ``compensation="model"``;
        ``dt`` [s] the control period, needed with a ``disturbance_lead``."""
        y, ref_jets, z, alpha0, state = _check_args(self.n, y, ref_jets, z, alpha0, state)
        g = self._gamma(gamma_hat)
        return law_command(self.law_code, self._at(dt), y, ref_jets, z, alpha0, state) + g

    def update(self, t, y, ref_jets, z, alpha0, tau_command, tau_applied, state, dt, gamma_hat=None):
        y, ref_jets, z, alpha0, state = _check_args(self.n, y, ref_jets, z, alpha0, state)
        state = state.copy()
        tau_a = np.ascontiguousarray(tau_applied, dtype=float)
        u = np.ascontiguousarray(alpha0 @ (tau_a - self._gamma(gamma_hat)))
        law_state_update(self.law_code, self._at(dt), float(dt), y, ref_jets, z, u,
                         np.ascontiguousarray(tau_command, dtype=float), tau_a, state)
        return state

    def _set_disturbance_lead(self, lead) -> None:
        self.disturbance_lead = check_disturbance_lead(lead, self.observer_gains.m)
        self._params[P_XI_LEAD] = self.disturbance_lead

    def _at(self, dt) -> np.ndarray:
        """:attr:`params` with the lead in seconds at period ``dt`` (what the kernels read)."""
        if self.disturbance_lead == 0.0:
            return self._params
        if dt is None:
            raise InvalidArgument("dt", f"is needed with disturbance_lead = {self.disturbance_lead:g} "
                                  f"(the lead is a fraction of the control period [s])")
        return params_at(self._params, float(dt))

    def _set_observer_start(self, start) -> None:
        self.observer_start = check_observer_start(start)

    def _set_compensation(self, compensation) -> None:
        if compensation not in COMPENSATIONS:
            raise InvalidArgument("compensation", f"must be None (the paper's law) or 'model' (remove "
                                  f"the nominal model's share of ξ), got {compensation!r}")
        self.compensation = compensation
        self._params[P_COMPENSATION] = 0.0 if compensation is None else 1.0

    def __repr__(self) -> str:
        comp = "" if self.compensation is None else f", compensation={self.compensation!r}"
        lead = "" if self.disturbance_lead == 0.0 else f", disturbance_lead={self.disturbance_lead:g}"
        start = "" if self.observer_start == "zero" else f", observer_start={self.observer_start!r}"
        return f"{type(self).__name__}(n={self.n}, m={self.observer_gains.m}{comp}{lead}{start})"


class ADRC(_EquivalentControl):
    """ADRC of eq. (22): ``τ = α_0⁻¹ τ_eq`` (``τ_v = 0``), paper: on the ESO (m = 1).

    Parameters
    ----------
    H : ControllerGains
    L : ObserverGains
        Any order m; the paper's ADRC uses m = 1, ``(s + 40)^5``.
    compensation : {None, "model"}
        None (the paper's law, default) or model compensation (module docstring).
    disturbance_lead : float
        ξ̂ taken this many control periods ahead (0, the default, is the paper's law; needs m ≥ 2;
        module docstring).
    observer_start : {"zero", "gravity"}
        The GPIO's ξ̂_0 at the first sample ("zero", the default, is the paper's; module docstring).
    """

    law_code = LAW_ADRC

    def __init__(self, H: ControllerGains, L: ObserverGains, compensation: str | None = None,
                 disturbance_lead: float = 0.0, observer_start: str = "zero") -> None:
        super().__init__(H, L)
        self._set_compensation(compensation)
        self._set_disturbance_lead(disturbance_lead)
        self._set_observer_start(observer_start)

    @classmethod
    def from_bandwidth(cls, n: int, omega_c: float = 9.0, omega_o: float = 40.0, m: int = 1,
                       compensation: str | None = None, disturbance_lead: float = 0.0,
                       observer_start: str = "zero") -> "ADRC":
        """Paper defaults: ω_c = 9, ω_o = 40 rad/s, ESO m = 1, no compensation, no lead, the GPIO
        from zero."""
        return cls(ControllerGains.from_bandwidth(omega_c, n), ObserverGains.from_bandwidth(m, omega_o, n),
                   compensation, disturbance_lead, observer_start)


class CSMC(_EquivalentControl):
    """Continuous sliding-mode control of eqs. (12)–(13) on the GPIO (the paper's proposed law).

    Parameters
    ----------
    H : ControllerGains
    L : ObserverGains
        Paper: m = 5, ``(s + 40)^9``.
    lam : float or array_like (n,)
        ``λ`` (rad/s⁵), > 0; paper 2500.
    anti_windup : {None, "clamp"}
        None (faithful, default) or conditional integration of ``τ_v`` under saturation.
    compensation : {None, "model"}
        None (the paper's law, default) or model compensation (module docstring).
    disturbance_lead : float
        ξ̂ taken this many control periods ahead (0, the default, is the paper's law; 0.5 cancels
        the zero-order hold's mean lag; module docstring).
    observer_start : {"zero", "gravity"}
        The GPIO's ξ̂_0 at the first sample ("zero", the default, is the paper's; module docstring).
    """

    law_code = LAW_CSMC

    def __init__(self, H: ControllerGains, L: ObserverGains, lam: ArrayLike = 2500.0, anti_windup: str | None = None,
                 compensation: str | None = None, disturbance_lead: float = 0.0,
                 observer_start: str = "zero") -> None:
        super().__init__(H, L)
        self._set_compensation(compensation)
        self._set_disturbance_lead(disturbance_lead)
        self._set_observer_start(observer_start)
        if anti_windup not in _ANTI_WINDUP:
            raise ValueError(f"anti_windup must be None or 'clamp', got {anti_windup!r}")
        self.lam = _positive_per_joint(lam, self.n, "lam (λ)")
        self.anti_windup = anti_windup
        self._params[P_LAMBDA] = self.lam
        self._params[P_ANTI_WINDUP] = _ANTI_WINDUP[anti_windup]

    @classmethod
    def from_bandwidth(
        cls, n: int, omega_c: float = 9.0, omega_o: float = 40.0, m: int = 5, lam: ArrayLike = 2500.0,
        anti_windup: str | None = None, compensation: str | None = None, disturbance_lead: float = 0.0,
        observer_start: str = "zero",
    ) -> "CSMC":
        """Paper defaults: ω_c = 9, ω_o = 40 rad/s, m = 5, λ = 2500, no compensation, no lead, the
        GPIO from zero."""
        return cls(ControllerGains.from_bandwidth(omega_c, n), ObserverGains.from_bandwidth(m, omega_o, n), lam,
                   anti_windup, compensation, disturbance_lead, observer_start)

    def sliding_variable(self, y, ref_jets, z, alpha0, tau_applied, gamma_hat=None, dt=None) -> np.ndarray:
        """``S`` of eq. (12) with the applied torque (rad/s⁴), shape (n,): ``τ_eq − α_0(τ_a − Γ̂)``
        (``dt`` [s], the control period, with a ``disturbance_lead``)."""
        y, ref_jets, z, alpha0, _ = _check_args(self.n, y, ref_jets, z, alpha0, np.zeros((N_STATE, self.n)))
        out = np.empty(self.n)
        _tau_eq(self._at(dt), y, ref_jets, z, out)
        return out - alpha0 @ (np.asarray(tau_applied, dtype=float) - self._gamma(gamma_hat))


class _SwitchingSMC(_EquivalentControl):
    def __init__(self, H: ControllerGains, L: ObserverGains, eta: ArrayLike, c: ArrayLike | None) -> None:
        super().__init__(H, L)
        if c is None:
            c = binomial(3, H.H[0] ** 0.25)  # (s + ω_c)^3 with ω_c = H_0^{1/4}
        self.c = hurwitz_check(np.broadcast_to(np.asarray(c, dtype=float).reshape(3, -1), (3, self.n)), "c")
        self.eta = _positive_per_joint(eta, self.n, "eta (η)")
        self._params[P_C0 : P_C2 + 1] = self.c
        self._params[P_ETA] = self.eta


class SMC(_SwitchingSMC):
    """Conventional (discontinuous) SMC: ``τ_v = η sign(σ)`` on the same GPIO and ``τ_eq``.

    Parameters
    ----------
    H : ControllerGains
    L : ObserverGains
    eta : float or array_like (n,)
        Switching gain η (rad/s⁴), > 0. Default 10: it must exceed the residual of the
        disturbance estimate (``E_ξ0 + Σ H_i E_Λi``), a few rad/s⁴ with the paper's GPIO; on the
        paper's robot it is ≈ 0.5 N·m of torque (``α_0⁻¹ = J_0 K_0⁻¹ M_0 ≈ 0.05 N·m·s⁴/rad``).
    c : array_like (3,) or (3, n), optional
        σ coefficients; default ``(s + ω_c)^3`` with ``ω_c = H_0^{1/4}`` (the factor of a binomial H).
    """

    law_code = LAW_SMC

    def __init__(self, H: ControllerGains, L: ObserverGains, eta: ArrayLike = 10.0, c: ArrayLike | None = None) -> None:
        super().__init__(H, L, eta, c)

    @classmethod
    def from_bandwidth(cls, n: int, omega_c: float = 9.0, omega_o: float = 40.0, m: int = 5, eta: ArrayLike = 10.0) -> "SMC":
        """ω_c = 9, ω_o = 40 rad/s, m = 5 as the paper's CSMC; η = 10 rad/s⁴."""
        return cls(ControllerGains.from_bandwidth(omega_c, n), ObserverGains.from_bandwidth(m, omega_o, n), eta)


class BLSMC(_SwitchingSMC):
    """Boundary-layer SMC: ``τ_v = η sat(σ/φ)``; tends to :class:`SMC` as φ → 0.

    Parameters
    ----------
    H, L, eta, c
        As for :class:`SMC`.
    phi : float or array_like (n,)
        Boundary-layer width φ (rad/s³), > 0. Default 0.5: inside the layer the law adds the
        linear gain η/φ = 20 rad/s to the σ-loop, ``σ̇ = −(ω_c + η/φ) σ``, a pole at −29 rad/s that
        stays below the observer bandwidth ω_o = 40.
    """

    law_code = LAW_BLSMC

    def __init__(
        self, H: ControllerGains, L: ObserverGains, eta: ArrayLike = 10.0, phi: ArrayLike = 0.5, c: ArrayLike | None = None
    ) -> None:
        super().__init__(H, L, eta, c)
        self.phi = _positive_per_joint(phi, self.n, "phi (φ)")
        self._params[P_PHI] = self.phi

    @classmethod
    def from_bandwidth(
        cls, n: int, omega_c: float = 9.0, omega_o: float = 40.0, m: int = 5, eta: ArrayLike = 10.0, phi: ArrayLike = 0.5
    ) -> "BLSMC":
        """ω_c = 9, ω_o = 40 rad/s, m = 5; η = 10 rad/s⁴, φ = 0.5 rad/s³."""
        return cls(ControllerGains.from_bandwidth(omega_c, n), ObserverGains.from_bandwidth(m, omega_o, n), eta, phi)


def chattering_index(t: ArrayLike, tau: ArrayLike) -> np.ndarray:
    """Total variation of the torque per second, per joint: ``Σ_k |τ_{k+1} − τ_k| / (t_end − t_0)``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Increasing sample times (s), N ≥ 2.
    tau : array_like, shape (N, n) or (N,)
        Applied torques (N·m).

    Returns
    -------
    ndarray, shape (n,) (or scalar for 1-D ``tau``), N·m/s.
    """
    t = np.asarray(t, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0) or not np.all(np.isfinite(t)):
        raise ValueError(f"t must be 1-D, finite, strictly increasing with ≥ 2 samples, got shape {t.shape}")
    if tau.shape[:1] != t.shape or tau.ndim > 2 or not np.all(np.isfinite(tau)):
        raise ValueError(f"tau must be finite with shape (N,) or (N, n), N = {t.size}; got {tau.shape}")
    return np.sum(np.abs(np.diff(tau, axis=0)), axis=0) / (t[-1] - t[0])


def _positive_per_joint(value: ArrayLike, n: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    try:
        v = np.broadcast_to(v, (n,)).copy()
    except ValueError:
        raise ValueError(f"{name} must be a scalar or shape ({n},), got shape {v.shape}") from None
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _check_args(n, y, ref_jets, z, alpha0, state):
    y = np.ascontiguousarray(y, dtype=float)
    ref_jets = np.ascontiguousarray(ref_jets, dtype=float)
    z = np.ascontiguousarray(z, dtype=float)
    alpha0 = np.ascontiguousarray(alpha0, dtype=float)
    state = np.ascontiguousarray(state, dtype=float)
    if y.shape != (n,):
        raise ValueError(f"y must have shape ({n},), got {y.shape}")
    if ref_jets.shape != (5, n):
        raise ValueError(f"ref_jets must have shape (5, {n}) (Λ_r … Λ_r⁗), got {ref_jets.shape}")
    if z.ndim != 2 or z.shape[0] != n or z.shape[1] < 5:
        raise ValueError(f"z (GPIO state) must have shape ({n}, m+4), got {z.shape}")
    if alpha0.shape != (n, n):
        raise ValueError(f"alpha0 must have shape ({n}, {n}), got {alpha0.shape}")
    if state.shape != (N_STATE, n):
        raise ValueError(f"state must have shape ({N_STATE}, {n}), got {state.shape}")
    return y, ref_jets, z, alpha0, state
