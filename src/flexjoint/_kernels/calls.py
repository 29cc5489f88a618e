r"""The chain's ABA, CRBA and RNEA and the inverse dynamics' jets compiled once each, as C
functions every compiled caller reaches by address.

Why
    numba compiles an ``inline="always"`` callee again inside every caller, and a compiled callee
    is linked into its caller's module and optimized again there. The closed loop's body inlined
    the chain's articulated-body and composite-body passes (a call that binds the kernel model
    and the ABA workspace costs more reference counting than a two-link's ABA): they were 11 000
    of its 16 400 IR statements, and the reverse and flatness maps compiled the ABA once more
    inside :func:`~flexjoint._kernels.aba_into`. Compiled once, on their own, they are cached
    once, the callers' compiles shrink (the loop body's to 6 100 statements), and a first run can
    compile them on the other core (:mod:`flexjoint._warmup`) while it compiles its loop.

How
    The functions (:data:`FUNCTIONS`) are ``numba.cfunc`` s of two machine words,
    ``void f(table, flag)``: the address of a *table* (int64, :data:`SLOTS`: the kernel model's
    kind and, for each of its 15 arrays and of the call's own arrays, the address and the shape;
    :func:`fill_table`, :func:`fill_jets_table`) and a flag. They rebuild the arrays from the
    table as views, which carry no reference count (an intrinsic, :func:`_unpacker`), and run
    :mod:`flexjoint._kernels.passes` or :mod:`flexjoint._kernels.jets` (the same source as
    before, so the same arithmetic in the same order: the same bits; ``tests/test_kernels.py``
    holds them to the passes compiled in place). Compiled code calls them with
    :func:`aba_call` … :func:`closed_jets_call` (a table on the stack, filled, and the call: one
    intrinsic) or, on a table filled before (the loop's), :func:`call_chain_aba` and
    :func:`call_chain_crba`: a load of the function's address from an int64 array of this module
    that LLVM knows by the name :data:`SLOTS_SYMBOL` (registered when the module is imported;
    the JIT linker resolves it when a caller's machine code is loaded, so cached code holds no
    address of another process) and an indirect call. An address still 0 is resolved on the spot
    (:func:`resolve`, called back with the GIL); drivers resolve before they run
    (:func:`flexjoint.simulate.loop._run_chunk`). A caller fills a table once, from arrays that
    outlive the calls (the loop: :func:`table_into` into its workspace on each entry;
    :func:`~flexjoint._kernels.aba_into`: on its stack) and then calls as often as it likes.

The jets (:func:`flexjoint._kernels.jets.chain_id_jets`, :func:`~flexjoint._kernels.jets.closed_id_jets`)
are two functions so that a run compiles only the one its robot needs: the chain's recursion is
4–5 s of compile, the closed forms' 2–2.5 s, and as part of every flatness map (forward and
reverse) they were compiled, and optimized again, in each.

The module must be imported before code that calls the functions is compiled or loaded from
the cache (the kernels' package imports it).
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading

import llvmlite.binding as ll
import numpy as np
from llvmlite import ir
from numba import cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

from .jets import chain_id_jets, closed_id_jets
from .passes import aba_chain_passes, crba_chain_passes, rnea_chain_passes
from .model import CHAIN, LAYOUT, KernelModel

__all__ = ["SLOTS", "SLOTS_SYMBOL", "FUNCTIONS", "fill_table", "fill_jets_table", "table_into",
           "call_chain_aba", "call_chain_crba", "aba_call", "crba_call", "rnea_call", "chain_jets_call",
           "closed_jets_call", "needed", "resolve", "resolved"]

#: Table slots per array: its address and up to three dimensions.
_PER_ARRAY = 4
#: Arrays in a table: the kernel model's 15, then the call's ``q, v, tau, s, out`` and the ABA
#: workspace's 8 (:func:`flexjoint._kernels.aba_workspace`).
_ARRAYS = 15 + 5 + 8
#: Length of one table (int64): the kernel model's kind, then the arrays.
SLOTS = 1 + _PER_ARRAY * _ARRAYS


def _store_arrays(context, builder, base, arrays):
    """Store ``arrays`` (``(slot, numba type, value, dims)``: ``dims`` the dimensions to store, by
    index) into the table at ``base`` (an ``i64*``): each one's address and those dimensions.
    Reads the arrays' structures in place: no reference is taken (a numba-level fill binds each
    array to a variable, an incref and a decref each)."""
    word = ir.IntType(64)

    def store(index, value):
        builder.store(value, cgutils.gep(builder, base, index))

    for slot, ty, value, dims in arrays:
        ary = context.make_array(ty)(context, builder, value)
        o = 1 + _PER_ARRAY * slot
        store(o, builder.ptrtoint(ary.data, word))
        shape = cgutils.unpack_tuple(builder, ary.shape, ty.ndim)
        for j, d in enumerate(dims):
            store(o + 1 + j, shape[d])
    return store


def _model_arrays(builder, km_type, km):
    """The kernel model's arrays as :func:`_store_arrays` entries (slots 0–14, field order)."""
    return [(k - 1, km_type[k], builder.extract_value(km, k), tuple(range(km_type[k].ndim)))
            for k in range(1, len(km_type))]


def _store_kind(context, builder, store, km_type, km):
    store(0, context.cast(builder, builder.extract_value(km, 0), km_type[0], types.int64))


def _table_arrays(builder, types_, values):
    """:func:`_store_arrays` entries of ``(km, q, v, tau, s, out, ws)``."""
    km_t, q_t, v_t, tau_t, s_t, out_t, ws_t = types_
    km_v, q_v, v_v, tau_v, s_v, out_v, ws_v = values
    arrays = _model_arrays(builder, km_t, km_v)
    arrays += [(15, q_t, q_v, (0,)), (16, v_t, v_v, (0,)), (17, tau_t, tau_v, (0,)), (18, s_t, s_v, (0,)),
               (19, out_t, out_v, (0, out_t.ndim - 1))]
    arrays += [(20 + j, ws_t[j], builder.extract_value(ws_v, j), tuple(range(ws_t[j].ndim)))
               for j in range(len(ws_t))]
    return arrays


def _jets_arrays(builder, types_, values):
    """:func:`_store_arrays` entries of ``(km, qj, sj, out)``."""
    km_t, qj_t, sj_t, out_t = types_
    km_v, qj_v, sj_v, out_v = values
    return _model_arrays(builder, km_t, km_v) + [(15, qj_t, qj_v, (0, 1)), (16, sj_t, sj_v, (0, 1)),
                                                  (19, out_t, out_v, (0, 1))]


def _fill(context, builder, base, entries, km_t, km_v):
    _store_kind(context, builder, _store_arrays(context, builder, base, entries), km_t, km_v)


@intrinsic
def fill_table(typingctx, tab, km, q, v, tau, s, out, ws):
    """Fill ``tab`` (:data:`SLOTS`,) int64 with the kernel model ``km``, the call's arrays and the
    ABA workspace ``ws``; a call then reads and writes these arrays, which must outlive it.

    ``q, v, tau`` (n,) link position, velocity, joint torque (the RNEA: the acceleration);
    ``s`` (nb,) body mass scales; ``out``: ``q̈`` (n,) for the ABA, ``M`` (n, n) for the CRBA
    (which reads neither ``v`` nor ``tau``), the torque (n,) for the RNEA: its rows and last
    dimension (slot 19). An intrinsic: loads and stores, no reference counting, one IR statement
    for its caller's compile."""
    sig = types.void(tab, km, q, v, tau, s, out, ws)

    def codegen(context, builder, signature, args):
        base = context.make_array(signature.args[0])(context, builder, args[0]).data
        _fill(context, builder, base, _table_arrays(builder, signature.args[1:], args[1:]), signature.args[1], args[1])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def fill_jets_table(typingctx, tab, km, qj, sj, out):
    """Fill ``tab`` (:data:`SLOTS`,) int64 for the jets' C functions (what :func:`chain_jets_call`
    and :func:`closed_jets_call` fill on the stack): the kernel model ``km``, the jets ``qj``
    (K+3, n) of q and ``sj`` (K+1, nb) of the mass scales, and ``out`` (K+1, n), the jets of ID
    (slots 15, 16, 19); all C-contiguous, outliving the call. An intrinsic, as
    :func:`fill_table`."""
    sig = types.void(tab, km, qj, sj, out)

    def codegen(context, builder, signature, args):
        base = context.make_array(signature.args[0])(context, builder, args[0]).data
        _fill(context, builder, base, _jets_arrays(builder, signature.args[1:], args[1:]), signature.args[1], args[1])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, error_model="numpy")
def table_into(tab, km, q, v, tau, s, out, ws):
    """:func:`fill_table` as a call: for a caller that fills its tables once, before its loop
    (its own code then stays small)."""
    fill_table(tab, km, q, v, tau, s, out, ws)


def _km_type():
    """The numba type of a :class:`~flexjoint._kernels.model.KernelModel` of C-ordered views."""
    dtypes = {"i": types.int64, "f": types.float64}
    fields = [types.int64] + [types.Array(dtypes[f.buffer], f.ndim, "C") for f in LAYOUT[1:]]
    return types.NamedTuple(fields, KernelModel)


_F2, _F3 = (types.Array(types.float64, d, "C") for d in (2, 3))
#: The ABA workspace's arrays (:func:`flexjoint._kernels.aba_workspace`), slots 20–27.
_WS = types.Tuple((_F2, _F2, _F2, _F3, _F2, _F2, _F2, _F2))


def _unpacker(arrays, workspace: bool):
    """A compiled-code intrinsic ``unpack(table)``: the table at address ``table`` as views (no
    reference counts), ``(km, *arrays, ws)``: the kernel model (slots 0–14), the arrays
    ``arrays`` (``(slot, ndim)``, float64) and, with ``workspace``, the ABA workspace. One
    statement of the C function's IR, where ``numba.carray`` views were 850–1 300."""
    km_t = _km_type()
    out_t = [km_t] + [types.Array(types.float64, ndim, "C") for _, ndim in arrays] + ([_WS] if workspace else [])

    @intrinsic
    def unpack(typingctx, table):
        sig = types.Tuple(out_t)(types.intp)

        def codegen(context, builder, signature, args):
            word = ir.IntType(64)
            base = builder.inttoptr(args[0], word.as_pointer())

            def load(index):
                return builder.load(cgutils.gep(builder, base, index))

            def view(slot, ty):
                o = 1 + _PER_ARRAY * slot
                ary = context.make_array(ty)(context, builder)
                item = context.get_data_type(ty.dtype)
                itemsize = context.get_constant(types.intp, context.get_abi_sizeof(item))
                shape = [load(o + 1 + j) for j in range(ty.ndim)]
                strides, step = [None] * ty.ndim, itemsize
                for j in reversed(range(ty.ndim)):  # C order
                    strides[j] = step
                    step = builder.mul(step, shape[j])
                populate_array(ary, data=builder.inttoptr(load(o), item.as_pointer()), shape=shape,
                               strides=strides, itemsize=itemsize, meminfo=None)
                return ary._getvalue()

            km = context.make_tuple(builder, km_t, [load(0)] + [view(k, t) for k, t in enumerate(km_t[1:])])
            values = [km] + [view(slot, ty) for (slot, _), ty in zip(arrays, out_t[1:])]
            if workspace:
                values.append(context.make_tuple(builder, _WS, [view(20 + j, t) for j, t in enumerate(_WS)]))
            return context.make_tuple(builder, signature.return_type, values)

        return sig, codegen

    return unpack


#: ``(km, q, v, tau, s, out (n,), ws)``: the ABA's and the RNEA's table (:func:`fill_table`).
_unpack_vector = _unpacker([(15, 1), (16, 1), (17, 1), (18, 1), (19, 1)], workspace=True)
#: ``(km, q, s, M (n, n), ws)``: the CRBA's table.
_unpack_matrix = _unpacker([(15, 1), (18, 1), (19, 2)], workspace=True)
#: ``(km, qj, sj, out)``: the jets' table (:func:`fill_jets_table`).
_unpack_jets = _unpacker([(15, 2), (16, 2), (19, 2)], workspace=False)


def _chain_aba(table, grav):
    """``q̈ = M(q)⁻¹ (τ − C(q, v) v − G(q))`` of a chain (gravity when ``grav`` ≠ 0) on the
    arrays of the table at address ``table`` (:func:`table_into`; ``out`` the (n,) q̈)."""
    km, q, v, tau, s, qdd, ws = _unpack_vector(table)
    aba_chain_passes(km, q, v, tau, s, grav != 0, ws, qdd)


def _chain_crba(table, unused):
    """``M(q)`` of a chain into the (n, n) ``out`` of the table at address ``table``."""
    km, q, s, M, ws = _unpack_matrix(table)
    crba_chain_passes(km, q, s, ws, M)


def _chain_rnea(table, grav):
    """``τ = M(q) a + C(q, v) v + G(q)`` of a chain (gravity when ``grav`` ≠ 0) on the arrays of
    the table at address ``table`` (:func:`table_into`: ``tau`` the acceleration, ``out`` τ)."""
    km, q, v, a, s, tau, ws = _unpack_vector(table)
    rnea_chain_passes(km, q, v, a, s, grav != 0, ws, tau)


def _chain_jets(table, grav):
    """The jets of a chain's ID (gravity when ``grav`` ≠ 0) on the table at address ``table``
    (:func:`fill_jets_table`)."""
    km, qj, sj, out = _unpack_jets(table)
    chain_id_jets(km, qj, sj, grav != 0, out)


def _closed_jets(table, grav):
    """The jets of a closed-form two-link's ID on the table at address ``table``."""
    km, qj, sj, out = _unpack_jets(table)
    closed_id_jets(km, qj, sj, grav != 0, out)


#: The functions' addresses in this process (by :data:`FUNCTIONS`' slots, 0 until
#: :func:`resolve`) and, in slot :data:`_CALLBACK`, the address of :data:`_RESOLVE`; compiled
#: callers read them through the linker name :data:`SLOTS_SYMBOL`.
_N_ADDRESSES = 8
_CALLBACK = _N_ADDRESSES - 1
_ADDRESSES = np.zeros(_N_ADDRESSES, np.int64)
SLOTS_SYMBOL = "flexjoint_chain_calls"
_lock = threading.Lock()
_compiled: list = []  # the cfuncs, kept alive with their code


#: The functions by name: slot in :data:`_ADDRESSES` and Python function.
FUNCTIONS = {"aba": (0, _chain_aba), "crba": (1, _chain_crba), "rnea": (2, _chain_rnea),
             "jets": (3, _chain_jets), "closed-jets": (4, _closed_jets)}


#: What each use of the kernels calls, for a chain (the closed-form two-links: only their jets):
#: the loop's plant and ``M_0`` (``"loop"``), its O(n) α0 products (``"alpha0-recursive"``), the
#: reverse and the forward flatness maps.
_NEEDS = {"loop": ("aba", "crba"), "alpha0-recursive": ("aba", "rnea"), "reverse": ("aba", "jets"),
          "forward": ("jets", "rnea")}


def needed(kinds, *uses: str) -> tuple[str, ...]:
    """The functions (:data:`FUNCTIONS`' names, each once) that ``uses`` (``"loop"``,
    ``"alpha0-recursive"``, ``"reverse"``, ``"forward"``) call on kernel models of these
    ``kinds`` (an int or ints: :data:`flexjoint._kernels.model.CHAIN` or a closed form)."""
    kinds = (kinds,) if np.ndim(kinds) == 0 else tuple(kinds)
    out: list[str] = []
    for use in uses:
        for kind in kinds:
            if kind == CHAIN:
                out += _NEEDS[use]
            elif use in ("reverse", "forward"):
                out.append("closed-jets")
    return tuple(dict.fromkeys(out))


def resolve(*names: str) -> None:
    """Compile (or load from the cache) the C functions ``names`` (:data:`FUNCTIONS`; all when
    none is given) and publish their addresses, once per process; from then on a call from
    compiled code is a load and an indirect call.

    Compiled callers resolve a function themselves on its first call (through
    :data:`_RESOLVE`, with the GIL), so calling this is never needed for correctness; a driver
    calls it *after* compiling its own code and before running it (a first run then compiles its
    loop first, and a compile helper may have compiled some of these meanwhile; Ctrl-C lands in
    Python, not in a callback from compiled code)."""
    for name in names or tuple(FUNCTIONS):
        slot, fn = FUNCTIONS[name]  # KeyError: a programming error, not a user's
        if _ADDRESSES[slot]:
            continue
        with _lock:
            if not _ADDRESSES[slot]:
                compiled = cfunc(types.void(types.intp, types.intp), cache=True, error_model="numpy")(fn)
                _compiled.append(compiled)
                _ADDRESSES[slot] = compiled.address


def resolved(*names: str) -> bool:
    """Whether the functions ``names`` (all when none is given) are resolved in this process."""
    return all(_ADDRESSES[FUNCTIONS[name][0]] for name in names or tuple(FUNCTIONS))


def _resolve_from_compiled_code(which: int) -> int:
    try:
        resolve(next(name for name, (slot, _) in FUNCTIONS.items() if slot == which))
    except BaseException:  # noqa: BLE001 - a callback cannot raise into compiled code
        import traceback

        traceback.print_exc()
        sys.stderr.write("flexjoint: a compiled dynamics function could not be compiled; exiting\n")
        sys.stderr.flush()
        os._exit(70)
    return int(_ADDRESSES[which])


_RESOLVE = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)(_resolve_from_compiled_code)
_ADDRESSES[_CALLBACK] = ctypes.cast(_RESOLVE, ctypes.c_void_p).value
ll.add_symbol(SLOTS_SYMBOL, _ADDRESSES.ctypes.data)


def _emit_call(builder, which, table, flag):
    """An indirect call of the C function ``void f(intptr_t, intptr_t)`` whose address is slot
    ``which`` of :data:`SLOTS_SYMBOL` (resolved by name when the caller's code is loaded; an
    address still 0 is resolved first, through the callback)."""
    word = ir.IntType(64)
    mod = builder.module
    slots = mod.globals.get(SLOTS_SYMBOL)
    if slots is None:
        slots = ir.GlobalVariable(mod, ir.ArrayType(word, _N_ADDRESSES), SLOTS_SYMBOL)  # a declaration
    zero, at = ir.Constant(ir.IntType(32), 0), ir.Constant(ir.IntType(32), which)
    slot = builder.gep(slots, [zero, at], inbounds=True)
    with builder.if_then(builder.icmp_unsigned("==", builder.load(slot), word(0)), likely=False):
        cb_slot = builder.gep(slots, [zero, ir.Constant(ir.IntType(32), _CALLBACK)], inbounds=True)
        cb = builder.inttoptr(builder.load(cb_slot), ir.FunctionType(word, [word]).as_pointer())
        builder.call(cb, [word(which)])
    fn = builder.inttoptr(builder.load(slot), ir.FunctionType(ir.VoidType(), [word, word]).as_pointer())
    builder.call(fn, [table, flag])


def _caller(which: int):
    """A compiled-code intrinsic ``call(table, flag)``: :func:`_emit_call` of the function in slot
    ``which`` on a table filled before (:func:`fill_table`, :func:`table_into`)."""

    @intrinsic
    def call(typingctx, table, flag):
        sig = types.void(types.intp, types.intp)

        def codegen(context, builder, signature, args):
            _emit_call(builder, which, args[0], args[1])
            return context.get_dummy_value()

        return sig, codegen

    return call


def _filling_caller(which: int, jets: bool):
    """A compiled-code intrinsic ``call(km, q, v, tau, s, out, ws, flag)`` (``jets``:
    ``call(km, qj, sj, out, flag)``): a table on the caller's stack filled with ``km`` and the
    arrays (:func:`fill_table`, :func:`fill_jets_table`), then :func:`_emit_call` of the function
    in slot ``which``. One statement of the caller's IR, so the arrays it is given are alive
    until the call has returned (a fill and a call as two statements let numba free a temporary
    array between them: its last use was the fill)."""

    def codegen(context, builder, signature, args):
        table = cgutils.alloca_once(builder, ir.IntType(64), size=SLOTS)
        entries = (_jets_arrays if jets else _table_arrays)(builder, signature.args[:-1], args[:-1])
        _fill(context, builder, table, entries, signature.args[0], args[0])
        _emit_call(builder, which, builder.ptrtoint(table, ir.IntType(64)), args[-1])
        return context.get_dummy_value()

    if jets:
        @intrinsic
        def call_jets(typingctx, km, qj, sj, out, flag):
            return types.void(km, qj, sj, out, flag), codegen

        return call_jets

    @intrinsic
    def call(typingctx, km, q, v, tau, s, out, ws, flag):
        return types.void(km, q, v, tau, s, out, ws, flag), codegen

    return call


#: ``call_chain_aba(table, grav)``: the chain's ABA from compiled code.
call_chain_aba = _caller(0)
#: ``call_chain_crba(table, 0)``: the chain's CRBA from compiled code.
call_chain_crba = _caller(1)

#: ``aba_call(km, q, v, tau, s, qdd, ws, grav)``, ``crba_call(km, q, q, q, s, M, ws, 0)``,
#: ``rnea_call(km, q, v, a, s, tau, ws, grav)``: fill a table on the stack and call the chain's
#: ABA, CRBA or RNEA (the arguments of :func:`fill_table` and the flag).
aba_call = _filling_caller(0, jets=False)
crba_call = _filling_caller(1, jets=False)
rnea_call = _filling_caller(2, jets=False)
#: ``chain_jets_call(km, qj, sj, out, grav)``, ``closed_jets_call(…)``: the same for the jets of
#: ID (the arguments of :func:`fill_jets_table` and the flag).
chain_jets_call = _filling_caller(3, jets=True)
closed_jets_call = _filling_caller(4, jets=True)
