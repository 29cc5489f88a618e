"""The symbolic flatness map (eq. 3, 4 and the Appendix) of one robot: :class:`SymbolicFlatness`.

:func:`derive` turns a source (a flexjoint robot, its link side, a Pinocchio model or a closed-form
kind) into a :class:`SymbolicFlatness`, which builds the whole map in its constructor: the jets of
the flat output ``q`` and of ``d1``, ``K``, ``s`` as plain symbols, ``N = M q̈ + C q̇ + G − d1``
and its two time derivatives pushed through the program, then ``θ, θ̇, θ̈, τ, Γ`` (the package
docstring gives the formulas and the printed-model errata).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from ..links import CLOSED_FORM_KINDS as _CLOSED_FORMS
from .evaluate import (
    ARG_ORDER,
    FlatnessEvaluator,
    SymbolicForward,
    appendix_latex_lines,
    cse_assignments,
    lambdify_program,
    latex_names,
    program_assignments,
)
from .links import LINK_PARAM_NAMES, SymbolicLinks, link_dynamics, source_links
from .program import Budget, let_matrix, symbols_of, total_time_derivative

__all__ = ["SymbolicFlatness", "derive", "appendix_latex"]

@dataclass(frozen=True)
class _Symbols:
    """All symbols of a derivation, grouped as in :data:`~.evaluate.ARG_ORDER`."""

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

    @classmethod
    def for_links(cls, links: SymbolicLinks) -> "_Symbols":
        """The link side's ``q, qd, qdd, s, link`` plus fresh symbols for everything else."""
        n, nb = links.n, links.n_bodies

        def positive(stem: str, count: int) -> tuple:
            return tuple(sp.Symbol(f"{stem}_{i + 1}", positive=True) for i in range(count))

        return cls(
            q=links.q, qd=links.qd, qdd=links.qdd, q3=symbols_of("q3", n), q4=symbols_of("q4", n),
            d1=symbols_of("d1", n), d1d=symbols_of("d1d", n), d1dd=symbols_of("d1dd", n), d2=symbols_of("d2", n),
            K=positive("K", n), Kd=symbols_of("Kd", n), Kdd=symbols_of("Kdd", n),
            J=positive("J", n), B=symbols_of("B", n),
            s=links.s, sd=symbols_of("sd", nb), sdd=symbols_of("sdd", nb),
            K0=positive("K0", n), J0=positive("J0", n), s0=positive("s0", nb),
            link=links.link_params,
        )

    def groups(self) -> list[tuple]:
        return [getattr(self, name) for name in ARG_ORDER]


class _Expansion:
    """The full SymPy expansion of the compact attribute ``<name>w`` of a :class:`SymbolicFlatness`
    (``theta`` from ``thetaw``), built on first access and cached; read-only."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc + " Expanded from the compact form on first access."
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            return self
        return obj._expanded(self.name)

    def __set__(self, obj: Any, value: Any) -> None:
        raise AttributeError(f"{self.name} is derived from {self.name}w; it cannot be set")


class SymbolicFlatness:
    r"""The flatness map (eq. 3, Appendix) of one robot, symbolically; built by the constructor.

    Parameters
    ----------
    links
        The symbolic link side (:func:`~.links.link_dynamics`); its program receives the map.
    time_varying
        Carry the rates of ``K`` and of the mass scales ``s`` (exact ``θ̇, θ̈, τ`` for ``K(t)``,
        ``s(t)``); ``False``: constant parameters (the Appendix).
    nominal
        Evaluation defaults ``{"K", "J", "B": (n,) array or None, "link": list of floats}``.
    budget
        Wall-clock budget shared with the link-side derivation.

    Attributes
    ----------
    links, program, time_varying, symbols, nominal
        As given (``program`` is ``links.program``; ``symbols`` the groups of ``ARG_ORDER``).
    Nw, dNw, ddNw, thetaw, dthetaw, ddthetaw, tauw, gammaw
        The compact (n, 1) forms in the program's auxiliaries of ``N = M q̈ + C q̇ + G − d1``,
        ``Ṅ``, ``N̈``, ``θ = q + K⁻¹N``, ``θ̇``, ``θ̈``, ``τ = Jθ̈ + Bθ̇ + K(θ − q) − d2`` and
        ``Γ = τ − J K⁻¹ M q⁽⁴⁾`` (free of ``q4``). The same names without ``w`` (``theta``, ...)
        are their full expansions, built on first access.
    timings
        Wall seconds per stage (``links``, ``flatness``; after :meth:`numeric` ``cse`` and
        ``lambdify``; after :meth:`operation_count` ``count_ops``).

    ``alpha`` (n, n) = M⁻¹ K J⁻¹, ``alpha0`` = M₀⁻¹ K₀ J₀⁻¹ and ``xi`` = q⁽⁴⁾ − α₀τ are symbolic
    inverses, n ≤ 4 only.
    """

    def __init__(self, links: SymbolicLinks, *, time_varying: bool, nominal: dict,
                 budget: Budget | None = None) -> None:
        t0 = time.perf_counter()
        self.links = links
        self.program = links.program
        self.time_varying = time_varying
        self.symbols = _Symbols.for_links(links)
        self.nominal = nominal
        self.timings: dict = {}
        self._cache: dict = {}
        self._chain = self._make_chain()
        budget = budget or Budget(None)
        self.Nw, self.dNw, ddN0 = self._n_jets(budget)
        self._build_map(ddN0)
        self.timings.update(links=links.seconds, flatness=time.perf_counter() - t0)

    def _n_jets(self, budget: Budget) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
        """``N``, ``Ṅ`` and ``N̈`` without its ``M q⁽⁴⁾`` term (compact, in the program)."""
        n, S, P, ch = self.n, self.symbols, self.program, self._chain
        Mw, Cw, Gw = self.links.Mw, self.links.Cw, self.links.Gw
        N, dN, ddN0 = sp.zeros(n, 1), sp.zeros(n, 1), sp.zeros(n, 1)
        for i in range(n):
            N[i] = P.let(sp.Add(*[Mw[i, j] * S.qdd[j] + Cw[i, j] * S.qd[j] for j in range(n)]) + Gw[i] - S.d1[i])
        for i in range(n):
            dN[i] = P.let(P.time_derivative(N[i], ch))
            budget.check("dN/dt")
        skip_q3 = frozenset(S.q3)
        for i in range(n):
            # Ṅ is linear in q⃛ with coefficient M, so N̈ = D₀(Ṅ) + M q⁽⁴⁾ with D₀ skipping q⃛.
            ddN0[i] = P.let(P.time_derivative(dN[i], ch, skip_q3))
            budget.check("d²N/dt²")
        return N, dN, ddN0

    def _build_map(self, ddN0: sp.Matrix) -> None:
        """``θ, θ̇, θ̈, τ, Γ`` and ``N̈`` from ``N, Ṅ`` and ``N̈ − M q⁽⁴⁾`` (eq. 3)."""
        S, P, N, dN = self.symbols, self.program, self.Nw, self.dNw
        Mq4 = self.links.Mw * sp.Matrix(S.q4)
        P0, P1, P2 = self._Kinv_jets()
        q, qd, qdd = (sp.Matrix(v) for v in (S.q, S.qd, S.qdd))
        Jm, Bm = sp.diag(*S.J), sp.diag(*S.B)
        dtheta = let_matrix(P, qd + P0 * dN + P1 * N)
        ddtheta0 = let_matrix(P, qdd + P0 * ddN0 + 2 * P1 * dN + P2 * N)
        # τ = J θ̈ + B θ̇ + K(θ − q) − d2, and K(θ − q) = N exactly
        gamma = let_matrix(P, Jm * ddtheta0 + Bm * dtheta + N - sp.Matrix(S.d2))
        self.ddNw = ddN0 + Mq4
        self.thetaw = q + P0 * N
        self.dthetaw = dtheta
        self.ddthetaw = ddtheta0 + P0 * Mq4
        self.gammaw = gamma
        self.tauw = gamma + Jm * P0 * Mq4

    @property
    def n(self) -> int:
        return self.links.n

    @property
    def n_bodies(self) -> int:
        return self.links.n_bodies

    # -- full expansions -------------------------------------------------------------------------

    def _expanded(self, name: str) -> sp.Matrix:
        if name not in self._cache:
            self._cache[name] = self.program.expand(getattr(self, name + "w"))
        return self._cache[name]

    N = _Expansion("``N = M q̈ + C q̇ + G − d1`` (n, 1).")
    dN = _Expansion("``Ṅ`` (n, 1).")
    ddN = _Expansion("``N̈`` (n, 1).")
    theta = _Expansion("Motor position ``θ = q + K⁻¹N`` [rad] (n, 1).")
    dtheta = _Expansion("``θ̇`` (n, 1).")
    ddtheta = _Expansion("``θ̈`` (n, 1).")
    tau = _Expansion("Motor torque ``τ = Jθ̈ + Bθ̇ + K(θ − q) − d2`` [N·m] (n, 1).")
    gamma = _Expansion("``Γ = τ − J K⁻¹ M q⁽⁴⁾`` [N·m] (n, 1), free of ``q4``.")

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
            return expr.applyfunc(lambda e: total_time_derivative(e, self._chain))
        return total_time_derivative(sp.sympify(expr), self._chain)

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
        """``symbol_names`` for ``sympy.latex`` (:func:`~.evaluate.latex_names`)."""
        return latex_names(self.symbols)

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
        rep = {s: 1 for s in self.symbols.s} if (nominal_mass and not self.time_varying) else {}
        A = {k: Ak.xreplace(rep) for k, Ak in self.appendix().items()}
        return appendix_latex_lines(A, self.latex_names(), simplify)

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
        """The lambdified map's outputs (:data:`~.evaluate.OUTPUT_ORDER`), compact."""
        out: list = []
        for part in (self.thetaw, self.dthetaw, self.ddthetaw, self.tauw, self.gammaw):
            out += list(part)
        out += list(self.links.Mw) + list(self._M0w())
        return out

    def _M0w(self) -> sp.Matrix:
        """``M`` at ``s = s0`` (the mass scales enter only at the last sum, linearly)."""
        if "M0w" not in self._cache:
            S, P = self.symbols, self.program
            rep = dict(zip(S.s, S.s0))
            self._cache["M0w"] = self.links.Mw.applyfunc(
                lambda w: P.let(P.defs[w].xreplace(rep)) if w in P.defs else w.xreplace(rep))
        return self._cache["M0w"]

    def compile(self, exprs: Sequence[Any]) -> Callable[..., list]:
        """Lambdify further (compact or expanded) expressions of this derivation, e.g. the entries
        of ``appendix(expand=False)``, with the groups of :data:`~.evaluate.ARG_ORDER` as arguments."""
        outs = [sp.sympify(e) for e in exprs]
        return lambdify_program(self.symbols.groups(), program_assignments(self.program, outs), outs)

    def _cse(self) -> tuple[list, list]:
        """The program the map needs plus ``sympy.cse`` over it (once, cached)."""
        if "cse" not in self._cache:
            t0 = time.perf_counter()
            self._cache["cse"] = cse_assignments(self.program, self._outputs())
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
        """The raw NumPy function ``f(*groups)``, groups in :data:`~.evaluate.ARG_ORDER`, returning
        the flat tuple :data:`~.evaluate.OUTPUT_ORDER`. Lambdified once (cached); its common
        subexpressions are the program's auxiliaries further reduced by ``sympy.cse`` (computed
        once and shared with :meth:`operation_count`)."""
        if "fn" not in self._cache:
            assigns, outs = self._cse()
            t0 = time.perf_counter()
            fn = lambdify_program(self.symbols.groups(), assigns, outs)
            self.timings["lambdify"] = time.perf_counter() - t0
            self._cache["fn"] = fn
        return self._cache["fn"]

    def numeric(self) -> FlatnessEvaluator:
        """A :class:`~.evaluate.FlatnessEvaluator` (lambdified once)."""
        if "evaluator" not in self._cache:
            self._cache["evaluator"] = FlatnessEvaluator(self, self.lambdify())
        return self._cache["evaluator"]

    def evaluate(self, jets: Any, d1_jets: Any = None, d2: Any = None, **params: Any) -> SymbolicForward:
        """Shorthand for ``self.numeric()(jets, d1_jets, d2, **params)``."""
        return self.numeric()(jets, d1_jets, d2, **params)


def _nominal_values(source: Any, links: SymbolicLinks, overrides: Mapping[str, Any],
                    params: Mapping[str, float] | None, symbolic_params: bool) -> dict:
    """The evaluation defaults: ``K, J, B`` of a flexjoint robot source, overridden by the call's
    ``stiffness, motor_inertia, motor_damping``; the closed-form link values when symbolic."""
    n = links.n
    nominal: dict = {"K": None, "J": None, "B": None}
    if not isinstance(source, str) and hasattr(source, "links"):
        for key in ("K", "J", "B"):
            v = getattr(source, key, None)
            nominal[key] = None if v is None else np.asarray(v, dtype=float).reshape(n)
    for key, arg in (("K", "stiffness"), ("J", "motor_inertia"), ("B", "motor_damping")):
        val = overrides[arg]
        if val is not None:
            a = np.asarray(val, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{arg} must be a finite ({n},) array; got shape {a.shape}")
            nominal[key] = a
    nominal["link"] = []
    if links.kind != "pinocchio" and symbolic_params:
        _, vals = source_links(source)
        vals.update(params or {})
        nominal["link"] = [float(vals[k]) for k in LINK_PARAM_NAMES]
    return nominal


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
    budget = Budget(budget_s)
    links = link_dynamics(source, params=params, symbolic_params=symbolic_params, simplify=simplify,
                          _budget=budget)
    overrides = {"stiffness": stiffness, "motor_inertia": motor_inertia, "motor_damping": motor_damping}
    nominal = _nominal_values(source, links, overrides, params, symbolic_params)
    return SymbolicFlatness(links, time_varying=time_varying, nominal=nominal, budget=budget)


def appendix_latex(kind: str = "paper-printed", *, time_varying: bool = False, simplify: bool | str = True) -> str:
    """LaTeX of a built-in two-link's Appendix map (coefficients of q⁽⁴⁾, q⃛, q̈, q̇ and the rest),
    with ``m1, m2, l1, l2, g, K_i, J_i, B_i`` (and their rates if ``time_varying``) symbolic;
    ``simplify`` as in :meth:`SymbolicFlatness.latex`."""
    if kind not in _CLOSED_FORMS:
        raise ValueError(f"kind must be one of {_CLOSED_FORMS}; got {kind!r}")
    flat = derive(kind, time_varying=time_varying, symbolic_params=True)
    return flat.latex(simplify=simplify)