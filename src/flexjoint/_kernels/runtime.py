"""Small runtime helpers of the compiled code: one numba type for a constant flag (:func:`plain`),
Ctrl-C through a GIL-releasing call (:func:`interruptible`) and typed lists built without an
in-process compile (:func:`typed_list`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numba import njit
from numba.typed import List

__all__ = ["interruptible", "plain", "typed_list"]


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
