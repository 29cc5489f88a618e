"""The straight-line expression-program algebra the symbolic derivation is built on.

A :class:`Program` holds SymPy assignments ``w_k = f_k(inputs, w_<k)`` (a DAG): every intermediate
quantity is an auxiliary symbol with a small defining expression, so expression size grows
linearly with the chain instead of as a tree. Time derivatives and partial derivatives are
forward-mode chain rule through the program, memoized per auxiliary, each step differentiating
one small expression (:func:`small_diff`); :meth:`Program.expand` substitutes the definitions
back. :class:`Budget` bounds the wall time of a derivation (:class:`DerivationTimeout`).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

__all__ = [
    "DerivationTimeout",
    "Budget",
    "Program",
    "number",
    "matrix",
    "symbols_of",
    "let_matrix",
    "topological_order",
    "small_diff",
    "total_time_derivative",
]


class DerivationTimeout(TimeoutError):
    """A derivation exceeded its ``budget_s`` (wall-clock seconds)."""


class Budget:
    """Wall-clock budget of one derivation: ``check(stage)`` raises :class:`DerivationTimeout`
    once more than ``budget_s`` seconds have passed since construction (``None``: no limit)."""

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


def number(x: float) -> sp.Expr:
    """A float as a SymPy number (exact 0 and ±1 kept exact; full double precision otherwise)."""
    x = float(x)
    if x == 0.0:
        return sp.S.Zero
    if x == 1.0:
        return sp.S.One
    if x == -1.0:
        return sp.S.NegativeOne
    return sp.Float(x)


def matrix(a: Any) -> sp.Matrix:
    """A float array (vector → column) as a SymPy matrix of :func:`number` entries."""
    a = np.asarray(a, dtype=float)
    return sp.Matrix(a.shape[0], a.shape[1] if a.ndim == 2 else 1, [number(v) for v in a.ravel()])


def symbols_of(prefix: str, count: int) -> tuple[sp.Symbol, ...]:
    """``count`` real symbols ``prefix_1 … prefix_count``."""
    return tuple(sp.Symbol(f"{prefix}_{i + 1}", real=True) for i in range(count))


class Program:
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
        self.budget: Budget | None = None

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
            terms.append(small_diff(expr, x) * dx)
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


def topological_order(assigns: list) -> list:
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


def small_diff(e: sp.Expr, x: sp.Symbol) -> sp.Expr:
    """``∂e/∂x`` for the small expressions of a :class:`Program` (fast paths; SymPy otherwise)."""
    if e == x:
        return sp.S.One
    if e.is_Atom:
        return sp.S.Zero
    if e.is_Add:
        return sp.Add(*[small_diff(a, x) for a in e.args if x in a.free_symbols])
    if e.is_Mul:
        args = e.args
        terms = []
        for i, a in enumerate(args):
            if x in a.free_symbols:
                terms.append(sp.Mul(*args[:i], small_diff(a, x), *args[i + 1:]))
        return sp.Add(*terms)
    if e.is_Pow and e.exp.is_Number:
        return e.exp * e.base ** (e.exp - 1) * small_diff(e.base, x)
    if isinstance(e, sp.sin):
        return sp.cos(e.args[0]) * small_diff(e.args[0], x)
    if isinstance(e, sp.cos):
        return -sp.sin(e.args[0]) * small_diff(e.args[0], x)
    return e.diff(x)


def total_time_derivative(expr: sp.Expr, chain: Mapping[sp.Symbol, sp.Expr | None], skip: frozenset = frozenset()) -> sp.Expr:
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


def let_matrix(P: Program, A: sp.Matrix) -> sp.Matrix:
    """Every entry of ``A`` as an auxiliary of ``P`` (the compact form of a matrix)."""
    return A.applyfunc(P.let)
