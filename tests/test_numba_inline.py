"""numba's inliner as flexjoint installs it (:mod:`flexjoint._numba_inline`): the same compiled
functions, with each inlined function's IR copied once per scope and translated once per pass."""

from __future__ import annotations

import collections

import numpy as np
from numba import njit
from numba.core import untyped_passes

from flexjoint import _numba_inline


def _functions(tag: str):
    """A helper inlined at five sites of a function inlined at three sites of ``top`` (fresh
    functions each call: nothing compiled before)."""

    @njit(inline="always")
    def sq(x):
        return x * x + 1.0

    @njit(inline="always")
    def quad(a, x):
        a[0] += sq(x) + sq(x + 1.0) + sq(x + 2.0)
        a[1] += sq(x * 2.0) - sq(x)
        return a[0] - a[1]

    def top(a, x):
        return quad(a, x) + quad(a, x + 0.5) * quad(a, -x)

    top.__name__ = top.__qualname__ = f"top_{tag}"
    return njit(top)


def _translations(monkeypatch) -> collections.Counter:
    counts: collections.Counter = collections.Counter()
    original = untyped_passes.ExtractByteCode.run_pass

    def counting(self, state):
        counts[state.func_id.func_qualname.rsplit(".", 1)[-1]] += 1
        return original(self, state)

    monkeypatch.setattr(untyped_passes.ExtractByteCode, "run_pass", counting)
    return counts


def test_each_inlined_function_is_translated_once_per_pass(monkeypatch):
    assert _numba_inline.install()
    counts = _translations(monkeypatch)
    top = _functions("memo")
    a = np.zeros(2)
    got = top(a, 0.3)
    # numba's front end alone translates quad at each of its 3 sites and sq at each of the 15
    assert counts["quad"] == 1 and counts["sq"] == 1, counts
    ref_a = np.zeros(2)
    ref = top.py_func(ref_a, 0.3)  # the same arithmetic in Python
    assert got == ref and np.array_equal(a, ref_a)


def test_without_the_memo_the_front_end_runs_at_every_site_and_agrees(monkeypatch):
    from numba.core import inline_closurecall as ic

    assert _numba_inline.install()
    monkeypatch.setattr(ic.InlineWorker, "run_untyped_passes",
                        ic.InlineWorker.run_untyped_passes.__wrapped__)
    counts = _translations(monkeypatch)
    top = _functions("plain")
    a = np.zeros(2)
    got = top(a, 0.3)
    assert counts["quad"] == 3 and counts["sq"] >= 5, counts  # what the memo saves
    ref_a = np.zeros(2)
    assert got == top.py_func(ref_a, 0.3) and np.array_equal(a, ref_a)
