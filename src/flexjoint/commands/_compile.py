"""The one-line note of a command whose run is about to compile the simulator.

numba compiles flexjoint's kernels on their first call and caches them on disk
(:mod:`flexjoint._numba_cache`); a command that runs the closed loop on a fresh install (or after
an edit of the loop's sources) spends a minute or more compiling with nothing on screen. Before
it runs, such a command asks the cache whether the loop's compiled versions are there
(:func:`flexjoint._numba_cache.cached_versions`: the index numba reads, for these sources and
this machine; not a guess from timing) and says so on stderr when they are not.
"""

from __future__ import annotations

import sys

__all__ = ["FIRST_COMPILE_S", "needs_compile", "say_if_compiling"]

#: The simulator's first compile [s of CPU]: on the 2-core development machine a fresh copy of the
#: package (tests/test_numba_cache.py makes one) spent 84 s of user CPU on ``flexjoint simulate
#: --robot paper-printed --duration 0.2``, compile and a second, cached run included; its wall
#: time grows with the load of the machine (4.5 to 15 min with both cores shared by other work).
FIRST_COMPILE_S = 90


def _simulator_kernels() -> tuple:
    """The compiled entry points a closed-loop run calls: the loop over a chunk and the reverse
    flatness map of the true ξ (each compiles the kernels it calls into itself)."""
    from .. import flatness, simulate  # the simulator's modules: only when a command runs

    return simulate._run_chunk, flatness._reverse_batch


def needs_compile() -> bool:
    """Whether the next closed-loop run in this process compiles (a kernel entry point without a
    cached version for these sources and this machine)."""
    from .. import _numba_cache

    return any(_numba_cache.cached_versions(f) == 0 for f in _simulator_kernels())


def say_if_compiling() -> bool:
    """Print ``flexjoint: compiling the simulator (first run only, about N s)`` on stderr when
    :func:`needs_compile`; returns whether it did."""
    if not needs_compile():
        return False
    print(f"flexjoint: compiling the simulator (first run only, about {FIRST_COMPILE_S} s)", file=sys.stderr,
          flush=True)
    return True
