"""Numeric glue and output of the symbolic derivation: CSE + lambdify, the evaluator, LaTeX.

* :func:`cse_assignments` / :func:`lambdify_program`: the auxiliaries a list of outputs needs,
  further reduced by ``sympy.cse``, lambdified once with NumPy (the argument groups of
  :data:`ARG_ORDER`);
* :class:`FlatnessEvaluator`: the lambdified flatness map with the calling convention of
  ``flexjoint.flatness.forward`` (derivative-form jets), returning a :class:`SymbolicForward`;
* :func:`latex_names` / :func:`appendix_latex_lines`: the Appendix coefficients as LaTeX.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from .program import Program, topological_order

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .flatness import SymbolicFlatness

__all__ = [
    "ARG_ORDER",
    "OUTPUT_ORDER",
    "SymbolicForward",
    "FlatnessEvaluator",
    "cse_assignments",
    "lambdify_program",
    "program_assignments",
    "latex_names",
    "appendix_latex_lines",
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

    def __init__(self, flat: SymbolicFlatness, fn: Callable[..., Any]) -> None:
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
        batch, q, d1, d2v = self._trajectory(jets, d1_jets, d2)
        if params is not None:
            if any(v is not None for v in (stiffness, motor_inertia, motor_damping, mass_scale)):
                raise ValueError("give either params or stiffness/motor_inertia/motor_damping/mass_scale, not both")
            stiffness, motor_inertia, motor_damping, mass_scale = params.K, params.J, params.B, params.s
        true, nom = self._parameters(batch, stiffness, motor_inertia, motor_damping, mass_scale, nominal)
        link = np.asarray(self._flat.nominal["link"], dtype=float)

        def joints_first(a: np.ndarray) -> np.ndarray:  # lambdify unpacks the first axis
            return np.moveaxis(np.asarray(a, dtype=float), -1, 0)

        K, J, B, s = true
        K0, J0, s0 = nom
        groups = [*q, *d1, d2v, K[0], K[1], K[2], J, B, s[0], s[1], s[2], K0, J0, s0]
        out = self.function(*[joints_first(x) for x in groups], link)
        return self._unpack(out, batch, q[4], K[0] / J, K0 / J0)

    def _trajectory(self, jets: Any, d1_jets: Any, d2: Any) -> tuple[int | None, list, list, np.ndarray]:
        """Check and split the flat output's jets, ``d1``'s jets and ``d2``: ``(batch, q rows
        (5), d1 rows (3), d2)``, each row (n,) or (N, n)."""
        n = self.n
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
        return batch, q, d1, d2v

    def _parameters(self, batch: int | None, stiffness: Any, motor_inertia: Any, motor_damping: Any,
                    mass_scale: Any, nominal: Mapping[str, Any] | None) -> tuple[tuple, tuple]:
        """The true ``(K rows (3), J, B, s rows (3))`` and nominal ``(K0, J0, s0)`` values.

        Nominal: given in ``nominal``, else the derivation's, else (a bare model or kind) the true
        values given; true: given, else the nominal ones.
        """
        n, nb, flat = self.n, self.n_bodies, self._flat
        tv = flat.time_varying
        nominal = dict(nominal or {})
        unknown = set(nominal) - {"stiffness", "motor_inertia", "mass_scale"}
        if unknown:
            raise ValueError(f"nominal: unknown keys {sorted(unknown)}; valid: stiffness, motor_inertia, mass_scale")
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
        return (K, J, B, s), (K0, J0, s0)

    def _unpack(self, out: Sequence[Any], batch: int | None, q4: np.ndarray, k_over_j: np.ndarray,
                k0_over_j0: np.ndarray) -> SymbolicForward:
        """The lambdified outputs (:data:`OUTPUT_ORDER`, flat) as a :class:`SymbolicForward`, with
        ``α = M⁻¹ K J⁻¹``, ``α₀ = M₀⁻¹ K₀ J₀⁻¹`` by a linear solve and ``ξ = q⁽⁴⁾ − α₀τ``."""
        n = self.n
        shape = (batch,) if batch is not None else ()
        vals = [np.broadcast_to(np.asarray(v, dtype=float), shape) for v in out]
        vec = [np.stack(vals[k * n:(k + 1) * n], axis=-1) for k in range(5)]
        Mt = np.stack(vals[5 * n:5 * n + n * n], axis=-1).reshape(shape + (n, n))
        M0 = np.stack(vals[5 * n + n * n:], axis=-1).reshape(shape + (n, n))
        eye = np.eye(n)
        alpha = np.linalg.solve(Mt, np.broadcast_to(k_over_j, shape + (n,))[..., None] * eye)
        alpha0 = np.linalg.solve(M0, np.broadcast_to(k0_over_j0, shape + (n,))[..., None] * eye)
        xi = q4 - np.einsum("...ij,...j->...i", alpha0, vec[3])
        return SymbolicForward(*vec, alpha=alpha, alpha0=alpha0, xi=xi, mass_matrix=Mt)


# ---------------------------------------------------------------------------------------------
# CSE and lambdify
# ---------------------------------------------------------------------------------------------


def program_assignments(program: Program, outs: Sequence[Any]) -> list:
    """``[(aux, definition), ...]`` of the auxiliaries ``outs`` need, in program order."""
    return [(w, program.defs[w]) for w in program.closure(outs)]


def cse_assignments(program: Program, outs: Sequence[Any]) -> tuple[list, list]:
    """The program ``outs`` need plus ``sympy.cse`` over it: assignments in dependency order and
    the reduced outputs."""
    prog = program_assignments(program, outs)
    exprs = [e for _, e in prog] + list(outs)
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"), order="none")
    assigns = list(reps) + [(w, e) for (w, _), e in zip(prog, reduced[:len(prog)])]
    return topological_order(assigns), list(reduced[len(prog):])


def lambdify_program(args: Sequence[Any], assigns: list, outs: Sequence[Any]) -> Callable[..., list]:
    """``sympy.lambdify(args, outs)`` (NumPy) with ``assigns`` as its common subexpressions."""
    outs = list(outs)
    return sp.lambdify(list(args), outs, modules="numpy", cse=lambda _e: (assigns, outs))


# ---------------------------------------------------------------------------------------------
# LaTeX
# ---------------------------------------------------------------------------------------------

_LATEX_PATTERNS = {
    "q": "q_{%d}", "qd": r"\dot{q}_{%d}", "qdd": r"\ddot{q}_{%d}", "q3": r"\dddot{q}_{%d}",
    "q4": r"q^{(4)}_{%d}", "d1": r"d_{1,%d}", "d1d": r"\dot{d}_{1,%d}", "d1dd": r"\ddot{d}_{1,%d}",
    "d2": r"d_{2,%d}", "K": "K_{%d}", "Kd": r"\dot{K}_{%d}", "Kdd": r"\ddot{K}_{%d}",
    "J": "J_{%d}", "B": "B_{%d}", "s": "s_{%d}", "sd": r"\dot{s}_{%d}", "sdd": r"\ddot{s}_{%d}",
    "K0": "K_{0,%d}", "J0": "J_{0,%d}", "s0": "s_{0,%d}",
}


def latex_names(symbols: Any) -> dict:
    """``symbol_names`` for ``sympy.latex``: ``qd_1`` → ``\\dot{q}_{1}``, ``q4_1`` → ``q^{(4)}_{1}``…
    (``symbols``: the derivation's symbol groups, attributes named as in :data:`ARG_ORDER`)."""
    names: dict = {}
    for name, pattern in _LATEX_PATTERNS.items():
        for i, sym in enumerate(getattr(symbols, name)):
            names[sym] = pattern % (i + 1)
    return names


def appendix_latex_lines(A: Mapping[int, sp.Matrix], names: Mapping, simplify: bool | str) -> str:
    """An ``aligned`` LaTeX block of ``A4 … A0`` (coefficients of q⁽⁴⁾, q⃛, q̈, q̇ and the rest).

    ``simplify``: ``True`` ``expand`` + ``factor_terms`` each entry, ``"trig"`` also
    ``trigsimp``, ``False`` raw.
    """
    labels = {4: r"q^{(4)}", 3: r"\dddot{q}", 2: r"\ddot{q}", 1: r"\dot{q}"}

    def tidy(e: sp.Expr) -> sp.Expr:
        e = sp.expand(e)
        if simplify == "trig":
            e = sp.trigsimp(e)
        return sp.factor_terms(e)

    lines = []
    for k in (4, 3, 2, 1, 0):
        Ak = A[k].applyfunc(tidy) if simplify else A[k]
        body = sp.latex(Ak, symbol_names=names)
        what = ("A_{%d}" % k) + (r"\ (\text{coefficient of } %s)" % labels[k] if k else r"\ (\text{rest})")
        lines.append(f"{what} &= {body}")
    return "\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}"
