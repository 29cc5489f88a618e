r"""SymPy derivation of the link side ``M, C, G`` and of the flatness map (eq. 3 and the Appendix).

This module derives, *symbolically*, the same objects :mod:`flexjoint.flatness` computes
numerically, under the same names:

* the link side ``M(q)``, ``C(q, q̇)`` (Christoffel symbols of the first kind, the matrix
  Pinocchio's ``computeCoriolisMatrix`` returns) and ``G(q) = ∂V/∂q``, from a Pinocchio model
  (fixed-base serial or tree chains of revolute / prismatic joints) or from one of the two
  closed-form two-link backends of DESIGN.md §2 (``"paper-printed"``, ``"two-link-physical"``);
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
and the Christoffel ``C`` are built as a *straight-line program* (:class:`_Program`): every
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
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

__all__ = [
    "ARG_ORDER",
    "DerivationTimeout",
    "SymbolicLinks",
    "SymbolicFlatness",
    "SymbolicForward",
    "FlatnessEvaluator",
    "link_dynamics",
    "derive",
    "appendix_latex",
]

#: Argument groups of the lambdified map, in order (each a length-n sequence unless noted):
#: ``q, qd, qdd, q3, q4`` the flat output's jet; ``d1, d1d, d1dd`` the link-side disturbance
#: and its rates; ``d2`` the motor-side disturbance; ``K, Kd, Kdd`` the true stiffness [N·m/rad]
#: and its rates; ``J`` [kg·m²], ``B`` [N·m·s/rad] true motor inertia and damping; ``s, sd, sdd``
#: the true per-body mass scale (length n_bodies) and its rates; ``K0, J0, s0`` the nominal
#: stiffness, motor inertia and mass scale (for ``α₀``, ``M₀``); ``link`` the closed-form link
#: parameters ``(m1, m2, l1, l2, g)`` when derived with ``symbolic_params=True``, else empty.
#: Rates (``Kd, Kdd, sd, sdd``) are ignored by a map derived with ``time_varying=False``.
ARG_ORDER: tuple[str, ...] = (
    "q", "qd", "qdd", "q3", "q4",
    "d1", "d1d", "d1dd", "d2",
    "K", "Kd", "Kdd", "J", "B",
    "s", "sd", "sdd",
    "K0", "J0", "s0",
    "link",
)

#: Lambdified outputs, in order: θ (n), θ̇ (n), θ̈ (n), τ (n), Γ (n), M (n·n, row-major),
#: M₀ (n·n, the mass matrix at the nominal mass scale ``s0``).
OUTPUT_ORDER: tuple[str, ...] = ("theta", "dtheta", "ddtheta", "tau", "gamma", "M", "M0")

_CLOSED_FORMS = ("paper-printed", "two-link-physical")
_LINK_PARAM_NAMES = ("m1", "m2", "l1", "l2", "g")


class DerivationTimeout(TimeoutError):
    """A derivation exceeded its ``budget_s`` (wall-clock seconds)."""


class _Budget:
    def __init__(self, budget_s: float | None) -> None:
        if budget_s is not None and not budget_s > 0:
            raise ValueError(f"budget_s must be positive seconds or None; got {budget_s!r}")
        self.t0 = time.perf_counter()
        self.budget_s = budget_s

    def check(self, stage: str) -> None:
        if self.budget_s is not None and time.perf_counter() - self.t0 > self.budget_s:
            raise DerivationTimeout(
                f"symbolic derivation exceeded budget_s={self.budget_s:g} s during {stage}; "
                "raise budget_s or use the numeric flexjoint.flatness map"
            )


def _num(x: float) -> sp.Expr:
    """A float as a SymPy number (exact 0 and ±1 kept exact; full double precision otherwise)."""
    x = float(x)
    if x == 0.0:
        return sp.S.Zero
    if x == 1.0:
        return sp.S.One
    if x == -1.0:
        return sp.S.NegativeOne
    return sp.Float(x)


def _mat(a: Any) -> sp.Matrix:
    a = np.asarray(a, dtype=float)
    return sp.Matrix(a.shape[0], a.shape[1] if a.ndim == 2 else 1, [_num(v) for v in a.ravel()])


def _syms(prefix: str, count: int) -> tuple[sp.Symbol, ...]:
    return tuple(sp.Symbol(f"{prefix}_{i + 1}", real=True) for i in range(count))


class _Program:
    """A straight-line program of SymPy assignments ``w_k = f_k(inputs, w_<k)`` (a DAG).

    Every intermediate quantity (an entry of a rotation, a Jacobian column, ``M_ij``, ...) is an
    auxiliary symbol with a small defining expression, so expression size stays linear in the
    number of operations. Time derivatives and partial derivatives are forward-mode chain rule
    through the program (memoized per auxiliary), each step differentiating one small expression.
    ``expand`` substitutes the definitions back (full expressions, built with shared subtrees).
    """

    def __init__(self) -> None:
        self.defs: dict = {}
        self.index: dict = {}
        self.inputs: dict = {}  # aux -> frozenset of input symbols it depends on
        self._memo: dict = {}
        self._expanded: dict = {}
        self.budget: _Budget | None = None

    def is_aux(self, x: Any) -> bool:
        return x in self.defs

    def let(self, expr: Any) -> sp.Expr:
        expr = sp.sympify(expr)
        if expr.is_Atom or (expr.is_Mul and len(expr.args) == 2 and expr.args[0].is_Number and expr.args[1].is_Atom):
            return expr
        w = sp.Symbol(f"_w{len(self.defs)}")
        self.defs[w] = expr
        self.index[w] = len(self.index)
        deps = set()
        for x in expr.free_symbols:
            if x in self.defs:
                deps |= self.inputs[x]
            else:
                deps.add(x)
        self.inputs[w] = frozenset(deps)
        if self.budget is not None and len(self.defs) % 256 == 0:
            self.budget.check("building the program")
        return w

    def depends(self, expr: sp.Expr, syms: frozenset) -> bool:
        for x in expr.free_symbols:
            if x in self.defs:
                if self.inputs[x] & syms:
                    return True
            elif x in syms:
                return True
        return False

    # forward-mode derivatives -------------------------------------------------------------------
    def _deriv(self, expr: sp.Expr, seed: Callable[[sp.Symbol], Any], key: Any, active: frozenset) -> sp.Expr:
        terms = []
        for x in sorted(expr.free_symbols, key=str):  # sorted: a reproducible program
            if x in self.defs:
                if not (self.inputs[x] & active):
                    continue
                dx = self._aux_deriv(x, seed, key, active)
            elif x in active:
                dx = seed(x)
            else:
                continue
            if dx == 0:
                continue
            terms.append(_diff(expr, x) * dx)
        return sp.Add(*terms)

    def _aux_deriv(self, w: sp.Symbol, seed: Callable, key: Any, active: frozenset) -> sp.Expr:
        mk = (key, w)
        if mk not in self._memo:
            # iterative over dependencies to avoid deep recursion: process in program order
            stack = [w]
            while stack:
                x = stack[-1]
                pending = [y for y in sorted(self.defs[x].free_symbols, key=str)
                           if y in self.defs and (key, y) not in self._memo and (self.inputs[y] & active)]
                if pending:
                    stack.extend(pending)
                    continue
                stack.pop()
                if (key, x) not in self._memo:
                    self._memo[(key, x)] = self.let(self._deriv(self.defs[x], seed, key, active))
            if self.budget is not None:
                self.budget.check("differentiating the program")
        return self._memo[mk]

    def time_derivative(self, expr: Any, chain: Mapping, skip: frozenset = frozenset()) -> sp.Expr:
        """``d/dt expr`` along ``chain`` (input symbol → its derivative; ``None`` beyond the jet)."""
        active = frozenset(x for x in chain if x not in skip)

        def seed(x: sp.Symbol) -> Any:
            nxt = chain[x]
            if nxt is None:
                raise RuntimeError(f"time derivative needs the derivative of {x}, beyond the jet order")
            return nxt

        key = ("dt", id(chain), skip)
        self._memo.setdefault(("chain", id(chain)), chain)  # keep chain alive while memo keys use id
        return self._deriv(sp.sympify(expr), seed, key, active)

    def partial(self, expr: Any, y: sp.Symbol) -> sp.Expr:
        """``∂expr/∂y`` for an input symbol ``y``."""
        return self._deriv(sp.sympify(expr), lambda x: sp.S.One, ("d", y), frozenset([y]))

    # expansion / pruning ----------------------------------------------------------------------
    def expand(self, expr: Any) -> Any:
        """Substitute the definitions back (full SymPy expression or matrix)."""
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(self.expand)
        expr = sp.sympify(expr)
        need = self.closure([expr])
        for w in need:
            if w not in self._expanded:
                self._expanded[w] = self.defs[w].xreplace(self._expanded)
        return expr.xreplace(self._expanded)

    def closure(self, exprs: Sequence[Any]) -> list:
        """Auxiliaries ``exprs`` need, in program order."""
        seen: set = set()
        stack = [x for e in exprs for x in sp.sympify(e).free_symbols if x in self.defs]
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            stack.extend(y for y in self.defs[x].free_symbols if y in self.defs and y not in seen)
        return sorted(seen, key=self.index.__getitem__)


def _topological(assigns: list) -> list:
    """Order ``[(symbol, expr), ...]`` so every symbol is assigned before it is used."""
    defined = {w: i for i, (w, _) in enumerate(assigns)}
    deps = [[defined[x] for x in e.free_symbols if x in defined] for _, e in assigns]
    state = [0] * len(assigns)  # 0 new, 1 open, 2 done
    order: list = []
    for root in range(len(assigns)):
        if state[root]:
            continue
        stack = [(root, 0)]
        state[root] = 1
        while stack:
            node, k = stack[-1]
            if k < len(deps[node]):
                stack[-1] = (node, k + 1)
                child = deps[node][k]
                if state[child] == 0:
                    state[child] = 1
                    stack.append((child, 0))
                elif state[child] == 1:
                    raise RuntimeError("cyclic assignments")
                continue
            stack.pop()
            state[node] = 2
            order.append(assigns[node])
    return order


def _diff(e: sp.Expr, x: sp.Symbol) -> sp.Expr:
    """``∂e/∂x`` for the small expressions of a :class:`_Program` (fast paths; SymPy otherwise)."""
    if e == x:
        return sp.S.One
    if e.is_Atom:
        return sp.S.Zero
    if e.is_Add:
        return sp.Add(*[_diff(a, x) for a in e.args if x in a.free_symbols])
    if e.is_Mul:
        args = e.args
        terms = []
        for i, a in enumerate(args):
            if x in a.free_symbols:
                terms.append(sp.Mul(*args[:i], _diff(a, x), *args[i + 1:]))
        return sp.Add(*terms)
    if e.is_Pow and e.exp.is_Number:
        return e.exp * e.base ** (e.exp - 1) * _diff(e.base, x)
    if isinstance(e, sp.sin):
        return sp.cos(e.args[0]) * _diff(e.args[0], x)
    if isinstance(e, sp.cos):
        return -sp.sin(e.args[0]) * _diff(e.args[0], x)
    return e.diff(x)


def _dt(expr: sp.Expr, chain: Mapping[sp.Symbol, sp.Expr | None], skip: frozenset = frozenset()) -> sp.Expr:
    """Total time derivative of a plain (expanded) expression along the jet ``chain``."""
    terms = []
    for x in expr.free_symbols:
        if x not in chain or x in skip:
            continue
        nxt = chain[x]
        if nxt is None:
            raise RuntimeError(f"time derivative needs the derivative of {x}, beyond the jet order")
        d = expr.diff(x)
        if d != 0:
            terms.append(d * nxt)
    return sp.Add(*terms)


# ---------------------------------------------------------------------------------------------
# Link side
# ---------------------------------------------------------------------------------------------


class SymbolicLinks:
    r"""Symbolic link side ``M(q) q̈ + C(q, q̇) q̇ + G(q)`` with a per-body mass scale.

    Attributes
    ----------
    kind : ``"pinocchio"``, ``"paper-printed"`` or ``"two-link-physical"``.
    n, n_bodies : joints, bodies.
    q, qd, qdd : joint position [rad or m], velocity, acceleration symbols (``q_i, qd_i, qdd_i``).
    s : per-body mass-scale symbols ``s_b`` (mass and rotational inertia of body b times ``s_b``).
    link_params : the symbols ``(m1, m2, l1, l2, g)`` when built with ``symbolic_params=True``,
        else ``()`` (the values are numbers in the expressions).
    M : (n, n) symmetric mass matrix [kg·m²] (Pinocchio's ``armature`` on the diagonal, unscaled).
    C : (n, n) Coriolis matrix, ``C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k``
        (Pinocchio's ``computeCoriolisMatrix``), or the printed closed form.
    G : (n, 1) generalized gravity [N·m or N], ``∂V/∂q`` (``computeGeneralizedGravity``).
    Mw, Cw, Gw : the same in terms of the auxiliaries of :attr:`program` (compact); ``M, C, G``
        are their full expansions, built on first access.
    seconds : wall time of the derivation.
    """

    def __init__(self, kind: str, n: int, n_bodies: int, q: tuple, qd: tuple, qdd: tuple, s: tuple,
                 link_params: tuple, program: _Program, Mw: sp.Matrix, Cw: sp.Matrix, Gw: sp.Matrix,
                 seconds: float) -> None:
        self.kind, self.n, self.n_bodies = kind, n, n_bodies
        self.q, self.qd, self.qdd, self.s, self.link_params = q, qd, qdd, s, link_params
        self.program = program
        self.Mw, self.Cw, self.Gw = Mw, Cw, Gw
        self.seconds = seconds
        self._cache: dict = {}

    def _expanded(self, name: str) -> sp.Matrix:
        if name not in self._cache:
            self._cache[name] = self.program.expand(getattr(self, name + "w"))
        return self._cache[name]

    @property
    def M(self) -> sp.Matrix:
        return self._expanded("M")

    @property
    def C(self) -> sp.Matrix:
        return self._expanded("C")

    @property
    def G(self) -> sp.Matrix:
        return self._expanded("G")

    def inverse_dynamics(self) -> sp.Matrix:
        """``M q̈ + C q̇ + G`` as an (n, 1) matrix (expanded)."""
        return self.M * sp.Matrix(self.qdd) + self.C * sp.Matrix(self.qd) + self.G

    def numeric(self) -> Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``f(q, qd, mass_scale=None) -> (M, C, G)`` NumPy evaluator (lambdified once)."""
        if "fn" not in self._cache:
            outs = list(self.Mw) + list(self.Cw) + list(self.Gw)
            need = self.program.closure(outs)
            cses = [(w, self.program.defs[w]) for w in need]
            fn = sp.lambdify([self.q, self.qd, self.s, self.link_params], outs, modules="numpy",
                             cse=lambda _e: (cses, outs))
            n, nb = self.n, self.n_bodies

            def evaluate(q: Any, qd: Any, mass_scale: Any = None, link: Any = ()) -> tuple:
                q = np.asarray(q, dtype=float).reshape(n)
                qd = np.asarray(qd, dtype=float).reshape(n)
                s = np.ones(nb) if mass_scale is None else np.asarray(mass_scale, dtype=float).reshape(nb)
                v = np.array([float(x) for x in fn(q, qd, s, link)])
                return v[:n * n].reshape(n, n), v[n * n:2 * n * n].reshape(n, n), v[2 * n * n:]

            self._cache["fn"] = evaluate
        return self._cache["fn"]

    def as_functions_of_t(self, t: sp.Symbol | None = None) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
        r"""``(M, C, G)`` with ``q_i → q_i(t)``, ``qd_i → q_i'(t)`` (SymPy ``Function``\ s of ``t``)."""
        t = t if t is not None else sp.Symbol("t", real=True)
        rep = {}
        for i in range(self.n):
            f = sp.Function(f"q_{i + 1}", real=True)(t)
            rep[self.q[i]] = f
            rep[self.qd[i]] = f.diff(t)
        return tuple(m.xreplace(rep) for m in (self.M, self.C, self.G))  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"SymbolicLinks(kind={self.kind!r}, n={self.n}, n_bodies={self.n_bodies}, aux={len(self.program.defs)})"


def _skew(a: sp.Matrix) -> sp.Matrix:
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _axis_rotation(axis: np.ndarray, q: sp.Symbol) -> sp.Matrix:
    c, s = sp.cos(q), sp.sin(q)
    ax = np.asarray(axis, dtype=float)
    for k in range(3):  # principal axes: the plain 3×3 rotation
        e = np.zeros(3)
        e[k] = 1.0
        if np.array_equal(ax, e):
            R = sp.eye(3)
            i, j = (k + 1) % 3, (k + 2) % 3
            R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
            return R
    a = _mat(ax)
    A = _skew(a)
    return sp.eye(3) + s * A + (1 - c) * (A * A)  # Rodrigues


_PRINCIPAL = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_kind_axis(model: Any, j: int) -> tuple[str, np.ndarray]:
    """``("R" | "P", unit axis in the joint frame)`` of Pinocchio joint ``j`` (pin 4.1 API)."""
    jm = model.joints[j]
    name = jm.shortname()
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return "R", np.array(_PRINCIPAL[name[-1]])
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "P", np.array(_PRINCIPAL[name[-1]])
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.array(jm.extract().axis, dtype=float).ravel()
        return ("R" if "Revolute" in name else "P"), axis / np.linalg.norm(axis)
    raise ValueError(
        f"joint '{model.names[j]}' is a {name} (nq={jm.nq}, nv={jm.nv}); flexjoint.symbolic "
        "supports 1-dof revolute and prismatic joints (RX/RY/RZ, RevoluteUnaligned, PX/PY/PZ, "
        "PrismaticUnaligned): lock the others (flexjoint.load(..., lock=...))"
    )


def _letm(P: _Program, A: sp.Matrix) -> sp.Matrix:
    return A.applyfunc(P.let)


def _christoffel(P: _Program, M: sp.Matrix, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol],
                 budget: _Budget) -> sp.Matrix:
    """``C_ij = Σ_k Γ_ijk q̇_k`` with the Christoffel symbols of the first kind of ``M``."""
    n = len(q)
    dM = {}
    for i in range(n):
        for j in range(i, n):
            for k in range(n):
                dM[i, j, k] = P.let(P.partial(M[i, j], q[k]))
        budget.check("Christoffel symbols")

    def d(i: int, j: int, k: int) -> sp.Expr:
        return dM[(i, j, k)] if i <= j else dM[(j, i, k)]

    C = sp.zeros(n, n)
    half = sp.Rational(1, 2)
    for i in range(n):
        for j in range(n):
            C[i, j] = P.let(sp.Add(*[half * (d(i, j, k) + d(i, k, j) - d(j, k, i)) * qd[k] for k in range(n)]))
    return C


def _pinocchio_links(P: _Program, model: Any, s: tuple, q: tuple, qd: tuple, budget: _Budget) -> tuple:
    n = int(model.nv)
    if int(model.nq) != n or int(model.njoints) - 1 != n:
        raise ValueError(
            f"the Pinocchio model has nq={model.nq}, nv={model.nv}, {model.njoints - 1} joints; "
            "flexjoint.symbolic needs one 1-dof joint per coordinate (lock continuous, floating, "
            "spherical or mimic joints)"
        )
    R: dict[int, sp.Matrix] = {0: sp.eye(3)}
    p: dict[int, sp.Matrix] = {0: sp.zeros(3, 1)}
    z: dict[int, sp.Matrix] = {}  # world joint axes
    kinds: dict[int, str] = {}
    anc: dict[int, list[int]] = {0: []}
    for j in range(1, n + 1):
        par = int(model.parents[j])
        kind, axis = _joint_kind_axis(model, j)
        pl = model.jointPlacements[j]
        Rpl = _letm(P, R[par] * _mat(pl.rotation))
        p_origin = _letm(P, p[par] + R[par] * _mat(pl.translation))
        qi = q[int(model.joints[j].idx_q)]
        z[j] = _letm(P, Rpl * _mat(axis))
        if kind == "R":
            R[j] = _letm(P, Rpl * _axis_rotation(axis, qi))
            p[j] = p_origin
        else:
            R[j] = Rpl
            p[j] = _letm(P, p_origin + z[j] * qi)
        kinds[j] = kind
        anc[j] = anc[par] + [j]
        budget.check("forward kinematics")

    g = _mat(model.gravity.linear)
    Mb_all = []
    G = sp.zeros(n, 1)
    for b in range(1, n + 1):
        Ib = model.inertias[b]
        m = _num(Ib.mass)
        com = _letm(P, p[b] + R[b] * _mat(Ib.lever))
        Iw = _letm(P, R[b] * _mat(Ib.inertia) * R[b].T)
        Jv = sp.zeros(3, n)
        Jw = sp.zeros(3, n)
        for j in anc[b]:
            col = int(model.joints[j].idx_v)
            if kinds[j] == "R":
                Jw[:, col] = z[j]
                Jv[:, col] = _letm(P, z[j].cross(com - p[j]))
            else:
                Jv[:, col] = z[j]
        IJw = _letm(P, Iw * Jw)
        Mb = sp.zeros(n, n)
        for i in range(n):
            for k in range(i, n):
                e = m * (Jv[:, i].T * Jv[:, k])[0] + (Jw[:, i].T * IJw[:, k])[0]
                Mb[i, k] = P.let(e)
        Mb_all.append(Mb)
        for i in range(n):
            G[i] += s[b - 1] * (-m * (Jv[:, i].T * g)[0])
        budget.check("mass matrix")
    arm = np.asarray(model.armature, dtype=float)
    M = sp.zeros(n, n)
    for i in range(n):
        for k in range(i, n):
            e = sp.Add(*[s[b] * Mb_all[b][i, k] for b in range(n)])
            if i == k:
                e += _num(arm[i])
            M[i, k] = M[k, i] = P.let(e)
    G = _letm(P, G)
    C = _christoffel(P, M, q, qd, budget)
    return M, C, G


def _closed_form_links(kind: str, vals: Mapping[str, Any], s: tuple, q: tuple, qd: tuple) -> tuple:
    m1, m2 = s[0] * vals["m1"], s[1] * vals["m2"]
    l1, l2, g = vals["l1"], vals["l2"], vals["g"]
    q1, q2 = q
    v1, v2 = qd
    if kind == "paper-printed":
        m12 = m1 * l1 * l2 * sp.cos(q1 - q2)
        M = sp.Matrix([[(m1 + m2) * l1**2, m12], [m12, m2 * l2**2]])
        c = m2 * l1 * l2 * sp.sin(q2 - q1)
        C = sp.Matrix([[0, -c * v2], [-c * v1, 0]])
        G = sp.Matrix([-(m1 + m2) * l1**2, -m2 * l2 * g * sp.sin(q2)])
    else:
        c2 = sp.cos(q2)
        M11 = m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2)
        M12 = m2 * (l2**2 + l1 * l2 * c2)
        M = sp.Matrix([[M11, M12], [M12, m2 * l2**2]])
        h = -m2 * l1 * l2 * sp.sin(q2)
        C = sp.Matrix([[h * v2, h * (v1 + v2)], [-h * v1, 0]])
        c12 = sp.cos(q1 + q2)
        G = sp.Matrix([(m1 + m2) * g * l1 * sp.cos(q1) + m2 * g * l2 * c12, m2 * g * l2 * c12])
    return M, C, G


def _source_links(source: Any) -> tuple[str, Any]:
    """``(kind, model-or-params)`` from a flexjoint robot, a LinkModel, a pin.Model or a kind string."""
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - pinocchio is a dependency
        pin = None
    if pin is not None and isinstance(source, pin.Model):
        return "pinocchio", source
    if isinstance(source, str):
        if source not in _CLOSED_FORMS:
            raise ValueError(
                f"source string must be one of {_CLOSED_FORMS}; got {source!r}; "
                "for a URDF or a robot name pass flexjoint.load(...)"
            )
        from .links import TABLE1_LINK_PARAMS

        return source, dict(TABLE1_LINK_PARAMS)
    links = getattr(source, "links", source)
    kind = getattr(links, "kind", None)
    if kind == "pinocchio":
        return kind, links.model
    if kind in _CLOSED_FORMS:
        return kind, dict(links.params)
    raise ValueError(
        "source must be a flexjoint robot (flexjoint.load(...)), its .links, a pinocchio.Model, or "
        f"one of {_CLOSED_FORMS}; got {type(source).__name__}"
    )


def link_dynamics(
    source: Any,
    *,
    params: Mapping[str, float] | None = None,
    symbolic_params: bool = False,
    simplify: bool = False,
    budget_s: float | None = None,
    _budget: _Budget | None = None,
) -> SymbolicLinks:
    r"""Symbolic ``M(q), C(q, q̇), G(q)`` of a link side.

    Parameters
    ----------
    source
        A flexjoint robot (``flexjoint.load(...)``) or its ``.links``, a ``pinocchio.Model``
        (fixed base, 1-dof revolute/prismatic joints, serial or tree), or ``"paper-printed"`` /
        ``"two-link-physical"`` (Table 1 parameters unless ``params``).
    params
        Closed-form link parameters ``{m1, m2 [kg], l1, l2 [m], g [m/s²]}`` overriding the source's.
    symbolic_params
        Closed forms only: keep ``m1, m2, l1, l2, g`` as symbols (for LaTeX / inspection).
    simplify
        ``trigsimp`` the entries of ``M, C, G`` (n ≤ 2 only; never applied by default).
    budget_s
        Wall-clock budget [s]; :class:`DerivationTimeout` when exceeded.

    Returns
    -------
    SymbolicLinks
        With per-body mass-scale symbols ``s_b`` (set them to 1 for the nominal robot).
    """
    budget = _budget or _Budget(budget_s)
    t0 = time.perf_counter()
    kind, obj = _source_links(source)
    if kind == "pinocchio":
        if params is not None or symbolic_params:
            raise ValueError("params / symbolic_params apply to the closed-form backends only")
        n = int(obj.nv)
        n_bodies = int(obj.njoints) - 1
    else:
        n, n_bodies = 2, 2
        vals = dict(obj)
        if params is not None:
            unknown = set(params) - set(_LINK_PARAM_NAMES)
            if unknown:
                raise ValueError(f"params: unknown keys {sorted(unknown)}; valid: {_LINK_PARAM_NAMES}")
            vals.update(params)
    if simplify and n > 2:
        raise ValueError(f"simplify=True is only supported for n <= 2 (got n={n}); it does not scale")
    q, qd, qdd = _syms("q", n), _syms("qd", n), _syms("qdd", n)
    s = tuple(sp.Symbol(f"s_{b + 1}", positive=True) for b in range(n_bodies))
    link_syms: tuple = ()
    P = _Program()
    P.budget = budget
    if kind == "pinocchio":
        M, C, G = _pinocchio_links(P, obj, s, q, qd, budget)
        if simplify:
            M, C, G = (_letm(P, P.expand(m).applyfunc(sp.trigsimp)) for m in (M, C, G))
    else:
        if symbolic_params:
            link_syms = tuple(sp.Symbol(k, positive=(k != "g"), real=True) for k in _LINK_PARAM_NAMES)
            sym_vals = dict(zip(_LINK_PARAM_NAMES, link_syms))
        else:
            sym_vals = {k: _num(vals[k]) for k in _LINK_PARAM_NAMES}
        M, C, G = _closed_form_links(kind, sym_vals, s, q, qd)
        if simplify:
            M, C, G = (m.applyfunc(sp.trigsimp) for m in (M, C, G))
        M, C, G = (_letm(P, m) for m in (M, C, G))
    return SymbolicLinks(kind, n, n_bodies, q, qd, qdd, s, link_syms, P, M, C, G, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# Flatness map
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Symbols:
    """All symbols of a derivation, grouped as in :data:`ARG_ORDER`."""

    q: tuple
    qd: tuple
    qdd: tuple
    q3: tuple
    q4: tuple
    d1: tuple
    d1d: tuple
    d1dd: tuple
    d2: tuple
    K: tuple
    Kd: tuple
    Kdd: tuple
    J: tuple
    B: tuple
    s: tuple
    sd: tuple
    sdd: tuple
    K0: tuple
    J0: tuple
    s0: tuple
    link: tuple

    def groups(self) -> list[tuple]:
        return [getattr(self, name) for name in ARG_ORDER]


@dataclass(frozen=True)
class SymbolicForward:
    """Numeric values of the flatness map at one (or a batch of) jet(s); joints last.

    ``theta, dtheta, ddtheta`` motor position [rad] and rates, ``tau`` motor torque [N·m],
    ``gamma`` Γ [N·m], ``alpha = M⁻¹KJ⁻¹`` and ``alpha0 = M₀⁻¹K₀J₀⁻¹`` (n, n) [1/(kg·m²)],
    ``xi = q⁽⁴⁾ − α₀τ`` [rad/s⁴], ``mass_matrix`` the true ``M`` (n, n).
    """

    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    tau: np.ndarray
    gamma: np.ndarray
    alpha: np.ndarray
    alpha0: np.ndarray
    xi: np.ndarray
    mass_matrix: np.ndarray


def _rows(name: str, value: Any, rows: int, size: int, batch: int | None, allow_rates: bool = True) -> list:
    """Normalize a value / jet argument to ``rows`` arrays of shape (size,) or (N, size).

    Accepted: ``(size,)`` (a value; rates zero), ``(k, size)`` with ``k <= rows`` (jets, missing
    rows zero), ``(N, k, size)`` (a batch of jets, like :func:`flexjoint.flatness.forward`).
    """
    a = np.asarray(value, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim not in (2, 3) or a.shape[-1] != size or a.shape[-2] > rows or a.shape[-2] < 1:
        raise ValueError(
            f"{name} must have shape ({size},), (k, {size}) or (N, k, {size}) with k <= {rows} "
            f"(derivative form: row j is the j-th time derivative); got {np.shape(value)}"
        )
    if a.ndim == 3 and batch is not None and a.shape[0] != batch:
        raise ValueError(f"{name}: batch size {a.shape[0]} does not match the jets' {batch}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    out = [a[..., k, :] for k in range(a.shape[-2])]
    if not allow_rates and any(np.any(r != 0) for r in out[1:]):
        raise ValueError(
            f"{name} has non-zero rates but the map was derived with time_varying=False; "
            "derive(..., time_varying=True) to include the rate terms"
        )
    zero = np.zeros_like(out[0])
    return out + [zero] * (rows - len(out))


class FlatnessEvaluator:
    """Callable numeric flatness map built from a :class:`SymbolicFlatness` (lambdified once).

    ``evaluator(jets, d1_jets=None, d2=None, *, params=None, stiffness=None, motor_inertia=None,
    motor_damping=None, mass_scale=None, nominal=None)`` → :class:`SymbolicForward`, the same
    calling convention as ``flexjoint.flatness.forward(robot, jets, d1_jets, d2, params=...)``:

    * ``jets`` (5, n) or (N, 5, n): ``jets[k]`` the k-th derivative of ``q`` [rad or m, /s^k].
    * ``d1_jets`` (k ≤ 3, n) or (N, k, n): ``d1, ḋ1, d̈1`` [N·m, /s^k]; missing rows are zero.
    * ``d2`` (n,) or (N, n): motor-side disturbance [N·m].
    * ``params``: an object with ``K`` (3, n), ``J`` (3, n) or (n,), ``B`` (n,), ``s`` (3, n_bodies)
      (batched with a leading N allowed) -- e.g. ``flexjoint.flatness.FlatParameters`` --, or give
      them one by one: ``stiffness`` (n,) or jets (3, n) [N·m/rad, /s^k], ``motor_inertia`` (n,)
      [kg·m²], ``motor_damping`` (n,) [N·m·s/rad], ``mass_scale`` (n_bodies,) or jets
      (3, n_bodies). ``None``: the nominal values.
    * ``nominal``: mapping with ``stiffness``, ``motor_inertia``, ``mass_scale`` (values) for
      ``α₀, M₀``; default the derivation's nominal values and unit mass scale.

    Rates are accepted only by a map derived with ``time_varying=True``.
    """

    def __init__(self, flat: "SymbolicFlatness", fn: Callable[..., Any]) -> None:
        self._flat = flat
        self.function = fn  #: the raw lambdified function, arguments in :data:`ARG_ORDER`
        self.n = flat.n
        self.n_bodies = flat.n_bodies

    def _default(self, name: str, value: Any, default: Any) -> Any:
        if value is not None:
            return value
        if default is None:
            raise ValueError(
                f"{name} is required: the source has no nominal value (pass {name}=..., or give it "
                "to derive(), or derive from a flexjoint robot)"
            )
        return default

    def __call__(
        self,
        jets: Any,
        d1_jets: Any = None,
        d2: Any = None,
        *,
        params: Any = None,
        stiffness: Any = None,
        motor_inertia: Any = None,
        motor_damping: Any = None,
        mass_scale: Any = None,
        nominal: Mapping[str, Any] | None = None,
    ) -> SymbolicForward:
        n, nb, flat = self.n, self.n_bodies, self._flat
        tv = flat.time_varying
        jets = np.asarray(jets, dtype=float)
        if jets.ndim not in (2, 3) or jets.shape[-2:] != (5, n):
            raise ValueError(
                f"jets must have shape (5, {n}) or (N, 5, {n}) (jets[k] = k-th derivative of q); got {jets.shape}"
            )
        if not np.all(np.isfinite(jets)):
            raise ValueError("jets must be finite")
        batch = jets.shape[0] if jets.ndim == 3 else None
        q = _rows("jets", jets, 5, n, batch)
        d1 = _rows("d1_jets", np.zeros(n) if d1_jets is None else d1_jets, 3, n, batch)
        d2v = np.zeros(n) if d2 is None else np.asarray(d2, dtype=float)
        if d2v.shape[-1:] != (n,) or d2v.ndim > 2 or not np.all(np.isfinite(d2v)):
            raise ValueError(f"d2 must be finite with shape ({n},) or (N, {n}); got {np.shape(d2)}")
        if params is not None:
            if any(v is not None for v in (stiffness, motor_inertia, motor_damping, mass_scale)):
                raise ValueError("give either params or stiffness/motor_inertia/motor_damping/mass_scale, not both")
            stiffness, motor_inertia, motor_damping, mass_scale = params.K, params.J, params.B, params.s
        nominal = dict(nominal or {})
        unknown = set(nominal) - {"stiffness", "motor_inertia", "mass_scale"}
        if unknown:
            raise ValueError(f"nominal: unknown keys {sorted(unknown)}; valid: stiffness, motor_inertia, mass_scale")
        # nominal: given, else the derivation's, else (a bare model or kind) the true values given
        K_first = None if stiffness is None else _rows("stiffness", stiffness, 3, n, batch, True)[0]
        K0 = _rows("nominal stiffness", self._default(
            "stiffness", nominal.get("stiffness"),
            flat.nominal["K"] if flat.nominal["K"] is not None else K_first), 1, n, batch)[0]
        J0 = _rows("nominal motor_inertia", self._default(
            "motor_inertia", nominal.get("motor_inertia"),
            flat.nominal["J"] if flat.nominal["J"] is not None else motor_inertia), 1, n, batch)[0]
        s0 = _rows("nominal mass_scale", nominal.get("mass_scale", np.ones(nb)), 1, nb, batch)[0]
        K = _rows("stiffness", K0 if stiffness is None else stiffness, 3, n, batch, tv)
        J = _rows("motor_inertia", J0 if motor_inertia is None else motor_inertia, 3, n, batch)[0]
        B = _rows("motor_damping", self._default("motor_damping", motor_damping, flat.nominal["B"]), 1, n, batch)[0]
        s = _rows("mass_scale", s0 if mass_scale is None else mass_scale, 3, nb, batch, tv)
        link = np.asarray(flat.nominal["link"], dtype=float)

        def T(a: np.ndarray) -> np.ndarray:  # joints first for lambdify's unpacking
            return np.moveaxis(np.asarray(a, dtype=float), -1, 0)

        args = [T(x) for x in q] + [T(x) for x in d1] + [T(d2v)]
        args += [T(K[0]), T(K[1]), T(K[2]), T(J), T(B), T(s[0]), T(s[1]), T(s[2]), T(K0), T(J0), T(s0), link]
        out = self.function(*args)
        shape = (batch,) if batch is not None else ()
        vals = [np.broadcast_to(np.asarray(v, dtype=float), shape) for v in out]
        vec = [np.stack(vals[k * n:(k + 1) * n], axis=-1) for k in range(5)]
        Mt = np.stack(vals[5 * n:5 * n + n * n], axis=-1).reshape(shape + (n, n))
        M0 = np.stack(vals[5 * n + n * n:], axis=-1).reshape(shape + (n, n))
        eye = np.eye(n)
        alpha = np.linalg.solve(Mt, np.broadcast_to(K[0] / J, shape + (n,))[..., None] * eye)
        alpha0 = np.linalg.solve(M0, np.broadcast_to(K0 / J0, shape + (n,))[..., None] * eye)
        xi = q[4] - np.einsum("...ij,...j->...i", alpha0, vec[3])
        return SymbolicForward(*vec, alpha=alpha, alpha0=alpha0, xi=xi, mass_matrix=Mt)


class SymbolicFlatness:
    r"""The flatness map (eq. 3, Appendix) of one robot, symbolically.

    SymPy (n, 1) matrices (unless noted) in the plain symbols of :attr:`symbols` (grouped as
    :data:`ARG_ORDER`), expanded from the compact program on first access:

    ``theta`` θ = q + K⁻¹N, ``dtheta`` θ̇, ``ddtheta`` θ̈, ``tau`` τ = Jθ̈ + Bθ̇ + K(θ − q) − d2,
    ``gamma`` Γ = τ − J K⁻¹ M q⁽⁴⁾ (free of ``q4``), ``N`` = M q̈ + C q̇ + G − d1, ``dN`` = Ṅ,
    ``ddN`` = N̈; ``alpha`` (n, n) = M⁻¹ K J⁻¹, ``alpha0`` = M₀⁻¹ K₀ J₀⁻¹ and ``xi`` = q⁽⁴⁾ − α₀τ
    (symbolic inverses, n ≤ 4 only). The same names with a ``w`` suffix (``thetaw``, ...) are the
    compact forms in the auxiliaries of :attr:`program` (``links.program``).

    ``links`` the :class:`SymbolicLinks`; ``time_varying``; ``nominal`` the evaluation defaults;
    ``timings`` wall seconds per stage (``links``, ``flatness``; after :meth:`numeric` ``lambdify``;
    after :meth:`operation_count` ``count_ops``).
    """

    _EXPANDABLE = ("N", "dN", "ddN", "theta", "dtheta", "ddtheta", "tau", "gamma")

    def __init__(self, links: SymbolicLinks, time_varying: bool, symbols: _Symbols, nominal: dict) -> None:
        self.links = links
        self.program = links.program
        self.time_varying = time_varying
        self.symbols = symbols
        self.nominal = nominal
        self.timings: dict = {}
        self._cache: dict = {}
        self._chain = self._make_chain()

    @property
    def n(self) -> int:
        return self.links.n

    @property
    def n_bodies(self) -> int:
        return self.links.n_bodies

    def __getattr__(self, name: str) -> Any:
        if name in SymbolicFlatness._EXPANDABLE:
            cache = self.__dict__["_cache"]
            if name not in cache:
                cache[name] = self.program.expand(self.__dict__[name + "w"])
            return cache[name]
        raise AttributeError(name)

    def __repr__(self) -> str:
        return (f"SymbolicFlatness(kind={self.links.kind!r}, n={self.n}, time_varying={self.time_varying}, "
                f"aux={len(self.program.defs)})")

    # -- chain rule ----------------------------------------------------------------------------

    def _make_chain(self) -> dict:
        S = self.symbols
        ch: dict = {}
        for a, b, c, d, e in zip(S.q, S.qd, S.qdd, S.q3, S.q4):
            ch.update({a: b, b: c, c: d, d: e, e: None})
        for a, b, c in zip(S.d1, S.d1d, S.d1dd):
            ch.update({a: b, b: c, c: None})
        if self.time_varying:
            for a, b, c in zip(S.K, S.Kd, S.Kdd):
                ch.update({a: b, b: c, c: None})
            for a, b, c in zip(S.s, S.sd, S.sdd):
                ch.update({a: b, b: c, c: None})
        return ch

    def chain(self) -> dict:
        """The jet chain used for ``d/dt``: symbol → its time derivative (``None`` at the top)."""
        return dict(self._chain)

    def dt(self, expr: Any) -> Any:
        """Total time derivative of an (expanded) SymPy expression or matrix along the trajectory."""
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(lambda e: _dt(e, self._chain))
        return _dt(sp.sympify(expr), self._chain)

    def _dtw(self, A: sp.Matrix) -> sp.Matrix:
        """Time derivative of a compact (auxiliary) matrix, in the program."""
        return A.applyfunc(lambda e: self.program.let(self.program.time_derivative(e, self._chain)))

    # -- derived matrices ------------------------------------------------------------------------

    def _Kinv_jets(self) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
        S = self.symbols
        P0 = sp.diag(*[1 / k for k in S.K])
        if not self.time_varying:
            return P0, sp.zeros(self.n, self.n), sp.zeros(self.n, self.n)
        P1 = sp.diag(*[-kd / k**2 for k, kd in zip(S.K, S.Kd)])
        P2 = sp.diag(*[2 * kd**2 / k**3 - kdd / k**2 for k, kd, kdd in zip(S.K, S.Kd, S.Kdd)])
        return P0, P1, P2

    def _check_small(self, what: str) -> None:
        if self.n > 4:
            raise ValueError(
                f"symbolic {what} needs an n×n symbolic inverse; refused for n={self.n} > 4. "
                "Use .numeric() (it solves with the lambdified M)"
            )

    @property
    def alpha(self) -> sp.Matrix:
        """α = M⁻¹ K J⁻¹ (eq. 4), (n, n); symbolic inverse, n ≤ 4."""
        if "alpha" not in self._cache:
            self._check_small("alpha")
            S = self.symbols
            Minv = self.links.Mw.inv(method="LU")
            self._cache["alpha"] = self.program.expand(Minv * sp.diag(*[k / j for k, j in zip(S.K, S.J)]))
        return self._cache["alpha"]

    @property
    def alpha0(self) -> sp.Matrix:
        """α₀ = M₀⁻¹ K₀ J₀⁻¹ with the nominal parameters (symbols ``K0, J0, s0``), n ≤ 4."""
        if "alpha0" not in self._cache:
            self._check_small("alpha0")
            S = self.symbols
            M0 = self.links.M.xreplace(dict(zip(S.s, S.s0)))
            self._cache["alpha0"] = M0.inv(method="LU") * sp.diag(*[k / j for k, j in zip(S.K0, S.J0)])
        return self._cache["alpha0"]

    @property
    def xi(self) -> sp.Matrix:
        """ξ = q⁽⁴⁾ − α₀ τ (eq. 4), τ the true plant's torque; = −α₀Γ when true = nominal, d = 0."""
        if "xi" not in self._cache:
            self._cache["xi"] = sp.Matrix(self.symbols.q4) - self.alpha0 * self.tau
        return self._cache["xi"]

    def appendix(self, *, expand: bool = True) -> dict:
        """The Appendix form ``τ = A4 q⁽⁴⁾ + A3 q⃛ + A2 q̈ + A1 q̇ + A0`` (module docstring).

        Returns ``{4: A4, 3: A3, 2: A2, 1: A1, 0: A0}`` (``A4..A1`` (n, n), ``A0`` (n, 1)), from
        ``Ṁ, M̈, Ċ, C̈, Ġ, G̈`` (total time derivatives; with ``time_varying=True`` they include the
        ``ṡ, s̈`` terms, and the ``K̇, K̈`` terms are added). ``expand=False``: compact forms in the
        program's auxiliaries.
        """
        if "appendix_w" not in self._cache:
            L, S = self.links, self.symbols
            n = self.n
            M, C, G = L.Mw, L.Cw, L.Gw
            dM, dC, dG = self._dtw(M), self._dtw(C), self._dtw(G)
            ddM, ddC, ddG = self._dtw(dM), self._dtw(dC), self._dtw(dG)
            P0, P1, P2 = self._Kinv_jets()
            Jm, Bm, I = sp.diag(*S.J), sp.diag(*S.B), sp.eye(n)
            d1, d1d, d1dd, d2 = (sp.Matrix(v) for v in (S.d1, S.d1d, S.d1dd, S.d2))
            A4 = Jm * P0 * M
            A3 = P0 * (Jm * (2 * dM + C) + Bm * M) + 2 * Jm * P1 * M
            A2 = (Jm + M + P0 * (Jm * (ddM + 2 * dC) + Bm * (dM + C))
                  + 2 * Jm * P1 * (dM + C) + (Jm * P2 + Bm * P1) * M)
            A1 = Bm + C + P0 * (Jm * ddC + Bm * dC) + 2 * Jm * P1 * dC + (Jm * P2 + Bm * P1) * C
            A0 = (Jm * P0 * (ddG - d1dd) + (Bm * P0 + 2 * Jm * P1) * (dG - d1d)
                  + (I + Jm * P2 + Bm * P1) * (G - d1) - d2)
            self._cache["appendix_w"] = {4: A4, 3: A3, 2: A2, 1: A1, 0: A0}
        Aw = self._cache["appendix_w"]
        if not expand:
            return dict(Aw)
        if "appendix" not in self._cache:
            self._cache["appendix"] = {k: self.program.expand(v) for k, v in Aw.items()}
        return dict(self._cache["appendix"])

    # -- presentation ----------------------------------------------------------------------------

    def latex_names(self) -> dict:
        """``symbol_names`` for ``sympy.latex``: ``qd_1`` → ``\\dot{q}_{1}``, ``q4_1`` → ``q^{(4)}_{1}``…"""
        S = self.symbols
        names: dict = {}
        fmt = {
            "q": "q_{%d}", "qd": r"\dot{q}_{%d}", "qdd": r"\ddot{q}_{%d}", "q3": r"\dddot{q}_{%d}",
            "q4": r"q^{(4)}_{%d}", "d1": r"d_{1,%d}", "d1d": r"\dot{d}_{1,%d}", "d1dd": r"\ddot{d}_{1,%d}",
            "d2": r"d_{2,%d}", "K": "K_{%d}", "Kd": r"\dot{K}_{%d}", "Kdd": r"\ddot{K}_{%d}",
            "J": "J_{%d}", "B": "B_{%d}", "s": "s_{%d}", "sd": r"\dot{s}_{%d}", "sdd": r"\ddot{s}_{%d}",
            "K0": "K_{0,%d}", "J0": "J_{0,%d}", "s0": "s_{0,%d}",
        }
        for name, pattern in fmt.items():
            for i, sym in enumerate(getattr(S, name)):
                names[sym] = pattern % (i + 1)
        return names

    def latex(self, *, simplify: bool | str | None = None, nominal_mass: bool = True) -> str:
        r"""LaTeX of the Appendix coefficients ``A4`` (of q⁽⁴⁾), ``A3`` (q⃛), ``A2`` (q̈), ``A1`` (q̇), ``A0``.

        ``simplify``: ``True`` (default for n ≤ 2) ``expand`` + ``factor_terms`` each entry (cheap);
        ``"trig"`` also ``trigsimp`` (slow: seconds to a minute for the two-link); ``False`` raw.
        Only for n ≤ 2 unless ``False``. ``nominal_mass`` sets the mass scales ``s_b = 1``
        (constant-parameter maps only).
        """
        simplify = (self.n <= 2) if simplify is None else simplify
        if simplify not in (True, False, "trig"):
            raise ValueError(f"simplify must be True, False or 'trig'; got {simplify!r}")
        if simplify and self.n > 2:
            raise ValueError("latex(simplify=...) is only supported for n <= 2; use simplify=False")
        A = self.appendix()
        rep = {s: 1 for s in self.symbols.s} if (nominal_mass and not self.time_varying) else {}
        names = self.latex_names()
        labels = {4: r"q^{(4)}", 3: r"\dddot{q}", 2: r"\ddot{q}", 1: r"\dot{q}"}

        def tidy(e: sp.Expr) -> sp.Expr:
            e = sp.expand(e)
            if simplify == "trig":
                e = sp.trigsimp(e)
            return sp.factor_terms(e)

        lines = []
        for k in (4, 3, 2, 1, 0):
            Ak = A[k].xreplace(rep)
            if simplify:
                Ak = Ak.applyfunc(tidy)
            body = sp.latex(Ak, symbol_names=names)
            what = ("A_{%d}" % k) + (r"\ (\text{coefficient of } %s)" % labels[k] if k else r"\ (\text{rest})")
            lines.append(f"{what} &= {body}")
        return "\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}"

    def to_time_functions(self, expr: Any, t: sp.Symbol | None = None) -> Any:
        """Replace the jet symbols by ``q_i(t)`` and its ``Derivative``\\ s (and ``d1_i(t)``,
        ``K_i(t)``, ``s_b(t)`` when time-varying) in an expanded expression or matrix."""
        t = t if t is not None else sp.Symbol("t", real=True)
        S = self.symbols
        rep: dict = {}

        def put(syms_by_order: Sequence[tuple], stem: str) -> None:
            for i in range(len(syms_by_order[0])):
                f = sp.Function(f"{stem}_{i + 1}", real=True)(t)
                for k, group in enumerate(syms_by_order):
                    rep[group[i]] = f if k == 0 else sp.Derivative(f, (t, k))

        put([S.q, S.qd, S.qdd, S.q3, S.q4], "q")
        put([S.d1, S.d1d, S.d1dd], "d1")
        if self.time_varying:
            put([S.K, S.Kd, S.Kdd], "K")
            put([S.s, S.sd, S.sdd], "s")
        return expr.xreplace(rep)

    # -- numeric ---------------------------------------------------------------------------------

    def _outputs(self) -> list:
        out: list = []
        for name in ("thetaw", "dthetaw", "ddthetaw", "tauw", "gammaw"):
            out += list(self.__dict__[name])
        out += list(self.links.Mw) + list(self._M0w())
        return out

    def _M0w(self) -> sp.Matrix:
        """``M`` at ``s = s0`` (the mass scales enter only at the last sum, linearly)."""
        if "M0w" not in self._cache:
            S, P = self.symbols, self.program
            rep = dict(zip(S.s, S.s0))
            self._cache["M0w"] = self.links.Mw.applyfunc(lambda w: P.let(P.defs[w].xreplace(rep)) if w in P.defs else w.xreplace(rep))
        return self._cache["M0w"]

    def compile(self, exprs: Sequence[Any]) -> Callable[..., list]:
        """Lambdify further (compact or expanded) expressions of this derivation, e.g. the entries
        of ``appendix(expand=False)``, with the groups of :data:`ARG_ORDER` as arguments."""
        outs = [sp.sympify(e) for e in exprs]
        cses = self._program_for(outs)
        return sp.lambdify(self.symbols.groups(), outs, modules="numpy", cse=lambda _e: (cses, outs))

    def _program_for(self, outs: list) -> list:
        return [(w, self.program.defs[w]) for w in self.program.closure(outs)]

    def _cse(self) -> tuple[list, list]:
        """The program the map needs plus ``sympy.cse`` over it (once, cached): assignments in
        dependency order and the reduced outputs."""
        if "cse" not in self._cache:
            t0 = time.perf_counter()
            outs = self._outputs()
            prog = self._program_for(outs)
            exprs = [e for _, e in prog] + outs
            reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"), order="none")
            assigns = list(reps) + [(w, e) for (w, _), e in zip(prog, reduced[:len(prog)])]
            self._cache["cse"] = (_topological(assigns), list(reduced[len(prog):]))
            self.timings["cse"] = time.perf_counter() - t0
        return self._cache["cse"]

    def operation_count(self) -> int:
        """``sympy.count_ops`` of what the lambdified map evaluates: the program's assignments it
        needs after ``sympy.cse``, plus the outputs."""
        if "ops" not in self._cache:
            assigns, outs = self._cse()
            t0 = time.perf_counter()
            self._cache["ops"] = int(sum(sp.count_ops(e) for _, e in assigns) + sum(sp.count_ops(e) for e in outs))
            self.timings["count_ops"] = time.perf_counter() - t0
        return self._cache["ops"]

    def lambdify(self) -> Callable[..., Any]:
        """The raw NumPy function ``f(*groups)``, groups in :data:`ARG_ORDER`, returning the flat
        tuple :data:`OUTPUT_ORDER`. Lambdified once (cached); its common subexpressions are the
        program's auxiliaries further reduced by ``sympy.cse`` (passed to ``sympy.lambdify`` as
        ``cse=``, computed once and shared with :meth:`operation_count`)."""
        if "fn" not in self._cache:
            assigns, outs = self._cse()
            t0 = time.perf_counter()
            fn = sp.lambdify(self.symbols.groups(), outs, modules="numpy", cse=lambda _e: (assigns, outs))
            self.timings["lambdify"] = time.perf_counter() - t0
            self._cache["fn"] = fn
        return self._cache["fn"]

    def numeric(self) -> FlatnessEvaluator:
        """A :class:`FlatnessEvaluator` (lambdified once)."""
        if "evaluator" not in self._cache:
            self._cache["evaluator"] = FlatnessEvaluator(self, self.lambdify())
        return self._cache["evaluator"]

    def evaluate(self, jets: Any, d1_jets: Any = None, d2: Any = None, **params: Any) -> SymbolicForward:
        """Shorthand for ``self.numeric()(jets, d1_jets, d2, **params)``."""
        return self.numeric()(jets, d1_jets, d2, **params)


def _robot_params(source: Any, n: int) -> dict:
    out = {}
    for key in ("K", "J", "B"):
        v = getattr(source, key, None)
        out[key] = None if v is None else np.asarray(v, dtype=float).reshape(n)
    return out


def derive(
    source: Any,
    *,
    time_varying: bool = False,
    simplify: bool = False,
    stiffness: Any = None,
    motor_inertia: Any = None,
    motor_damping: Any = None,
    params: Mapping[str, float] | None = None,
    symbolic_params: bool = False,
    budget_s: float | None = None,
) -> SymbolicFlatness:
    r"""Derive the flatness map (eq. 3 / Appendix) of a flexible-joint robot symbolically.

    Parameters
    ----------
    source
        A flexjoint robot (``flexjoint.load(...)``: its link side, and its ``K, J, B`` as the
        nominal values), its ``.links``, a ``pinocchio.Model``, or ``"paper-printed"`` /
        ``"two-link-physical"`` (Table 1 link parameters unless ``params``).
    time_varying
        Carry the rates of ``K`` [N·m/rad] and of the per-body mass scale ``s`` (``Kd, Kdd, sd,
        sdd``): exact ``θ̇, θ̈, τ`` for ``K(t), J(t), s(t)``. ``False``: constants (the Appendix).
    simplify
        ``trigsimp`` ``M, C, G`` before differentiating (n ≤ 2 only). Off by default.
    stiffness, motor_inertia, motor_damping
        Nominal ``K`` [N·m/rad], ``J`` [kg·m²], ``B`` [N·m·s/rad], shape (n,), overriding the
        robot's (the evaluation defaults; required at evaluation when ``source`` has none). The
        expressions keep ``K, J, B`` as symbols either way.
    params, symbolic_params
        Closed forms only: link parameters override / keep ``m1, m2, l1, l2, g`` symbolic.
    budget_s
        Wall-clock budget [s] for the derivation; :class:`DerivationTimeout` when exceeded.

    Returns
    -------
    SymbolicFlatness
    """
    budget = _Budget(budget_s)
    links = link_dynamics(source, params=params, symbolic_params=symbolic_params, simplify=simplify,
                          _budget=budget)
    t0 = time.perf_counter()
    n, nb = links.n, links.n_bodies
    S = _Symbols(
        q=links.q, qd=links.qd, qdd=links.qdd, q3=_syms("q3", n), q4=_syms("q4", n),
        d1=_syms("d1", n), d1d=_syms("d1d", n), d1dd=_syms("d1dd", n), d2=_syms("d2", n),
        K=tuple(sp.Symbol(f"K_{i + 1}", positive=True) for i in range(n)),
        Kd=_syms("Kd", n), Kdd=_syms("Kdd", n),
        J=tuple(sp.Symbol(f"J_{i + 1}", positive=True) for i in range(n)),
        B=_syms("B", n),
        s=links.s, sd=_syms("sd", nb), sdd=_syms("sdd", nb),
        K0=tuple(sp.Symbol(f"K0_{i + 1}", positive=True) for i in range(n)),
        J0=tuple(sp.Symbol(f"J0_{i + 1}", positive=True) for i in range(n)),
        s0=tuple(sp.Symbol(f"s0_{b + 1}", positive=True) for b in range(nb)),
        link=links.link_params,
    )
    nominal: dict = {"K": None, "J": None, "B": None}
    if not isinstance(source, str) and hasattr(source, "links"):
        nominal.update(_robot_params(source, n))
    for key, arg, val in (("K", "stiffness", stiffness), ("J", "motor_inertia", motor_inertia),
                          ("B", "motor_damping", motor_damping)):
        if val is not None:
            a = np.asarray(val, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{arg} must be a finite ({n},) array; got shape {a.shape}")
            nominal[key] = a
    nominal["link"] = []
    if links.kind != "pinocchio" and symbolic_params:
        _, vals = _source_links(source)
        vals.update(params or {})
        nominal["link"] = [float(vals[k]) for k in _LINK_PARAM_NAMES]

    flat = SymbolicFlatness(links, time_varying, S, nominal)
    P, ch = links.program, flat._chain
    skip_q3 = frozenset(S.q3)
    N = sp.zeros(n, 1)
    dN = sp.zeros(n, 1)
    ddN0 = sp.zeros(n, 1)
    Mw, Cw, Gw = links.Mw, links.Cw, links.Gw
    for i in range(n):
        N[i] = P.let(sp.Add(*[Mw[i, j] * S.qdd[j] + Cw[i, j] * S.qd[j] for j in range(n)]) + Gw[i] - S.d1[i])
    for i in range(n):
        dN[i] = P.let(P.time_derivative(N[i], ch))
        budget.check("dN/dt")
    for i in range(n):
        # Ṅ is linear in q⃛ with coefficient M, so N̈ = D₀(Ṅ) + M q⁽⁴⁾ with D₀ skipping q⃛.
        ddN0[i] = P.let(P.time_derivative(dN[i], ch, skip_q3))
        budget.check("d²N/dt²")
    Mq4 = Mw * sp.Matrix(S.q4)
    P0, P1, P2 = flat._Kinv_jets()
    q, qd, qdd = (sp.Matrix(v) for v in (S.q, S.qd, S.qdd))
    Jm, Bm = sp.diag(*S.J), sp.diag(*S.B)
    theta = q + P0 * N
    dtheta = _letm(P, qd + P0 * dN + P1 * N)
    ddtheta0 = _letm(P, qdd + P0 * ddN0 + 2 * P1 * dN + P2 * N)
    # τ = J θ̈ + B θ̇ + K(θ − q) − d2, and K(θ − q) = N exactly
    gamma = _letm(P, Jm * ddtheta0 + Bm * dtheta + N - sp.Matrix(S.d2))
    flat.Nw, flat.dNw, flat.ddNw = N, dN, ddN0 + Mq4
    flat.thetaw, flat.dthetaw = theta, dtheta
    flat.ddthetaw = ddtheta0 + P0 * Mq4
    flat.gammaw = gamma
    flat.tauw = gamma + Jm * P0 * Mq4
    flat.timings.update(links=links.seconds, flatness=time.perf_counter() - t0)
    return flat


def appendix_latex(kind: str = "paper-printed", *, time_varying: bool = False, simplify: bool | str = True) -> str:
    """LaTeX of a built-in two-link's Appendix map (coefficients of q⁽⁴⁾, q⃛, q̈, q̇ and the rest),
    with ``m1, m2, l1, l2, g, K_i, J_i, B_i`` (and their rates if ``time_varying``) symbolic;
    ``simplify`` as in :meth:`SymbolicFlatness.latex`."""
    if kind not in _CLOSED_FORMS:
        raise ValueError(f"kind must be one of {_CLOSED_FORMS}; got {kind!r}")
    flat = derive(kind, time_varying=time_varying, symbolic_params=True)
    return flat.latex(simplify=simplify)
