"""Symbolic link side ``M(q)``, ``C(q, q̇)``, ``G(q)`` from a Pinocchio model or a closed form.

For a Pinocchio model (fixed base, 1-dof revolute / prismatic joints, serial or tree; continuous
joints are taken as revolute joints, :func:`flexjoint.joints.revolute_for_continuous`): forward
kinematics with ``sin q`` / ``cos q`` (Rodrigues for unaligned axes),
``M = Σ_b s_b (m_b J_vᵀJ_v + J_ωᵀ R_b I_b R_bᵀ J_ω) + diag(armature)``, ``G = −Σ_b s_b m_b J_vᵀ g``
and ``C`` from the Christoffel symbols of the first kind of ``M`` (Pinocchio's
``computeCoriolisMatrix``), each entry an auxiliary of a :class:`~.program.Program`. For
``"paper-printed"`` and ``"two-link-physical"``: the closed forms' one written form
(:func:`flexjoint.closed_forms.closed_form_terms`) evaluated with SymPy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import sympy as sp

from ..joints import revolute_for_continuous
from ..closed_forms import CLOSED_FORM_CODES, closed_form_terms
from ..links import CLOSED_FORM_KINDS, TABLE1_LINK_PARAMS
from .evaluate import lambdify_program, program_assignments
from .program import Budget, Program, let_matrix, matrix, number, symbols_of

__all__ = ["SymbolicLinks", "link_dynamics", "source_links", "LINK_PARAM_NAMES"]

_CLOSED_FORMS = CLOSED_FORM_KINDS
#: The closed-form link parameters: masses m1, m2 [kg], lengths l1, l2 [m], gravity g [m/s²].
LINK_PARAM_NAMES = ("m1", "m2", "l1", "l2", "g")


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
                 link_params: tuple, program: Program, Mw: sp.Matrix, Cw: sp.Matrix, Gw: sp.Matrix,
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
            cses = program_assignments(self.program, outs)
            fn = lambdify_program([self.q, self.qd, self.s, self.link_params], cses, outs)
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
    a = matrix(ax)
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


def _christoffel(P: Program, M: sp.Matrix, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol],
                 budget: Budget) -> sp.Matrix:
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


@dataclass
class _Kinematics:
    """World frames of a chain in program auxiliaries, per joint index j (0 the world):
    ``R[j]`` rotation, ``p[j]`` origin, ``z[j]`` world joint axis, ``kinds[j]`` ``"R"`` or ``"P"``,
    ``ancestors[j]`` the joints from the root to j."""

    R: dict
    p: dict
    z: dict
    kinds: dict
    ancestors: dict


def _forward_kinematics(P: Program, model: Any, q: tuple, budget: Budget) -> _Kinematics:
    """Joint frames with ``sin q`` / ``cos q`` (Rodrigues for unaligned axes)."""
    kin = _Kinematics(R={0: sp.eye(3)}, p={0: sp.zeros(3, 1)}, z={}, kinds={}, ancestors={0: []})
    R, p, z = kin.R, kin.p, kin.z
    for j in range(1, int(model.nv) + 1):
        par = int(model.parents[j])
        kind, axis = _joint_kind_axis(model, j)
        pl = model.jointPlacements[j]
        Rpl = let_matrix(P, R[par] * matrix(pl.rotation))
        p_origin = let_matrix(P, p[par] + R[par] * matrix(pl.translation))
        qi = q[int(model.joints[j].idx_q)]
        z[j] = let_matrix(P, Rpl * matrix(axis))
        if kind == "R":
            R[j] = let_matrix(P, Rpl * _axis_rotation(axis, qi))
            p[j] = p_origin
        else:
            R[j] = Rpl
            p[j] = let_matrix(P, p_origin + z[j] * qi)
        kin.kinds[j] = kind
        kin.ancestors[j] = kin.ancestors[par] + [j]
        budget.check("forward kinematics")
    return kin


def _body_terms(P: Program, model: Any, kin: _Kinematics, b: int, s_b: sp.Symbol,
                g: sp.Matrix) -> tuple[sp.Matrix, list]:
    """Body b's share of ``M`` (unscaled upper triangle, ``m J_vᵀJ_v + J_ωᵀ I_world J_ω``) and of
    ``G`` (``−s_b m J_vᵀ g``, per joint)."""
    n = int(model.nv)
    Ib = model.inertias[b]
    m = number(Ib.mass)
    com = let_matrix(P, kin.p[b] + kin.R[b] * matrix(Ib.lever))
    Iw = let_matrix(P, kin.R[b] * matrix(Ib.inertia) * kin.R[b].T)
    Jv = sp.zeros(3, n)
    Jw = sp.zeros(3, n)
    for j in kin.ancestors[b]:
        col = int(model.joints[j].idx_v)
        if kin.kinds[j] == "R":
            Jw[:, col] = kin.z[j]
            Jv[:, col] = let_matrix(P, kin.z[j].cross(com - kin.p[j]))
        else:
            Jv[:, col] = kin.z[j]
    IJw = let_matrix(P, Iw * Jw)
    Mb = sp.zeros(n, n)
    for i in range(n):
        for k in range(i, n):
            e = m * (Jv[:, i].T * Jv[:, k])[0] + (Jw[:, i].T * IJw[:, k])[0]
            Mb[i, k] = P.let(e)
    Gb = [s_b * (-m * (Jv[:, i].T * g)[0]) for i in range(n)]
    return Mb, Gb


def _pinocchio_links(P: Program, model: Any, s: tuple, q: tuple, qd: tuple, budget: Budget) -> tuple:
    """``M, C, G`` of a Pinocchio model (module docstring), compact in ``P``."""
    n = int(model.nv)
    if int(model.nq) != n or int(model.njoints) - 1 != n:
        raise ValueError(
            f"the Pinocchio model has nq={model.nq}, nv={model.nv}, {model.njoints - 1} joints; "
            "flexjoint.symbolic needs one 1-dof joint per coordinate (lock floating, spherical or "
            "planar joints)"
        )
    kin = _forward_kinematics(P, model, q, budget)
    g = matrix(model.gravity.linear)
    Mb_all = []
    G = sp.zeros(n, 1)
    for b in range(1, n + 1):
        Mb, Gb = _body_terms(P, model, kin, b, s[b - 1], g)
        Mb_all.append(Mb)
        for i in range(n):
            G[i] += Gb[i]
        budget.check("mass matrix")
    arm = np.asarray(model.armature, dtype=float)
    M = sp.zeros(n, n)
    for i in range(n):
        for k in range(i, n):
            e = sp.Add(*[s[b] * Mb_all[b][i, k] for b in range(n)])
            if i == k:
                e += number(arm[i])
            M[i, k] = M[k, i] = P.let(e)
    G = let_matrix(P, G)
    C = _christoffel(P, M, q, qd, budget)
    return M, C, G


def _closed_form_links(kind: str, vals: Mapping[str, Any], s: tuple, q: tuple, qd: tuple) -> tuple:
    """``M, C, G`` of a closed-form two-link plant from the formulas' one written form
    (:func:`flexjoint.closed_forms.closed_form_terms`) with SymPy's ``sin`` and ``cos``, and the
    mass scales ``s`` on ``m1, m2``."""
    m1, m2 = s[0] * vals["m1"], s[1] * vals["m2"]
    M00, M01, M11, C00, C01, C10, C11, G0, G1, _, _ = closed_form_terms(
        CLOSED_FORM_CODES[kind], m1, m2, vals["l1"], vals["l2"], vals["g"], q[0], q[1], qd[0],
        qd[1], True, sp.sin, sp.cos)
    return (sp.Matrix([[M00, M01], [M01, M11]]), sp.Matrix([[C00, C01], [C10, C11]]),
            sp.Matrix([G0, G1]))


def source_links(source: Any) -> tuple[str, Any]:
    """``(kind, model-or-params)`` from a flexjoint robot, a LinkModel, a pin.Model or a kind string."""
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - pinocchio is a dependency
        pin = None
    if pin is not None and isinstance(source, pin.Model):
        return "pinocchio", revolute_for_continuous(source)  # continuous joints: one angle each
    if isinstance(source, str):
        if source not in _CLOSED_FORMS:
            raise ValueError(
                f"source string must be one of {_CLOSED_FORMS}; got {source!r}; "
                "for a URDF or a robot name pass flexjoint.load(...)"
            )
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
    _budget: Budget | None = None,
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
    budget = _budget or Budget(budget_s)
    t0 = time.perf_counter()
    kind, obj = source_links(source)
    if kind == "pinocchio":
        if params is not None or symbolic_params:
            raise ValueError("params / symbolic_params apply to the closed-form backends only")
        n = int(obj.nv)
        n_bodies = int(obj.njoints) - 1
    else:
        n, n_bodies = 2, 2
        vals = dict(obj)
        if params is not None:
            unknown = set(params) - set(LINK_PARAM_NAMES)
            if unknown:
                raise ValueError(f"params: unknown keys {sorted(unknown)}; valid: {LINK_PARAM_NAMES}")
            vals.update(params)
    if simplify and n > 2:
        raise ValueError(f"simplify=True is only supported for n <= 2 (got n={n}); it does not scale")
    q, qd, qdd = symbols_of("q", n), symbols_of("qd", n), symbols_of("qdd", n)
    s = tuple(sp.Symbol(f"s_{b + 1}", positive=True) for b in range(n_bodies))
    link_syms: tuple = ()
    P = Program()
    P.budget = budget
    if kind == "pinocchio":
        M, C, G = _pinocchio_links(P, obj, s, q, qd, budget)
        if simplify:
            M, C, G = (let_matrix(P, P.expand(m).applyfunc(sp.trigsimp)) for m in (M, C, G))
    else:
        if symbolic_params:
            link_syms = tuple(sp.Symbol(k, positive=(k != "g"), real=True) for k in LINK_PARAM_NAMES)
            sym_vals = dict(zip(LINK_PARAM_NAMES, link_syms))
        else:
            sym_vals = {k: number(vals[k]) for k in LINK_PARAM_NAMES}
        M, C, G = _closed_form_links(kind, sym_vals, s, q, qd)
        if simplify:
            M, C, G = (m.applyfunc(sp.trigsimp) for m in (M, C, G))
        M, C, G = (let_matrix(P, m) for m in (M, C, G))
    return SymbolicLinks(kind, n, n_bodies, q, qd, qdd, s, link_syms, P, M, C, G, time.perf_counter() - t0)
