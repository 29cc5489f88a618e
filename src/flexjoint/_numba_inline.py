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

The inliner also runs numba's whole untyped front end (bytecode to IR, and the front end's own
inlining of the callee's callees, recursively) again for *every* call site it inlines
(``InlineWorker.run_untyped_passes``): a helper called at twenty sites of the inlined ABA is
translated twenty times, and each time its own inlined helpers again. :func:`install` also keeps
the front end's IR per function for the length of one function's inlining pass (the outermost
``InlineInlinables``), and hands out a copy with a fresh identity each time (the names numba
derives for the inlined variables stay unique, as before). ``inline_ir`` deep-copies the IR it
is given before it changes anything, so the kept IR is never changed; within one pass no Python
code runs that could rebind a global the IR read. The same IR reaches the caller as before.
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
    _install_front_end_memo()
    return True


def _install_front_end_memo() -> bool:
    """Keep ``InlineWorker.run_untyped_passes``' IR per function while one function's
    ``InlineInlinables`` pass runs (module docstring); False where numba's names differ."""
    try:
        from numba.core import bytecode
        from numba.core import inline_closurecall as ic
        from numba.core import untyped_passes as up

        worker = ic.InlineWorker
        front_end = worker.run_untyped_passes
        inline_pass = up.InlineInlinables.run_pass
        identity = bytecode.FunctionIdentity.from_function
    except (ImportError, AttributeError):
        return False
    if getattr(front_end, "_flexjoint_memo", False):
        return True

    @functools.wraps(inline_pass)
    def run_pass(self, state):
        outer = getattr(_local, "front_ends", None)
        if outer is None:
            _local.front_ends = {}  # one outermost pass: the callees' IR kept for its length
        try:
            return inline_pass(self, state)
        finally:
            if outer is None:
                _local.front_ends = None

    @functools.wraps(front_end)
    def run_untyped_passes(self, func, enable_ssa=False):
        memo = getattr(_local, "front_ends", None)
        try:
            key = (func, bool(enable_ssa), bool(self.flags.no_rewrites), id(self.typingctx),
                   id(self.targetctx), tuple(sorted(self.locals.items())))
            hash(key)
        except (AttributeError, TypeError):
            memo = None
        if memo is None:
            return front_end(self, func, enable_ssa)
        kept = memo.get(key)
        if kept is None:
            kept = memo[key] = front_end(self, func, enable_ssa)
        else:
            self.flags.enable_ssa = enable_ssa  # what the front end does to the caller's flags
        out = kept.copy()
        out.func_id = identity(func)  # fresh: unique inlined variable names, as before
        return out

    run_untyped_passes._flexjoint_memo = True
    worker.run_untyped_passes = run_untyped_passes
    up.InlineInlinables.run_pass = run_pass
    return True
