"""Link-side backends of the flexible-joint plant, behind one interface.

The link side of eq. (1) of the paper is

    M(q) q̈ + C(q, q̇) q̇ + G(q) = τ_link,        τ_link = K (θ − q) + d1,

and this module computes its pieces (``M``, ``C``, ``G``, inverse and forward dynamics) for

- :class:`PinocchioLinks` — any fixed-base serial arm described by a URDF (Pinocchio: CRBA, RNEA,
  ABA, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``); continuous joints become revolute
  joints without limits (:func:`flexjoint.joints.revolute_for_continuous`);
- :class:`ClosedFormLinks` — two closed-form two-link plants (docs/MODEL.md):
  ``"paper-printed"`` (Section 4 of the paper, exactly as printed) and ``"two-link-physical"``
  (the physical double pendulum with point masses at the link tips that
  ``models/two_link_fj.urdf`` describes).

Every method takes an optional ``mass_scale`` of shape ``(n_bodies,)``: a per-body factor on mass
and rotational inertia together (the paper's ΔM). The inverse dynamics is linear in it.

Model/data separation follows Pinocchio: a backend holds an immutable description and one
scratch ``data`` created once; the methods reuse it and return fresh small arrays. A backend is
therefore not safe to share between threads.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .closed_forms import CLOSED_FORM_CODES, closed_form_terms
from .errors import InvalidArgument
from .inertias import InertiaNote, inertia_problem
from .joints import SUPPORTED_JOINT_TYPES, check_supported_joints, revolute_for_continuous
from .joints import joint_kinds as kinds_of_joints

__all__ = [
    "LinkModel",
    "PinocchioLinks",
    "ClosedFormLinks",
    "TABLE1_LINK_PARAMS",
    "CLOSED_FORM_KINDS",
    "SUPPORTED_JOINT_TYPES",
    "check_supported_joints",
    "check_vector",
    "per_joint_array",
    "inertia_problem",
]

FloatArray = NDArray[np.float64]

#: Table 1 of the paper, link side: masses [kg], lengths [m], gravity [m/s²].
TABLE1_LINK_PARAMS: Mapping[str, float] = {"m1": 2.0, "m2": 3.0, "l1": 1.0, "l2": 1.0, "g": 9.8}

#: The closed-form plants :class:`ClosedFormLinks` knows.
CLOSED_FORM_KINDS: tuple[str, ...] = ("paper-printed", "two-link-physical")


# --------------------------------------------------------------------------------------------
# input checks shared by the public boundary
# --------------------------------------------------------------------------------------------


def check_vector(name: str, value: ArrayLike, size: int) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)``, or raise ``ValueError``.

    Parameters
    ----------
    name
        Argument name, used in the error message.
    value
        Array-like input.
    size
        Expected length.

    Returns
    -------
    numpy.ndarray
        ``value`` as ``float64`` of shape ``(size,)`` (no copy when it already is one).

    Raises
    ------
    ValueError
        On a wrong shape or a NaN/inf entry; the message names the argument, the expected shape
        and what was given.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a float array of shape ({size},); got {value!r}") from exc
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        raise ValueError(f"{name} contains NaN or inf at index {bad}: {arr.tolist()}")
    return arr


def per_joint_array(
    label: str, value: ArrayLike, names: Sequence[str], *, allow_zero: bool = False, unit: str | None = None
) -> FloatArray:
    """A scalar broadcast to, or a sequence checked as, one finite value per name; > 0 (or ≥ 0).

    Parameters
    ----------
    label
        What the value is, for the messages (``"stiffness (K)"``, ``"link_length"``).
    value
        Scalar or array-like of length ``len(names)``.
    names
        The joints (or links) in order, for the messages.
    allow_zero
        Accept 0 (non-negative) instead of requiring positive values.
    unit
        SI unit for the messages.

    Returns
    -------
    numpy.ndarray
        A new float64 array of shape ``(len(names),)``.

    Raises
    ------
    InvalidArgument
        Not numbers (``"abc"``): the message names the argument.
    ValueError
        A wrong length, NaN or inf, or a value out of range; the message names the argument,
        every offending entry and what is valid.
    """
    n = len(names)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgument(label, f"must be a number or an array of {n} numbers; got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ValueError(
            f"{label} must be a scalar or an array of length {n}; got shape {arr.shape} (one value "
            f"per entry, in the order {', '.join(names)}: length n = {n})"
        )
    else:
        arr = arr.copy()
    if not np.isfinite(arr).all():
        raise ValueError(f"{label} contains NaN or inf: {arr.tolist()}")
    bad = arr < 0.0 if allow_zero else arr <= 0.0
    if bad.any():
        which = ", ".join(f"'{names[i]}' = {arr[i]:g}" for i in np.flatnonzero(bad))
        need = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{label} must be {need}{f' [{unit}]' if unit else ''}; got {which}")
    return arr


def _check_mass_scale(mass_scale: ArrayLike | None, n_bodies: int) -> FloatArray | None:
    if mass_scale is None:
        return None
    s = check_vector("mass_scale", mass_scale, n_bodies)
    if (s <= 0.0).any():
        raise ValueError(f"mass_scale must be positive (a factor on each body's mass); got {s.tolist()}")
    return s


# --------------------------------------------------------------------------------------------
# the interface
# --------------------------------------------------------------------------------------------


class LinkModel(abc.ABC):
    """Link side of the flexible-joint plant: ``M(q) q̈ + C(q, q̇) q̇ + G(q)`` (eq. 1).

    Attributes
    ----------
    n : int
        Number of joints (= nq = nv).
    n_bodies : int
        Number of bodies that ``mass_scale`` acts on.
    body_masses : numpy.ndarray
        Nominal body masses [kg], shape ``(n_bodies,)``, read-only.
    kind : str
        ``"pinocchio"``, ``"paper-printed"`` or ``"two-link-physical"``.
    joint_names : tuple of str
        Joint names in the order of ``q``.
    joint_kinds : tuple of str
        Per joint, as the source describes it: ``"revolute"``, ``"continuous"`` (a revolute
        joint without position limits) or ``"prismatic"`` (:data:`flexjoint.joints.JOINT_KINDS`).

    Notes
    -----
    Angles in rad (m for prismatic joints), velocities in rad/s, torques in N·m (N).
    ``mass_scale`` (shape ``(n_bodies,)``, positive) multiplies each body's mass and rotational
    inertia together; ``None`` is the nominal model.
    """

    n: int
    n_bodies: int
    body_masses: FloatArray
    kind: str
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]

    @abc.abstractmethod
    def mass_matrix(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Joint-space inertia ``M(q)`` [kg·m²], shape ``(n, n)``, symmetric positive definite."""

    @abc.abstractmethod
    def coriolis_matrix(
        self, q: ArrayLike, v: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Coriolis/centrifugal matrix ``C(q, q̇)`` [kg·m²/s], shape ``(n, n)``."""

    @abc.abstractmethod
    def gravity(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Generalized gravity ``G(q)`` [N·m], shape ``(n,)``."""

    @abc.abstractmethod
    def inverse_dynamics(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """``ID(q, q̇, q̈) = M q̈ + C q̇ + G`` [N·m], shape ``(n,)``."""

    @abc.abstractmethod
    def forward_dynamics(
        self, q: ArrayLike, v: ArrayLike, tau_link: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Link acceleration ``q̈ = M⁻¹ (τ_link − C q̇ − G)`` [rad/s²], shape ``(n,)``."""

    @abc.abstractmethod
    def potential_energy(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> float:
        """Gravity potential ``V(q)`` [J] with ``∂V/∂q = G(q)``."""

    def kinetic_energy(self, q: ArrayLike, v: ArrayLike, mass_scale: ArrayLike | None = None) -> float:
        """Link kinetic energy ``½ q̇ᵀ M(q) q̇`` [J]."""
        v = check_vector("v", v, self.n)
        return 0.5 * float(v @ self.mass_matrix(q, mass_scale) @ v)


# --------------------------------------------------------------------------------------------
# Pinocchio backend
# --------------------------------------------------------------------------------------------


class PinocchioLinks(LinkModel):
    """Link side from a Pinocchio model (any fixed-base serial arm from a URDF).

    Parameters
    ----------
    model
        A Pinocchio model whose joints are all 1-dof revolute or prismatic, or continuous
        (Pinocchio's unbounded revolute joints, nq = 2, nv = 1: rebuilt as revolute joints without
        position limits, :func:`flexjoint.joints.revolute_for_continuous`, so that nq == nv == n).
        It is copied; the copy is never mutated afterwards.
    source
        Where the model came from (a path or a name), for messages only.
    joint_kinds
        The kind of each joint as the source describes it (:data:`flexjoint.joints.JOINT_KINDS`);
        default: read from ``model`` (its unbounded revolute joints are ``"continuous"``). The
        loader passes the kinds of the URDF, whose continuous joints it has already rebuilt.
    urdf_path
        The URDF file the model was read from, if any.
    locked
        Joints of the source that were locked (a reduced model) → their position [rad or m]
        (NaN for a multi-dof joint locked at its neutral configuration).
    auto_locked
        The joints among ``locked`` that the loader locked itself → why: ``"mimics 'j'"`` (a mimic
        joint), ``"mimicked"`` (the joint a group of mimic joints follows) or ``"moves no mass"``.
    inertia_notes
        The source's link inertias that break the triangle inequality, and what was done
        (:class:`flexjoint.inertias.InertiaNote`).

    Attributes
    ----------
    urdf_path : pathlib.Path or None
        The URDF file.
    model : pinocchio.Model
        The nominal model (reduced when joints were locked; continuous joints as revolute ones).
        Treat as read-only.
    data : pinocchio.Data
        Scratch data for :attr:`model`, created once and reused by every call.
    joint_kinds : tuple of str
        ``"revolute"``, ``"continuous"`` or ``"prismatic"`` per joint.
    locked : Mapping[str, float]
        Locked joints → position, read-only (empty when none).
    auto_locked : Mapping[str, str]
        Joints the loader locked itself → why; read-only (empty when none).
    inertia_notes : tuple of InertiaNote

    Notes
    -----
    ``M`` from CRBA (upper triangle, symmetrized), ``C`` from ``computeCoriolisMatrix`` (so
    ``Ṁ − 2C`` is skew-symmetric), ``G`` from ``computeGeneralizedGravity``, inverse dynamics from
    RNEA and forward dynamics from ABA. ``mass_scale`` acts on ``model.inertias[1:]`` (one body per
    joint; bodies welded by fixed joints are already merged into their parent joint's inertia). A
    second model holds the scaled inertias; it is rewritten only when the scale changes.
    """

    kind = "pinocchio"

    def __init__(
        self,
        model: pin.Model,
        source: str = "<pinocchio model>",
        *,
        joint_kinds: Sequence[str] | None = None,
        urdf_path: str | Path | None = None,
        locked: Mapping[str, float] | None = None,
        auto_locked: Mapping[str, str] | None = None,
        inertia_notes: Sequence[InertiaNote] = (),
    ) -> None:
        check_supported_joints(model, source)
        kinds = tuple(str(k) for k in (kinds_of_joints(model) if joint_kinds is None else joint_kinds))
        self.model: pin.Model = revolute_for_continuous(model).copy()
        if len(kinds) != self.model.njoints - 1:
            raise ValueError(f"joint_kinds: got {len(kinds)} kinds for the {self.model.njoints - 1} joints of "
                             f"'{source}'; give one of 'revolute', 'continuous', 'prismatic' per joint")
        self.data: pin.Data = self.model.createData()
        self.source = source
        self.urdf_path: Path | None = None if urdf_path is None else Path(urdf_path)
        self.joint_kinds = kinds
        self.locked: Mapping[str, float] = MappingProxyType(dict(locked or {}))
        self.auto_locked: Mapping[str, str] = MappingProxyType(dict(auto_locked or {}))
        self.inertia_notes = tuple(inertia_notes)
        self.n = int(self.model.nv)
        self.joint_names = tuple(str(name) for name in list(self.model.names)[1:])
        self.n_bodies = int(self.model.njoints) - 1
        masses = np.array([self.model.inertias[j].mass for j in range(1, self.model.njoints)])
        masses.setflags(write=False)
        self.body_masses = masses
        self._nominal_inertias = [pin.Inertia(self.model.inertias[j]) for j in range(self.model.njoints)]
        self._scaled_model: pin.Model = self.model.copy()
        self._scaled_data: pin.Data = self._scaled_model.createData()
        self._last_scale: FloatArray = np.ones(self.n_bodies)

    # -- mass scale --------------------------------------------------------------------------

    def _select(self, mass_scale: ArrayLike | None) -> tuple[pin.Model, pin.Data]:
        s = _check_mass_scale(mass_scale, self.n_bodies)
        if s is None:
            return self.model, self.data
        if not np.array_equal(s, self._last_scale):
            for j in range(1, self.model.njoints):
                nom = self._nominal_inertias[j]
                f = float(s[j - 1])
                try:
                    scaled = pin.Inertia(nom.mass * f, nom.lever, nom.inertia * f)
                except RuntimeError:  # a point mass whose rotational inertia rounds to −1e-20: Pinocchio's
                    # check refuses the product; the dynamic parameters scale linearly and are not checked
                    scaled = pin.Inertia.FromDynamicParameters(nom.toDynamicParameters() * f)
                self._scaled_model.inertias[j] = scaled
            self._last_scale = s.copy()
        return self._scaled_model, self._scaled_data

    # -- dynamics ----------------------------------------------------------------------------

    def mass_matrix(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Joint-space inertia ``M(q)`` from CRBA, symmetrized, shape ``(n, n)``.

        Parameters
        ----------
        q
            Link positions [rad], shape ``(n,)``.
        mass_scale
            Per-body factor on mass and rotational inertia, shape ``(n_bodies,)``; ``None`` nominal.
        """
        q = check_vector("q", q, self.n)
        model, data = self._select(mass_scale)
        upper = np.triu(pin.crba(model, data, q))
        return upper + np.triu(upper, 1).T

    def coriolis_matrix(
        self, q: ArrayLike, v: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """``C(q, q̇)`` from ``pin.computeCoriolisMatrix``; ``Ṁ − 2C`` is skew-symmetric."""
        q = check_vector("q", q, self.n)
        v = check_vector("v", v, self.n)
        model, data = self._select(mass_scale)
        return np.array(pin.computeCoriolisMatrix(model, data, q, v))

    def gravity(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """``G(q)`` [N·m] from ``pin.computeGeneralizedGravity``, shape ``(n,)``."""
        q = check_vector("q", q, self.n)
        model, data = self._select(mass_scale)
        return np.array(pin.computeGeneralizedGravity(model, data, q))

    def inverse_dynamics(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """RNEA: ``M(q) a + C(q, v) v + G(q)`` [N·m], shape ``(n,)``."""
        q = check_vector("q", q, self.n)
        v = check_vector("v", v, self.n)
        a = check_vector("a", a, self.n)
        model, data = self._select(mass_scale)
        return np.array(pin.rnea(model, data, q, v, a))

    def forward_dynamics(
        self, q: ArrayLike, v: ArrayLike, tau_link: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """ABA: link acceleration for joint torque ``tau_link`` [N·m], shape ``(n,)``."""
        q = check_vector("q", q, self.n)
        v = check_vector("v", v, self.n)
        tau_link = check_vector("tau_link", tau_link, self.n)
        model, data = self._select(mass_scale)
        return np.array(pin.aba(model, data, q, v, tau_link))

    def _forward_dynamics_unchecked(
        self, q: FloatArray, v: FloatArray, tau_link: FloatArray, mass_scale: FloatArray | None
    ) -> FloatArray:
        model, data = self._select(mass_scale)
        return np.array(pin.aba(model, data, q, v, tau_link))

    def potential_energy(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> float:
        """Gravity potential [J] (``pin.computePotentialEnergy``, zero at the base frame's z = 0)."""
        q = check_vector("q", q, self.n)
        model, data = self._select(mass_scale)
        return float(pin.computePotentialEnergy(model, data, q))

    def __repr__(self) -> str:
        return f"PinocchioLinks(source={self.source!r}, n={self.n}, joints={self.joint_names})"


# --------------------------------------------------------------------------------------------
# Closed-form backend
# --------------------------------------------------------------------------------------------


class ClosedFormLinks(LinkModel):
    """Closed-form two-link link side (docs/MODEL.md): the formulas' one written form,
    :func:`flexjoint.closed_forms.closed_form_terms`, evaluated here in Python with NumPy's ``sin``
    and ``cos`` (the kernels compile it, the SymPy derivation evaluates it with symbols).

    Parameters
    ----------
    kind
        ``"paper-printed"``: the paper's Section 4 plant exactly as printed,

            M = [[(m1+m2) l1², m1 l1 l2 cos(q1−q2)], [m1 l1 l2 cos(q1−q2), m2 l2²]],
            C = m2 l1 l2 sin(q2−q1) [[0, −q̇2], [−q̇1, 0]],
            G = [−(m1+m2) l1², −m2 l2 g sin q2].

        This C is *not* the Christoffel matrix of this M: ``Ṁ − 2C`` is not skew-symmetric and the
        energy of the unforced plant is not conserved. G1 is a constant (no g).

        ``"two-link-physical"``: point masses at the link tips, relative angles from the
        horizontal, gravity in the arm's plane (c2 = cos q2, s2 = sin q2, h = −m2 l1 l2 s2),

            M11 = m1 l1² + m2 (l1² + l2² + 2 l1 l2 c2),  M12 = m2 (l2² + l1 l2 c2),  M22 = m2 l2²,
            C = [[h q̇2, h (q̇1 + q̇2)], [−h q̇1, 0]],
            G = [(m1+m2) g l1 cos q1 + m2 g l2 cos(q1+q2), m2 g l2 cos(q1+q2)];

        the same plant as ``models/two_link_fj.urdf`` under Pinocchio.
    params
        ``{"m1", "m2" [kg], "l1", "l2" [m], "g" [m/s²]}``; e.g. :data:`TABLE1_LINK_PARAMS`.

    Notes
    -----
    Two bodies; ``mass_scale = (s1, s2)`` maps m1 → s1 m1, m2 → s2 m2 (ID is linear in (m1, m2)).
    """

    n = 2
    n_bodies = 2

    def __init__(self, kind: str, params: Mapping[str, float]) -> None:
        if kind not in CLOSED_FORM_KINDS:
            raise ValueError(f"unknown closed-form kind {kind!r}; valid kinds: {list(CLOSED_FORM_KINDS)}")
        missing = [k for k in ("m1", "m2", "l1", "l2", "g") if k not in params]
        if missing:
            raise ValueError(f"ClosedFormLinks params lack {missing}; give m1, m2 [kg], l1, l2 [m], g [m/s²]")
        extra = [k for k in params if k not in ("m1", "m2", "l1", "l2", "g")]
        if extra:
            raise ValueError(f"ClosedFormLinks params: unknown keys {extra}; valid: m1, m2, l1, l2, g")
        vals = {k: float(params[k]) for k in ("m1", "m2", "l1", "l2", "g")}
        for k, val in vals.items():
            if not np.isfinite(val) or (k != "g" and val <= 0.0):
                need = "finite" if k == "g" else "finite and positive"
                raise ValueError(f"ClosedFormLinks param {k} must be {need}; got {val}")
        self.kind = kind
        self.params: Mapping[str, float] = dict(vals)
        self.joint_names = ("joint1", "joint2")
        self.joint_kinds = ("revolute", "revolute")
        masses = np.array([vals["m1"], vals["m2"]])
        masses.setflags(write=False)
        self.body_masses = masses
        self._code = CLOSED_FORM_CODES[kind]

    def _masses(self, mass_scale: ArrayLike | None) -> tuple[float, float]:
        s = _check_mass_scale(mass_scale, 2)
        m1, m2 = self.params["m1"], self.params["m2"]
        if s is None:
            return m1, m2
        return m1 * float(s[0]), m2 * float(s[1])

    def _terms(
        self, q: FloatArray, v: FloatArray | None, m1: float, m2: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(M, C, G)`` at ``(q, v)`` (``v = 0`` when None) for the (scaled) masses [kg]."""
        p = self.params
        v0, v1 = (0.0, 0.0) if v is None else (v[0], v[1])
        M00, M01, M11, C00, C01, C10, C11, G0, G1, _, _ = closed_form_terms(
            self._code, m1, m2, p["l1"], p["l2"], p["g"], q[0], q[1], v0, v1, True, np.sin, np.cos
        )
        return np.array([[M00, M01], [M01, M11]]), np.array([[C00, C01], [C10, C11]]), np.array([G0, G1])

    def mass_matrix(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Closed-form ``M(q)`` [kg·m²], shape ``(2, 2)``, symmetric."""
        q = check_vector("q", q, 2)
        return self._terms(q, None, *self._masses(mass_scale))[0]

    def coriolis_matrix(
        self, q: ArrayLike, v: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """Closed-form ``C(q, q̇)``, shape ``(2, 2)`` (not Christoffel for ``"paper-printed"``)."""
        q = check_vector("q", q, 2)
        v = check_vector("v", v, 2)
        return self._terms(q, v, *self._masses(mass_scale))[1]

    def gravity(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> FloatArray:
        """Closed-form ``G(q)`` [N·m], shape ``(2,)``."""
        q = check_vector("q", q, 2)
        return self._terms(q, None, *self._masses(mass_scale))[2]

    def inverse_dynamics(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """``M(q) a + C(q, v) v + G(q)`` [N·m], shape ``(2,)``."""
        q = check_vector("q", q, 2)
        v = check_vector("v", v, 2)
        a = check_vector("a", a, 2)
        M, C, G = self._terms(q, v, *self._masses(mass_scale))
        return M @ a + C @ v + G

    def forward_dynamics(
        self, q: ArrayLike, v: ArrayLike, tau_link: ArrayLike, mass_scale: ArrayLike | None = None
    ) -> FloatArray:
        """``q̈ = M⁻¹ (τ_link − C q̇ − G)`` [rad/s²], shape ``(2,)``."""
        q = check_vector("q", q, 2)
        v = check_vector("v", v, 2)
        tau_link = check_vector("tau_link", tau_link, 2)
        return self._forward_dynamics_unchecked(q, v, tau_link, _check_mass_scale(mass_scale, 2))

    def _forward_dynamics_unchecked(
        self, q: FloatArray, v: FloatArray, tau_link: FloatArray, mass_scale: FloatArray | None
    ) -> FloatArray:
        M, C, G = self._terms(q, v, *self._masses(mass_scale))
        rhs = tau_link - C @ v - G
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        return np.array(
            [(M[1, 1] * rhs[0] - M[0, 1] * rhs[1]) / det, (M[0, 0] * rhs[1] - M[1, 0] * rhs[0]) / det]
        )

    def potential_energy(self, q: ArrayLike, mass_scale: ArrayLike | None = None) -> float:
        """Gravity potential [J] with ``∂V/∂q = G``.

        ``"two-link-physical"``: ``(m1+m2) g l1 sin q1 + m2 g l2 sin(q1+q2)`` (zero at the base
        height). ``"paper-printed"``: ``−(m1+m2) l1² q1 + m2 l2 g cos q2`` — the potential of the
        printed G, which is not a physical gravity field.
        """
        q = check_vector("q", q, 2)
        m1, m2 = self._masses(mass_scale)
        l1, l2, g = self.params["l1"], self.params["l2"], self.params["g"]
        if self.kind == "paper-printed":
            return float(-(m1 + m2) * l1 * l1 * q[0] + m2 * l2 * g * np.cos(q[1]))
        return float((m1 + m2) * g * l1 * np.sin(q[0]) + m2 * g * l2 * np.sin(q[0] + q[1]))

    def __repr__(self) -> str:
        return f"ClosedFormLinks(kind={self.kind!r}, params={dict(self.params)})"
