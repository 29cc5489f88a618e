"""The loop's structures in two flat buffers, for a compiled call per control period that costs
little to make (:class:`flexjoint.control_loop.ControlLoop`).

Calling compiled code with the structures (``LoopModel``, ``LoopState``, ``LoopLog``,
``SignalGrid``, ``LoopWorkspace``: about a hundred arrays) costs more than a period's arithmetic
on a small arm: behind a typed list (one argument) the dispatch resolves the list's type (≈ 1.8 µs)
and every array taken out of it is reference-counted on the way in and out (≈ 2 µs more). Here
every array of the structures is moved into one float64 and one int64 buffer, the Python side keeps
NumPy views of them (the same memory), and the compiled side rebuilds the structures from the two
buffers as ``numba.carray`` views, which carry no reference count: one call per period then
dispatches two arrays and an integer.

The rebuilding function is generated from the structures' fields (:func:`source`, written to
:mod:`flexjoint.simulate._flat_period` and compiled and cached like any module); it depends on the
fields' types only (every arm has the same), and ``tests/test_control_loop.py`` checks that the
committed module is what :func:`source` writes today; after a change of a structure's fields,
``python -m flexjoint.simulate.flat`` writes it again.

Layout: ``ibuf`` begins with a header, one slot (or ``1 + ndim`` for an array) per field in field
order (an array: its offset in its buffer and its shape; an integer or a flag: its value; a float:
its position in ``fbuf``); the int64 arrays' data follows the header; ``fbuf`` holds the float64
arrays' data and then the float scalars.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .. import _kernels as _k

__all__ = ["Flat", "flatten", "source", "GENERATED"]

#: The generated module (:func:`source`).
GENERATED = Path(__file__).with_name("_flat_period.py")


# the pointers the generated module's views are built on (its imports name them here)
f64_at, i64_at = _k.f64_at, _k.i64_at


class Flat(NamedTuple):
    """Two buffers and the structures as NumPy views of them (the same memory)."""

    fbuf: np.ndarray
    ibuf: np.ndarray
    structures: tuple


def _walk(value: Any, visit) -> Any:
    """``visit(kind, value)`` for each leaf of ``value`` in field order, rebuilding the tuples
    (namedtuples keep their class) from what ``visit`` returns."""
    if isinstance(value, np.ndarray):
        if value.dtype == np.float64:
            return visit("f", value)
        if value.dtype == np.int64:
            return visit("i", value)
        raise TypeError(f"a loop structure holds a {value.dtype} array; only float64 and int64 are flattened")
    if isinstance(value, tuple):
        parts = [_walk(v, visit) for v in value]
        return type(value)(*parts) if hasattr(value, "_fields") else tuple(parts)
    if isinstance(value, (bool, np.bool_)):
        return visit("b", value)
    if isinstance(value, (int, np.integer)):
        return visit("n", value)
    if isinstance(value, (float, np.floating)):
        return visit("x", value)
    raise TypeError(f"a loop structure holds a {type(value).__name__}; it cannot be flattened")


def flatten(structures: tuple) -> Flat:
    """The structures' arrays copied into two buffers, and the structures again as views of them."""
    header: list = []
    fsize = isize = 0

    def count(kind, v):
        nonlocal fsize, isize
        if kind == "f":
            header.append(("f", v, fsize))
            fsize += v.size
        elif kind == "i":
            header.append(("i", v, isize))
            isize += v.size
        else:
            header.append((kind, v, None))
        return v

    _walk(structures, count)
    nheader = sum(1 + v.ndim if k in "fi" else 1 for k, v, _ in header)
    nfloat = sum(1 for k, _, _ in header if k == "x")
    fbuf = np.empty(fsize + nfloat)
    ibuf = np.empty(nheader + isize, dtype=np.int64)
    h, fs = 0, fsize
    for kind, v, off in header:
        if kind == "f":
            fbuf[off:off + v.size] = v.ravel()
        elif kind == "i":
            off += nheader
            ibuf[off:off + v.size] = v.ravel()
        if kind in "fi":
            ibuf[h] = off
            ibuf[h + 1:h + 1 + v.ndim] = v.shape
            h += 1 + v.ndim
        elif kind == "x":
            fbuf[fs] = float(v)
            ibuf[h] = fs
            fs += 1
            h += 1
        else:
            ibuf[h] = int(v)
            h += 1
    leaves = iter(header)

    def view(kind, v):
        _, _, off = next(leaves)
        if kind == "f":
            return fbuf[off:off + v.size].reshape(v.shape)
        if kind == "i":
            return ibuf[nheader + off:nheader + off + v.size].reshape(v.shape)
        return v

    return Flat(fbuf, ibuf, _walk(structures, view))


def source(structures: tuple) -> str:
    """The module :data:`GENERATED`: ``rebuild(fbuf, ibuf)`` for structures of these types, and
    ``measured_period(fbuf, ibuf, i)`` (one controller period, ``PH_CONTROL`` of
    :func:`flexjoint.simulate.loop._run_periods`, on them, after a check that the measured ``q``
    is finite)."""
    classes: dict[type, str] = {}
    h = 0

    def expr(value) -> str:
        nonlocal h
        if isinstance(value, np.ndarray):
            at = "f64_at(fa, ibuf[{}])" if value.dtype == np.float64 else "i64_at(ia, ibuf[{}])"
            shape = ", ".join(f"ibuf[{h + 1 + d}]" for d in range(value.ndim))
            text = f"carray({at.format(h)}, ({shape},))"
            h += 1 + value.ndim
            return text
        if isinstance(value, tuple):
            inner = ", ".join(expr(v) for v in value)
            if hasattr(value, "_fields"):
                name = classes.setdefault(type(value), type(value).__name__)
                return f"{name}({inner})"
            return f"({inner},)"
        h += 1
        if isinstance(value, (bool, np.bool_)):
            return f"ibuf[{h - 1}] != 0"
        if isinstance(value, (int, np.integer)):
            return f"ibuf[{h - 1}]"
        return f"fbuf[ibuf[{h - 1}]]"

    body = [expr(s) for s in structures]
    by_module: dict[str, set[str]] = {}
    for c, n in classes.items():
        by_module.setdefault(c.__module__, set()).add(n)
    lines = [
        '"""Generated by flexjoint.simulate.flat.source (do not edit): the loop\'s structures rebuilt',
        "from two flat buffers as views without reference counts, and one controller period on them.",
        '"""',
        "",
        "# ruff: noqa: E501, I001",
        "import numpy as np",
        "from numba import carray, njit",
        "",
        "from flexjoint.simulate.flat import f64_at, i64_at",
        "from flexjoint.simulate.loop import PH_CONTROL, _run_periods",
        "from flexjoint.simulate.structures import C_PERIOD, C_ROW, ST_NONFINITE, ST_OK",
    ]
    for module in sorted(by_module):
        lines.append(f"from {module} import {', '.join(sorted(by_module[module]))}")
    lines += [
        "",
        "",
        '@njit(cache=True, error_model="numpy", inline="always")',
        "def rebuild(fbuf, ibuf):",
        "    fa, ia = fbuf.ctypes.data, ibuf.ctypes.data",
        "    return (",
    ]
    lines += [f"        {b}," for b in body]
    lines += [
        "    )",
        "",
        "",
        '@njit(cache=True, error_model="numpy")',
        "def measured_period(fbuf, ibuf, i):",
        '    """One controller period (``PH_CONTROL``) of a loop without a log whose measured ``q`` was',
        "    just written into the state: ``ST_NONFINITE`` (and nothing done) when it is not finite.\"\"\"",
        "    model, state, log, grid, ws = rebuild(fbuf, ibuf)",
        "    x = state.x",
        "    finite = True",
        "    for j in range(ws.y.shape[0]):",
        "        finite = finite and np.isfinite(x[j])",
        "    if not finite:",
        "        return ST_NONFINITE",
        "    state.counters[C_ROW] = 0",
        "    status = _run_periods(model, state, log, grid, ws, i, i + 1, np.int64(PH_CONTROL))",
        "    state.counters[C_PERIOD] += status == ST_OK",
        "    return status",
        "",
    ]
    return "\n".join(lines)


def _write_generated() -> Path:
    """Write :data:`GENERATED` from the structures a two-link
    :class:`~flexjoint.control_loop.ControlLoop` holds (every arm's have the same types), built
    the way it builds them but without compiling its period (which runs the generated code)."""
    from ..experiments import Case, build  # lazy: the experiments sit above this module
    from . import drivers, external, prepare  # lazy: the loop sits above this module

    s = build(Case(robot="two-link", scenario="nominal", duration=0.01, compute_xi=False))
    opts = prepare._options(1, 1, 0.0, 0.0, float("inf"), None, "stop", 2, False, False)
    run = prepare._prepare(s.robot, s.controller, s.scenario, s.observer, s.dt, s.dt,
                           np.zeros(4 * s.robot.n), None, 0, opts)
    log = external.ring_log(s.robot.n, run.observer.order)
    GENERATED.write_text(source((run.model, run.state, log, drivers._grid(run, 2, 0), run.ws)))
    return GENERATED


if __name__ == "__main__":  # python -m flexjoint.simulate.flat: regenerate after a structure changed
    print(f"wrote {_write_generated()}")
