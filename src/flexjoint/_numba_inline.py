"""numba's ``inline="always"`` without its quadratic IR copy: one scope copy per inlined body.

Before numba inlines a function's IR into a caller (``InlineWorker.inline_ir``, for every
``inline="always"`` call site) it deep-copies the callee's IR block by block, each block with a
fresh ``copy.deepcopy`` memo. Every variable of a block refers to the function's one ``Scope``,
which holds every variable of the function, so each block's copy copies the whole scope again:
the copy costs (blocks × variables), quadratic in the size of the inlined body (numba issue
#8989, open). The closed loop's period inlines its plant's RK4 with the ABA inside it, and that
copy was most of the loop's first compile (``docs/ARCHITECTURE.md``, "What a first run
compiles").

:func:`install` makes the blocks of one IR share one memo while ``inline_ir`` runs, keyed by the
scope they refer to: the copied blocks then refer to one copied scope (as a deep copy of the
whole block map would), not to one equal copy each. The copies are otherwise the same objects
numba made before, so the compiled code is the same (the test suite's bit-identical runs, Table 2
among them, check it). Nothing else in numba changes, and with a numba whose inliner is not the
one this was written for it installs nothing (:func:`install` returns False).
"""

from __future__ import annotations

import copy as _copy
import functools
import threading

__all__ = ["install"]

_local = threading.local()


class _SharedScopeCopy:
    """Stands in for the ``copy`` module inside numba's inliner: a block deep-copied without a
    memo shares the memo of the blocks with the same scope (for the current ``inline_ir``)."""

    def __init__(self, block_type: type) -> None:
        self._block = block_type

    def __getattr__(self, name: str):
        return getattr(_copy, name)

    def deepcopy(self, x, memo=None, _nil=None):
        memos = getattr(_local, "memos", None)
        if memo is None and memos is not None and isinstance(x, self._block):
            memo = memos.setdefault(id(x.scope), {})
        return _copy.deepcopy(x, memo)


def install() -> bool:
    """Install the shared-memo copy into numba's inliner (once per process); False when numba's
    inliner is not the one this was written for (numba then copies as it always did)."""
    try:
        from numba.core import inline_closurecall as ic
        from numba.core import ir

        worker = ic.InlineWorker
        original = worker.inline_ir
        if ic.copy is not _copy and not isinstance(ic.copy, _SharedScopeCopy):
            return False
    except (ImportError, AttributeError):
        return False
    if getattr(original, "_flexjoint_shared_scope", False):
        return True

    @functools.wraps(original)
    def inline_ir(self, *args, **kwargs):
        outer = getattr(_local, "memos", None)
        _local.memos = {}  # alive for this call only: the ids it keys on stay valid meanwhile
        try:
            return original(self, *args, **kwargs)
        finally:
            _local.memos = outer

    inline_ir._flexjoint_shared_scope = True
    ic.copy = _SharedScopeCopy(ir.Block)
    worker.inline_ir = inline_ir
    return True
