"""The packed link-side model the kernels run on (:class:`KernelModel`), how it is packed from a
Pinocchio model or a closed form, and its two flat buffers.

Conventions (Pinocchio's): the placement ``liMi = (R, p)`` of a joint maps child-frame coordinates
to the parent frame; a body inertia is ``(m, c, I_c)`` with the rotational inertia ``I_c`` about
the centre of mass ``c``. Each joint's type is resolved once, here (``dof``, ``axis``, ``jsign``),
and each body's inertia is also kept about its joint-frame origin (``hcom``, ``inertia_o``) for
the per-call kernels' 3-vector algebra.

Flat buffers
    Calling a compiled function with a :class:`KernelModel` from Python costs ≈ 6 µs (numba types
    every field on each call); two flat arrays cost ≈ 0.3 µs. :func:`flatten` writes every field
    into one float64 and one int64 buffer and :func:`unflatten` (compiled) gives the model back as
    views. Both are derived from the fields' declarations (``KernelModel._fields`` and each
    field's :class:`Flat` annotation), so a new field is declared once, in the class, and
    filled by the two packers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, NamedTuple, get_type_hints

import numpy as np
from numba import njit

from ..closed_forms import CLOSED_FORM_CODES, PHYSICAL, PRINTED

__all__ = ["CHAIN", "PRINTED", "PHYSICAL", "REVOLUTE", "PRISMATIC", "CLOSED_FORM_CODES", "Flat",
           "KernelModel", "pack_pinocchio", "closed_form_model", "flatten", "unflatten"]

#: Kernel kinds: a Pinocchio chain; the closed forms' ``PRINTED``, ``PHYSICAL`` and their
#: ``CLOSED_FORM_CODES`` are :mod:`flexjoint.closed_forms`'.
CHAIN = 0
REVOLUTE, PRISMATIC = 0, 1


@dataclass(frozen=True)
class Flat:
    """How a :class:`KernelModel` field is stored in the flat buffers: the buffer (``"i"``
    int64, ``"f"`` float64) and the number of dimensions (0: a scalar)."""

    buffer: str
    ndim: int


Code = Annotated[int, Flat("i", 0)]
Ints = Annotated[np.ndarray, Flat("i", 1)]
Floats1 = Annotated[np.ndarray, Flat("f", 1)]
Floats2 = Annotated[np.ndarray, Flat("f", 2)]
Floats3 = Annotated[np.ndarray, Flat("f", 3)]


class KernelModel(NamedTuple):
    """Packed link-side model for the compiled kernels (all float64/int64 arrays).

    Attributes
    ----------
    kind : int
        ``CHAIN`` (Pinocchio model), ``PRINTED`` (the paper's Section 4 M, C, G as printed),
        ``PHYSICAL`` (the physical two-link in closed form).
    parent : (n,) int64
        Parent joint index, ``-1`` for a joint on the base (chain only).
    jtype : (n,) int64
        ``REVOLUTE`` or ``PRISMATIC``.
    S : (n, 6)
        Motion subspace in the joint frame, ``(v, ω)``.
    plac_R, plac_p : (n, 3, 3), (n, 3)
        Joint placement in the parent joint frame.
    mass, lever, inertia : (nb,), (nb, 3), (nb, 3, 3)
        Body inertias [kg], [m], [kg·m²] (about the centre of mass).
    gravity : (3,)
        Gravity vector in the base frame [m/s²].
    cf : (5,)
        Closed-form parameters ``(m1, m2, l1, l2, g)`` (closed forms only).
    dof : (n,) int64
        The joint's type, resolved once: the motion component ``0…5`` (``v_x, v_y, v_z, ω_x,
        ω_y, ω_z``) a joint with an axis along ±x, ±y or ±z of its frame moves, ``-1`` for an
        unaligned axis (empty for a closed form: the chain passes then do nothing).
    axis : (n, 3)
        Unit joint axis in the joint frame (the angular part of ``S`` for a revolute joint, the
        linear part for a prismatic one).
    jsign : (n,)
        ``±1``: the sign of the axis along ``dof`` (aligned joints; 1 otherwise).
    hcom : (nb, 3)
        First mass moment ``h = m c`` [kg·m] in the joint frame.
    inertia_o : (nb, 6)
        Rotational inertia about the joint-frame origin ``I_o = I_c + m(|c|² 1 − c cᵀ)``
        [kg·m²], entries ``(xx, yy, zz, xy, xz, yz)``.
    """

    kind: Code
    parent: Ints
    jtype: Ints
    S: Floats2
    plac_R: Floats3
    plac_p: Floats2
    mass: Floats1
    lever: Floats2
    inertia: Floats3
    gravity: Floats1
    cf: Floats1
    dof: Ints
    axis: Floats2
    jsign: Floats1
    hcom: Floats2
    inertia_o: Floats2


def pack_pinocchio(model) -> KernelModel:
    """Pack a fixed-base Pinocchio model of 1-dof revolute/prismatic joints.

    Parameters
    ----------
    model : pinocchio.Model
        Model with ``nq == nv == njoints − 1`` (checked by the caller, :mod:`flexjoint.links`).
    """
    import pinocchio as pin  # lazy: the kernels need Pinocchio only to pack a URDF's model

    n = model.njoints - 1
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    parent = np.empty(n, np.int64)
    jtype = np.empty(n, np.int64)
    S = np.zeros((n, 6))
    R = np.zeros((n, 3, 3))
    p = np.zeros((n, 3))
    mass = np.zeros(n)
    lever = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for i in range(1, model.njoints):
        k = i - 1
        parent[k] = model.parents[i] - 1
        s = np.array(data.joints[i].S, dtype=float).ravel()
        S[k] = s
        jtype[k] = REVOLUTE if np.linalg.norm(s[3:]) > 0.5 else PRISMATIC
        pl = model.jointPlacements[i]
        R[k] = pl.rotation
        p[k] = pl.translation
        Y = model.inertias[i]
        mass[k] = Y.mass
        lever[k] = Y.lever
        inertia[k] = Y.inertia
    return KernelModel(
        CHAIN, parent, jtype, S, R, p, mass, lever, inertia,
        np.array(model.gravity.linear, dtype=float), np.zeros(5), *_resolve_joints(jtype, S),
        *_origin_inertias(mass, lever, inertia),
    )


def _resolve_joints(jtype: np.ndarray, S: np.ndarray):
    """Per joint: the one motion component an axis-aligned joint moves (``-1``: unaligned), the
    unit axis and its sign along that component."""
    n = jtype.shape[0]
    dof = np.full(n, -1, np.int64)
    axis = np.zeros((n, 3))
    jsign = np.ones(n)
    for k in range(n):
        rev = jtype[k] == REVOLUTE
        a = S[k, 3:] if rev else S[k, :3]
        axis[k] = a / np.linalg.norm(a)
        big = int(np.argmax(np.abs(axis[k])))
        others = np.delete(np.abs(axis[k]), big)
        if abs(abs(axis[k, big]) - 1.0) < 1e-14 and np.all(others < 1e-14):
            dof[k] = big + (3 if rev else 0)
            jsign[k] = np.sign(axis[k, big])
            axis[k] = 0.0
            axis[k, big] = jsign[k]
    return dof, axis, jsign


def _origin_inertias(mass: np.ndarray, lever: np.ndarray, inertia: np.ndarray):
    """``(h = m c, I_o)`` of each body: the first moment and the rotational inertia about the
    joint-frame origin (parallel-axis theorem), ``I_o`` as ``(xx, yy, zz, xy, xz, yz)``."""
    nb = mass.shape[0]
    h = mass[:, None] * lever
    Io = np.zeros((nb, 6))
    for b in range(nb):
        c = lever[b]
        full = inertia[b] + mass[b] * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        Io[b] = (full[0, 0], full[1, 1], full[2, 2], full[0, 1], full[0, 2], full[1, 2])
    return h, Io


def closed_form_model(kind: str, params: dict) -> KernelModel:
    """Pack a closed-form two-link (``"paper-printed"`` or ``"two-link-physical"``; the formulas
    are :func:`flexjoint.closed_forms.closed_form_terms`)."""
    code = CLOSED_FORM_CODES[kind]
    cf = np.array([params["m1"], params["m2"], params["l1"], params["l2"], params["g"]], float)
    z2 = np.zeros(2, np.int64)
    return KernelModel(
        code, np.array([-1, 0], np.int64), z2, np.zeros((2, 6)), np.zeros((2, 3, 3)),
        np.zeros((2, 3)), cf[:2].copy(), np.zeros((2, 3)), np.zeros((2, 3, 3)),
        np.array([0.0, 0.0, -cf[4]]), cf, np.zeros(0, np.int64), np.zeros((2, 3)),
        np.ones(2), np.zeros((2, 3)), np.zeros((2, 6)),
    )


# ----------------------------------------------------------------------------------------------
# the flat buffers, derived from the fields
#
# ibuf = [header | int fields]: the header holds, for field k, ``ibuf[4k]`` its offset (into
# ibuf for an int field, into fbuf for a float field) and ``ibuf[4k + 1 … 4k + 3]`` its shape
# (zero-padded); ``ibuf[4F]`` is where the model's floats end in fbuf (F fields).

#: Each field's :class:`Flat` declaration, in ``KernelModel._fields`` order.
LAYOUT: tuple[Flat, ...] = tuple(
    get_type_hints(KernelModel, include_extras=True)[name].__metadata__[0]
    for name in KernelModel._fields)
_HEADER = 4 * len(LAYOUT) + 1


def flatten(km: KernelModel, *extra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(fbuf, ibuf)``: every field of ``km`` flattened (float64 / int64, with the header
    described above), then the ``extra`` arrays' values appended to ``fbuf`` (read back from the
    tail :func:`unflatten` returns).

    Both buffers are writable (never written by the kernels): a read-only array is another numba
    type, and every kernel it reached would compile a second time for it.
    """
    header = np.zeros(_HEADER, np.int64)
    ints, floats = [], []
    io, fo = _HEADER, 0
    for k, (name, flat) in enumerate(zip(KernelModel._fields, LAYOUT)):
        a = np.asarray(getattr(km, name), np.int64 if flat.buffer == "i" else np.float64)
        if a.ndim != flat.ndim:
            raise ValueError(f"KernelModel.{name} has {a.ndim} dimensions; its declaration "
                             f"says {flat.ndim}")
        header[4 * k + 1 : 4 * k + 1 + a.ndim] = a.shape
        if flat.buffer == "i":
            header[4 * k] = io
            ints.append(a.ravel())
            io += a.size
        else:
            header[4 * k] = fo
            floats.append(a.ravel())
            fo += a.size
    header[-1] = fo
    fbuf = np.concatenate([*floats, *(np.asarray(e, np.float64).ravel() for e in extra)])
    return fbuf, np.concatenate([header, *ints])


@njit(cache=True, inline="always")
def _take0(buf, ibuf, k):
    return buf[ibuf[4 * k]]


@njit(cache=True, inline="always")
def _take1(buf, ibuf, k):
    o = ibuf[4 * k]
    return buf[o : o + ibuf[4 * k + 1]]


@njit(cache=True, inline="always")
def _take2(buf, ibuf, k):
    o, d0, d1 = ibuf[4 * k], ibuf[4 * k + 1], ibuf[4 * k + 2]
    return buf[o : o + d0 * d1].reshape((d0, d1))


@njit(cache=True, inline="always")
def _take3(buf, ibuf, k):
    o, d0, d1, d2 = ibuf[4 * k], ibuf[4 * k + 1], ibuf[4 * k + 2], ibuf[4 * k + 3]
    return buf[o : o + d0 * d1 * d2].reshape((d0, d1, d2))


def _unflatten_source() -> str:
    """The body of :func:`unflatten`: one view per field, as :data:`LAYOUT` declares it (numba
    builds a NamedTuple only from a fixed argument list, so the list is written out here)."""
    views = ", ".join(f"_take{flat.ndim}({'ibuf' if flat.buffer == 'i' else 'fbuf'}, ibuf, {k})"
                      for k, flat in enumerate(LAYOUT))
    return (f"def unflatten(fbuf, ibuf):\n"
            f'    """``(km, tail)`` from the buffers of :func:`flatten`: the model as views of the\n'
            f"    buffers (no copy) and ``fbuf``'s tail after the model (the ``extra`` arrays).\"\"\"\n"
            f"    return KernelModel({views}), fbuf[ibuf[{_HEADER - 1}]:]\n")


# compiled under this file's name (so numba caches it beside this module, keyed by its source)
# with this module's globals (KernelModel, the _take functions)
_defined: dict = {}
exec(compile(_unflatten_source(), __file__, "exec"), globals(), _defined)
unflatten = njit(cache=True)(_defined.pop("unflatten"))
