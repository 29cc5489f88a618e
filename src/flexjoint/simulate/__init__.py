r"""Fixed-step sampled closed loop: plant (RK4) + GPIO + control law, zero-order hold.

One control period ``k`` (``dt``, default 0.1 ms, the paper's sampling period) is, in order:

1. measure ``y = q(t_k)`` (+ optional noise, quantization); stop with "tracking lost" when
   ``|q_r,j(t_k) − q_j(t_k)|`` passes the tracking bound (see below);
2. the nominal mass matrix ``M_0(y)`` (CRBA) is factored in place (Cholesky, ``M_0 = L Lᵀ``); with
   ``compensation="model"`` the law's ``Γ̂ = Γ(y, Λ̂_1, Λ̂_2, Λ̂_3)`` comes from the nominal flatness
   map;
3. the law computes ``τ_cmd = α_0⁻¹ v + Γ̂`` with ``v = τ_eq + τ_v`` (eq. 13/22) — no solve,
   ``α_0⁻¹ v = diag(J_0/K_0) M_0 v = diag(J_0/K_0) L (Lᵀ v)``; ``τ = sat(τ_cmd)`` is applied and
   held (ZOH) over ``[t_k, t_k + dt)``; the torque variation ``Σ|τ_k − τ_{k−1}|`` is accumulated;
4. the observer input ``u = α_0(τ − Γ̂) = M_0⁻¹ (K_0/J_0 ∘ (τ − Γ̂))`` takes one Cholesky solve; the
   CSMC's ``S = τ_eq − u`` (eq. 12, applied torque) is computed and ``τ_v`` integrated;
5. the GPIO (eq. 6) advances with ``u`` and ``y`` (its matched, ZOH or Euler discretization);
6. the true plant (eq. 1, time-varying K(t), J(t), mass scales, d1(t), d2(t) at the RK4 stage
   times) advances by RK4 with ``substeps`` steps; a non-finite state or one beyond
   ``state_bound`` stops the run ("diverged").

The package, by concept: :mod:`.structures` (the loop's named structures), :mod:`.loop` (the one
compiled loop body in phases and the chunk runners), :mod:`.prepare` (validation, the initial
state, one run's structures), :mod:`.drivers` (:func:`simulate`, :func:`simulate_many` and their
one chunk loop), :mod:`.external` (a plant outside the loop: ``simulate(plant=…)`` and
:mod:`flexjoint.control_loop`), :mod:`.result` (:class:`SimulationResult`).

Signals
    The loop runs in chunks of ``chunk`` periods; before each chunk
    :meth:`flexjoint.scenarios.Scenario.sample` (the only sampler) evaluates the scenario's
    reference jets on the period grid and the true parameters and disturbances on the RK4
    half-step grid, vectorized. Times are exact multiples (``k dt``), so the results do not depend
    on the chunk size.

Chattering
    The loop accumulates the total variation ``V(t_k) = Σ_{i<k} |τ_i − τ_{i−1}|`` of the applied
    torque at every control period and logs it at the log rate (``torque_variation``, plus the end
    value ``torque_variation_end``), so the chattering index of any window on the log grid does not
    depend on ``log_every`` (:func:`flexjoint.metrics.chattering`).

Status
    ``"ok"``; ``"diverged at t = … s: …"`` (non-finite state, or beyond ``state_bound``); or
    ``"tracking lost at t = … s: joint <name>, |e| = … rad (bound …)"``. The default tracking
    bound (``tracking_bound="auto"``) of joint j is ``max(10 R_j, 10 |e_j(0)|, 0.1)`` [rad, or m
    for a prismatic joint], with ``R_j = max_t |q_r,j(t) − q_r,j(0)|`` the reference's peak
    excursion over the run (position sampled on at most 10 001 evenly spaced periods, which
    underestimates it by at most Δ²·max|q̈_r,j|/8 for a spacing Δ: 5·10⁻⁶ rad for the paper's 50 s
    reference): a loop that tracks at all stays within a fraction of the motion it is asked to
    make, while a loop whose error is ten times the whole motion no longer follows the reference,
    even when saturation keeps the state finite. The initial-error term keeps a run that starts
    off the reference from being called lost at once, and the 0.1 floor covers references that
    hold still. A float or (n,) array gives the bound directly; ``None`` disables the check.

Ensembles
    :func:`simulate_many` runs N :class:`Member` loops (one robot; own controller, scenario,
    initial state, seed) chunk by chunk, each chunk of all members in one compiled call that
    spreads the members over the cores (numba ``prange``), each member with its own workspace;
    every member's numbers equal those of its single :func:`simulate` run.

The true lumped disturbance ξ and the true Λ1…Λ3 need no feedback and are computed after the run
from the logged states by the exact reverse flatness map (:func:`flexjoint.flatness.reverse`).
"""

from __future__ import annotations

from .drivers import SimulationDiverged, simulate, simulate_many
from .prepare import Member, initial_state
from .result import SimulationResult
from .structures import LoopLog, LoopModel, LoopState, LoopWorkspace, SignalGrid

__all__ = ["SimulationResult", "SimulationDiverged", "Member", "simulate", "simulate_many",
           "initial_state", "LoopModel", "LoopState", "LoopLog", "SignalGrid", "LoopWorkspace"]
