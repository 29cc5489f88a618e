"""Small runtime helpers of the compiled code: one numba type for a constant flag (:func:`plain`),
a compiled function's inlined twin (:func:`inlined`), Ctrl-C through a GIL-releasing call
(:func:`interruptible`), typed lists built without an in-process compile
(:func:`typed_list`) and pointers at an address (:data:`f64_at`, :data:`i64_at`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.typed import List

__all__ = ["inlined", "interruptible", "plain", "typed_list", "f64_at", "i64_at"]


def _pointer_at(dtype):
    """A compiled-code intrinsic ``at(base, offset)``: ``(dtype*) base + offset`` (``base`` an
    address, ``offset`` in elements)."""

    @intrinsic
    def at(typingctx, base, offset):
        sig = types.CPointer(dtype)(types.uintp, types.int64)

        def codegen(context, builder, signature, args):
            ptr = builder.inttoptr(args[0], context.get_value_type(signature.return_type))
            return cgutils.gep(builder, ptr, args[1])

        return sig, codegen

    return at


#: ``f64_at(address, offset)``, ``i64_at(address, offset)``: a float64 or int64 pointer into
#: memory at an address (for ``numba.carray`` views, which carry no reference count).
f64_at = _pointer_at(types.float64)
i64_at = _pointer_at(types.int64)



def inlined(fn):
    """The compiled function ``fn`` (a numba dispatcher) as a twin that numba inlines into every
    compiled caller (``inline="always"``: its IR is copied into the caller, so the call binds
    none of its arrays).

    A call from compiled code to a compiled function increments and decrements the reference
    count of every array it passes (atomic, ≈ 3–5 ns each; a call with a kernel model and an
    ABA workspace binds 24 arrays), more than a two-link's ABA costs. The hot loop calls the
    twins; everything else calls ``fn``, so each piece of code is still compiled once per
    caller that needs it. The twin has ``fn``'s Python function and options (its source, and so
    its place in numba's cache, is ``fn``'s).
    """
    options = {k: v for k, v in fn.targetoptions.items() if k != "nopython"}  # njit's own
    return njit(**options, inline="always")(fn.py_func)


def interruptible(fn, *args):
    """``fn(*args)`` for a compiled function declared ``nogil=True``, called on the main thread.

    A signal that arrives while the GIL is released runs its Python handler as the call returns;
    when that handler raises (SIGINT's ``KeyboardInterrupt``, the command line's SIGTERM), CPython
    reports "returned a result with an exception set" as a ``SystemError`` whose cause (through
    one more such ``SystemError`` when numba's own callback was running) is the handler's
    exception. This re-raises that interrupt itself, so the caller sees Ctrl-C as Ctrl-C (and
    not as a failed computation).
    """
    try:
        return fn(*args)
    except SystemError as exc:
        cause = exc.__cause__
        while isinstance(cause, SystemError):  # numba's own callbacks wrap it once more
            cause = cause.__cause__
        if isinstance(cause, KeyboardInterrupt):
            raise cause from None
        raise


@njit(cache=True)
def plain(flag):
    """``flag`` typed as a plain ``bool``.

    A constant ``True``/``False`` written at a compiled call site is typed ``Literal[bool]``,
    and numba compiles a separate copy of the (large) kernel it is passed to for each literal;
    passing it through this function gives every caller the one ``bool`` specialization that
    Python callers use (each copy of :func:`aba_into` costs seconds of compile time). A
    comparison is typed ``bool``; returning ``flag`` itself would keep the literal type.
    """
    return flag != 0


def typed_list(items: Sequence[Any]) -> List:
    """A ``numba.typed.List`` of ``items`` (all of one numba type, at least one).

    ``numba.typed.List(items)`` or ``.append`` from Python compiles the list's methods for the
    element type in every new process (numba does not cache them): ≈1 s per element type, 5 s
    for an ensemble's five lists of the loop's structures, paid again by every sweep worker.
    Built here by two cached compiled functions instead, so a warm process loads them from disk.
    """
    if not items:
        raise ValueError("typed_list needs at least one item (the element type comes from it)")
    out = _list_of(items[0])
    for item in items[1:]:
        _append(out, item)
    return out


@njit(cache=True)
def _list_of(first):
    out = List()
    out.append(first)
    return out


@njit(cache=True)
def _append(out, item):
    out.append(item)
