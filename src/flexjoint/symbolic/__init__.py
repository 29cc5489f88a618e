r"""SymPy derivation of the link side ``M, C, G`` and of the flatness map (eq. 3 and the Appendix).

This module derives, *symbolically*, the same objects :mod:`flexjoint.flatness` computes
numerically, under the same names:

* the link side ``M(q)``, ``C(q, q̇)`` (Christoffel symbols of the first kind, the matrix
  Pinocchio's ``computeCoriolisMatrix`` returns) and ``G(q) = ∂V/∂q``, from a Pinocchio model
  (fixed-base serial or tree chains of revolute / prismatic joints) or from one of the two
  closed-form two-link backends (``"paper-printed"``, ``"two-link-physical"``; docs/MODEL.md);
* the flatness map with flat output ``Λ = q`` (eq. 3), for ``K, J, B`` diagonal,

  .. math::

     N &= M(q)\ddot q + C(q,\dot q)\dot q + G(q) - d_1 ,\qquad
     \theta = q + K^{-1} N, \\
     \dot\theta &= \tfrac{d}{dt}\theta ,\qquad \ddot\theta = \tfrac{d^2}{dt^2}\theta ,\qquad
     \tau = J\ddot\theta + B\dot\theta + K(\theta - q) - d_2
          = J K^{-1} M\, q^{(4)} + \Gamma ,

  ``α = M⁻¹ K J⁻¹`` (eq. 4, an n×n matrix), ``Γ`` and the lumped disturbance
  ``ξ = q⁽⁴⁾ − α₀ τ`` with the *nominal* ``α₀ = M₀⁻¹ K₀ J₀⁻¹`` and the true plant's ``τ``.

Time-varying parameters (the paper's ``ΔK(t), ΔJ(t), ΔM(t)``; ``derive(..., time_varying=True)``):
``K(t)`` and a per-body mass scale ``s_b(t)`` (multiplying body b's mass *and* rotational inertia,
so ``M, C, G`` are linear in it) carry their rates, and ``θ̇, θ̈`` are the exact time derivatives
(with the ``K̇, K̈, ṡ, s̈`` terms). The plant keeps the form of eq. (1) with the parameters
evaluated at time t: ``M(q, s(t)) q̈ + C(q, q̇, s(t)) q̇ + G(q, s(t)) = K(t)(θ − q) + d1`` and
``J(t) θ̈ + B(t) θ̇ + K(t)(θ − q) = τ + d2``; ``J`` and ``B`` therefore enter only by their values.

How the expressions are built and differentiated
------------------------------------------------
Forward kinematics (rotations with ``sin q``/``cos q``, Rodrigues for unaligned axes),
``M = Σ_b s_b (m_b J_vᵀJ_v + J_ωᵀ R_b I_b R_bᵀ J_ω) + diag(armature)``, ``G = −Σ_b s_b m_b J_vᵀ g``
and the Christoffel ``C`` are built as a *straight-line program* (:class:`.program.Program`): every
intermediate entry is an auxiliary symbol with a small definition, so size grows linearly with the
chain instead of as a tree. Every trajectory quantity is a *jet* of plain real symbols: ``q_i,
qd_i, qdd_i, q3_i, q4_i`` (``q_i(t)`` and its first four derivatives), ``d1_i, d1d_i, d1dd_i``,
``K_i, Kd_i, Kdd_i``, ``s_b, sd_b, sdd_b``. The total time derivative is the chain rule along
these chains, ``d/dt f = Σ_x ∂f/∂x · ẋ``, pushed forward through the program (one small
derivative per auxiliary, memoized) -- exactly what ``sympy.diff(f(q(t)), t)`` does with
``q_i(t)`` as ``Function``\ s of ``t``, without building and later substituting ``Derivative``
objects. The public matrices (``M``, ``theta``, ...) are the full expansions, built on first
access; :meth:`SymbolicFlatness.to_time_functions` maps any of them to the ``q_i(t)`` form.

The appendix form, and where the printed appendix differs from the derivation
-------------------------------------------------------------------------------
:meth:`SymbolicFlatness.appendix` collects ``τ = A4 q⁽⁴⁾ + A3 q⃛ + A2 q̈ + A1 q̇ + A0`` with, for
*constant* parameters (``Ṁ, M̈, Ċ, C̈, Ġ, G̈`` total time derivatives along the trajectory),

.. math::

   A_4 &= J K^{-1} M, \qquad A_3 = K^{-1}\bigl(J(2\dot M + C) + B M\bigr), \\
   A_2 &= J + M + K^{-1}\bigl(J(\ddot M + 2\dot C) + B(\dot M + C)\bigr), \qquad
   A_1 = B + C + K^{-1}\bigl(J\ddot C + B\dot C\bigr), \\
   A_0 &= J K^{-1}(\ddot G - \ddot d_1) + B K^{-1}(\dot G - \dot d_1) + G - d_1 - d_2 ,

which is the paper's Appendix once its scalar fractions are read as matrices with ``K⁻¹`` on the
*left* (``J M/K`` → ``J K⁻¹ M``; ``K, J, B`` are diagonal so ``J K⁻¹ = K⁻¹ J``, but ``M, C`` do
not commute with them). Differences between the printed paper and this derivation:

1. Eq. (3), ``x4``: the printed term ``Λ Λ̇`` must be ``K Λ̇`` (from ``x3 = Λ + K⁻¹(...)``).
2. Eq. (3), the argument list of ``Γ`` repeats ``Ċ, Ġ, ḋ1`` where ``C̈, G̈, d̈1`` are meant.
3. Appendix, first bracket: the printed ``+ K Λ̈`` inside ``J/K (...)`` is correct
   (``J K⁻¹ · K q̈ = J q̈``, the ``J`` in ``A2``), as is ``+ K Λ̇`` inside ``B/K(...)`` (the ``B``
   in ``A1``); no ``K q̈`` term survives in ``τ``.
4. The printed "coefficients" are not polynomial coefficients: ``C`` depends on ``q̇``, ``Ċ`` on
   ``q̈`` and ``C̈`` on ``q⃛``, so the split of ``Γ`` among ``q⃛, q̈, q̇`` is the grouping above,
   not unique. Only ``A4 = J K⁻¹ M`` (hence ``α = A4⁻¹ = M⁻¹ K J⁻¹``, eq. 4) is intrinsic.
5. ``α = K/(M J)`` (eq. 4) is scalar notation for ``M⁻¹ K J⁻¹``; ``ξ = (α − α₀)τ − αΓ``.
6. The appendix assumes constant ``K, J`` and masses although Assumption 1 makes them
   time-varying. With ``K(t)`` the exact map gains, with ``P1 = d/dt K⁻¹``, ``P2 = d²/dt² K⁻¹``,
   ``A3 += 2 J P1 M``, ``A2 += 2 J P1 (Ṁ + C) + (J P2 + B P1) M``,
   ``A1 += 2 J P1 Ċ + (J P2 + B P1) C``, ``A0 += 2 J P1 (Ġ − ḋ1) + (J P2 + B P1)(G − d1)``;
   with ``s(t)`` the ``Ṁ, M̈, Ċ, C̈, Ġ, G̈`` include the ``ṡ, s̈`` terms. ``A4`` is unchanged.

Numeric evaluation
------------------
:meth:`SymbolicFlatness.numeric` lambdifies ``(θ, θ̇, θ̈, τ, Γ, M, M₀)`` *once* (NumPy) with the
argument order :data:`ARG_ORDER` and outputs :data:`OUTPUT_ORDER`; the common subexpressions are
the program's auxiliaries further reduced by ``sympy.cse`` (computed once, handed to
``sympy.lambdify(..., cse=...)`` and shared with :meth:`~SymbolicFlatness.operation_count`). The
returned :class:`FlatnessEvaluator` takes derivative-form jets ``(5, n)`` (or a batch
``(N, 5, n)``) like ``flexjoint.flatness.forward(robot, jets, d1_jets=None, d2=None, params=...)``
and returns a :class:`SymbolicForward` with the same field names (``theta, dtheta, ddtheta, tau,
gamma``) plus ``alpha, alpha0, xi, mass_matrix`` (α, α₀ by a linear solve with the evaluated M, M₀).

Cost
----
No ``simplify`` is applied unless asked (``simplify=True``: ``trigsimp`` of ``M, C, G``, only for
n ≤ 2). ``budget_s`` bounds the wall time of a derivation (checked between entry-wise steps;
:class:`DerivationTimeout` is raised when exceeded). ``timings`` and :meth:`operation_count` report
the cost for benchmarks.

Layout of the package
---------------------
* :mod:`.program` -- the straight-line expression-program algebra (``Program``, ``Budget``);
* :mod:`.links` -- the symbolic ``M, C, G`` (:func:`link_dynamics`, :class:`SymbolicLinks`);
* :mod:`.flatness` -- the map itself (:func:`derive`, :class:`SymbolicFlatness`);
* :mod:`.evaluate` -- CSE + lambdify, :class:`FlatnessEvaluator`, LaTeX.
"""

from .evaluate import ARG_ORDER, OUTPUT_ORDER, FlatnessEvaluator, SymbolicForward
from .flatness import SymbolicFlatness, appendix_latex, derive
from .links import SymbolicLinks, link_dynamics
from .program import DerivationTimeout

__all__ = [
    "ARG_ORDER",
    "OUTPUT_ORDER",
    "DerivationTimeout",
    "SymbolicLinks",
    "SymbolicFlatness",
    "SymbolicForward",
    "FlatnessEvaluator",
    "link_dynamics",
    "derive",
    "appendix_latex",
]
