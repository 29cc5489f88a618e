"""The checks on the rigid bodies of a built Pinocchio model (links welded by fixed or locked joints
merged): every moving joint moves some mass, every body's rotational inertia is positive
semi-definite (and, with ``inertia="strict"``, satisfies the triangle inequality), and the
link-side ``M(q)`` is positive definite.

A singular ``M(q)`` is reported with the joints that cause it: the motions ``M`` cannot resist are
its null space; the joints that take part in it and carry no inertia of their own (their body is a
point mass or massless, so only what lies further down the chain could resist them) are named,
with the smallest set of them whose locking makes ``M`` regular there.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import InvalidModel
from .inertias import inertia_problem
from .joints import position_limits
from .urdf import INERTIA_ATOL, INERTIA_RTOL

__all__ = ["check_physical_model", "massless_joints", "MASS_MATRIX_RTOL", "FREE_JOINT_RANGE"]

FloatArray = NDArray[np.float64]

#: ``M(q)`` counts as singular when its smallest eigenvalue is below this times its largest (past
#: that, a solve with M loses every significant digit of a double).
MASS_MATRIX_RTOL = 1e-12

#: Range [rad or m] the configuration samples take for a joint without position limits (a
#: continuous joint): a full turn.
FREE_JOINT_RANGE = (-np.pi, np.pi)

#: A joint takes part in a singular motion when its share of the null space of ``M`` is at
#: least this fraction of the largest joint's share.
_NULL_SHARE = 0.01


def _subtree_masses(model: pin.Model) -> FloatArray:
    """Mass [kg] carried by each joint: its body and every body below it (index 0 the world)."""
    mass = np.array([model.inertias[j].mass for j in range(model.njoints)], dtype=np.float64)
    for j in range(model.njoints - 1, 0, -1):
        mass[model.parents[j]] += mass[j]
    return mass


def massless_joints(model: pin.Model) -> list[str]:
    """The joints that move no mass: their body and every body below them have mass 0 and zero
    rotational inertia (within :data:`~flexjoint.urdf.INERTIA_ATOL`), in joint order.

    Such a joint's row and column of ``M(q)`` are zero and it adds nothing to ``C`` or ``G``, so
    locking it leaves the dynamics of the other joints exactly as they were (a URDF's fingers
    without ``<inertial>``, for instance).
    """
    empty = np.array([model.inertias[j].mass == 0.0 and _no_inertia_of_its_own(model.inertias[j])
                      for j in range(model.njoints)])
    for j in range(model.njoints - 1, 0, -1):
        empty[model.parents[j]] &= empty[j]
    return [str(model.names[j]) for j in range(1, model.njoints) if empty[j]]


def _check_body_inertia(path: str, joint: str, inertia: pin.Inertia, triangle: bool) -> None:
    """One body's rotational inertia at its centre of mass: symmetric, positive semi-definite,
    and (``triangle``) ``I1 + I2 ≥ I3`` (:func:`flexjoint.links.inertia_problem` within
    :data:`~flexjoint.urdf.INERTIA_RTOL` of the moments plus :data:`~flexjoint.urdf.INERTIA_ATOL`)."""
    matrix = np.asarray(inertia.inertia, dtype=np.float64)
    problem = inertia_problem(matrix, rtol=INERTIA_RTOL, atol=INERTIA_ATOL, allow_singular=True)
    if problem is None or (not triangle and "triangle" in problem):
        return
    moments = np.round(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)), 12).tolist()
    raise InvalidModel(
        f"'{path}': the body moved by joint '{joint}' has a rotational inertia that {problem} "
        f"(principal moments {moments} kg·m²), which no real body has; fix its <inertia> (every "
        "principal moment >= 0 and each at most the sum of the other two)"
    )


def _sample_configurations(model: pin.Model, count: int = 3) -> list[FloatArray]:
    """The neutral configuration and ``count − 1`` seeded ones inside the joint limits
    (:data:`FREE_JOINT_RANGE` for a joint without limits)."""
    rng = np.random.default_rng(0)
    lo, hi, bounded = position_limits(model)
    lower = np.where(bounded, lo, FREE_JOINT_RANGE[0])
    upper = np.where(bounded, hi, FREE_JOINT_RANGE[1])
    out = [np.asarray(pin.neutral(model), dtype=np.float64)]
    out += [rng.uniform(lower, upper) for _ in range(count - 1)]
    return out


def _mass_matrix(model: pin.Model, q: FloatArray) -> FloatArray:
    M = np.triu(pin.crba(model, model.createData(), q))
    return M + np.triu(M, 1).T


def _regular(M: FloatArray) -> bool:
    eig = np.linalg.eigvalsh(M)
    return bool(np.isfinite(eig).all() and eig[0] > MASS_MATRIX_RTOL * max(eig[-1], 0.0))


def _no_inertia_of_its_own(inertia: pin.Inertia) -> bool:
    """A body that is a point mass or massless: zero rotational inertia about its centre of mass."""
    return bool(np.abs(np.linalg.eigvalsh(np.asarray(inertia.inertia, dtype=float))).max() <= INERTIA_ATOL)


def _singular_motion(model: pin.Model, M: FloatArray) -> list[tuple[int, float]]:
    """The joints (index into q, share) of the null space of ``M``, largest share first."""
    w, V = np.linalg.eigh(M)
    null = V[:, w <= MASS_MATRIX_RTOL * max(w[-1], 0.0)]
    if null.shape[1] == 0:
        null = V[:, :1]
    share = np.linalg.norm(null, axis=1)
    order = np.argsort(-share)
    return [(int(i), float(share[i])) for i in order if share[i] >= _NULL_SHARE * share[order[0]]]


def _lock_to_regularize(model: pin.Model, q: FloatArray, candidates: list[int]) -> tuple[str, ...] | None:
    """The first joints of ``candidates`` (indices into q, in order) whose locking at ``q`` makes
    ``M`` regular there; ``None`` when locking all of them does not."""
    locked: list[int] = []
    for i in candidates:
        locked.append(i)
        if len(locked) == model.nv:
            return None
        reduced = pin.buildReducedModel(model, [i + 1 for i in locked], q)
        if _regular(_mass_matrix(reduced, np.delete(q, locked))):
            return tuple(str(model.names[i + 1]) for i in locked)
    return None


def _quoted(names: list[str]) -> str:
    return ", ".join(f"'{n}'" for n in names)


def _singular_message(src: str, model: pin.Model, q: FloatArray, at: str, M: FloatArray) -> str:
    eig = np.linalg.eigvalsh(M)
    motion = [i for i, _ in _singular_motion(model, M)]
    names = [str(model.names[i + 1]) for i in motion]
    bare = [i for i in motion if _no_inertia_of_its_own(model.inertias[i + 1])]
    lock = _lock_to_regularize(model, q, bare + [i for i in motion if i not in bare])
    who = f"joint {_quoted(names)} moves" if len(names) == 1 else f"joints {_quoted(names)} together move"
    text = (f"'{src}': the link-side mass matrix M(q) is singular at {at} (eigenvalues {eig[0]:.3g} ... "
            f"{eig[-1]:.3g}): {who} no inertia there")
    if bare and len(bare) == len(motion):
        text += (", and it carries no inertia of its own (its link is a point mass or massless)" if len(bare) == 1
                 else ", and none of them carries inertia of its own (their links are point masses or massless)")
    elif bare:
        text += (f"; {_quoted([str(model.names[i + 1]) for i in bare])} carry no inertia of their own "
                 "(their links are point masses or massless)")
    if lock:
        fix = f"lock {_quoted(list(lock))} (lock=({', '.join(map(repr, lock))}{',' if len(lock) == 1 else ''}) " \
              "makes M regular there)"
    else:
        fix = "lock them"
    return text + f". To load it, {fix}, or give the links they move a mass and an inertia about their axes"


def check_physical_model(model: pin.Model, path: str | os.PathLike[str], *, inertia: str = "strict") -> None:
    """Check the rigid bodies of a built (and reduced) Pinocchio model.

    Parameters
    ----------
    model
        Fixed-base model, one body per joint and one coordinate per joint (links welded by fixed or
        locked joints merged, continuous joints rebuilt as revolute).
    path
        Its URDF file or name, for the messages.
    inertia
        ``"strict"``: a body whose inertia breaks the triangle inequality is refused; ``"warn"`` /
        ``"repair"``: not checked here (the loader has applied that policy to the URDF's links,
        and a body merging physical links is physical).

    Raises
    ------
    InvalidModel
        A joint that moves no mass (its body and every body below it weigh 0 kg); a body whose
        rotational inertia is not positive semi-definite (or, strict, breaks the triangle
        inequality); a link-side ``M(q)`` that is not positive definite (smallest eigenvalue below
        :data:`MASS_MATRIX_RTOL` times the largest) at the neutral configuration or at two seeded
        configurations inside the joint limits — the message names the joints that move no
        inertia and which to lock.
    """
    src = str(path)
    carried = _subtree_masses(model)
    for j in range(1, model.njoints):
        name = str(model.names[j])
        if not carried[j] > 0.0:
            raise InvalidModel(
                f"'{src}': joint '{name}' moves no mass (its link and every link below it have mass "
                "0 kg), so its acceleration is undefined; give the links it moves a positive <mass>"
            )
        _check_body_inertia(src, name, model.inertias[j], inertia == "strict")
    for k, q in enumerate(_sample_configurations(model)):
        M = _mass_matrix(model, q)
        if not _regular(M):
            at = "the neutral configuration" if k == 0 else f"q = {np.round(q, 4).tolist()}"
            raise InvalidModel(_singular_message(src, model, q, at, M))
