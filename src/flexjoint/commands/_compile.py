"""The one-line note of a command whose run is about to compile the simulator.

numba compiles flexjoint's kernels on their first call and caches them on disk
(:mod:`flexjoint._numba_cache`); a command that runs the closed loop (``simulate``, ``sweep``,
``reproduce``) or the design (``design``: the flatness map) on a fresh install, or after an edit
of their sources, spends a minute or more compiling with nothing on screen. Before it runs, such
a command asks the cache whether those compiled versions are there
(:func:`flexjoint._numba_cache.cached_versions`: the index numba reads, for these sources and
this machine; not a guess from timing) and says so on stderr when they are not.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from .. import _numba_cache, _warmup, flatness

__all__ = ["FIRST_COMPILE_S", "needs_compile", "helper_groups", "say_if_compiling"]

#: What a command compiles → its first compile [s], measured on the 2-core development machine in
#: fresh clones: the simulator, 28.9–37.0 s for ``flexjoint simulate --duration 1`` (the compile
#: helper on, 2026-12-25; the machine's speed varies by up to 1.5× within the hour); the
#: flatness map, 32 s of CPU for ``flexjoint design ur5 …``. Wall time grows with the load.
FIRST_COMPILE_S = {"simulator": 40, "flatness map": 30}


def _kernels(what: str) -> tuple:
    """The compiled entry points a command calls (each compiles the kernels it calls into
    itself): the simulator's loop over a chunk and its reverse flatness map of the true ξ; the
    design's forward flatness map (the reference torque, a batch; one sample)."""
    from ..simulate import loop  # lazy: CLI start-up

    if what == "simulator":
        return loop._run_periods_plain, flatness._reverse_batch
    return flatness._forward_batch, flatness._forward_nominal0


def needs_compile(what: str = "simulator") -> bool:
    """Whether the next call of ``what`` (:data:`FIRST_COMPILE_S`) in this process compiles (an
    entry point without a cached version for these sources and this machine)."""
    return any(_numba_cache.cached_versions(f) == 0 for f in _kernels(what))


#: What the helper process (:mod:`flexjoint._warmup`) compiles on the second core meanwhile: the
#: chain's CRBA (which the loop calls once it is compiled; the run compiles the ABA itself after
#: its loop), then the simulator's reverse map (the true ξ after the run).
WARMUP_GROUPS = {"simulator": ("chain-crba", "reverse"), "flatness map": ()}
#: What the helper leaves to the run when it also compiles the flatness map (a run starts on the
#: reference): the run compiles the CRBA after its loop and the ABA, and the map, which a run
#: waits for, is ready that much sooner (cold ``reproduce``, 2026-12-25 14:22–14:27 UTC: with the
#: CRBA in the helper, 57.3 / 49.6 / 59.3 s against 49.0 / 53.1 / 46.6 s for the code before).
RUN_COMPILES_WITH_MAPS = ("chain-crba",)
#: What the helper compiles first when a run starts on the reference (``start = "reference"``:
#: the flatness map; a start at rest needs no compiled code, :func:`flexjoint.simulate.initial_state`).
REFERENCE_START_GROUPS = ("flat-map",)
#: What the command's own process compiles first, before its run needs it: the loop, the longest
#: compile, on structures built without the flatness map, while the helper compiles the maps.
FIRST_GROUPS = {"simulator": ("loop",), "flatness map": ()}


def helper_groups(what: str = "simulator", starts: Sequence[str] = ("rest",)) -> tuple[str, ...]:
    """The groups the helper compiles for runs of ``what`` with these ``starts``, in its order:
    :data:`WARMUP_GROUPS`, and :data:`REFERENCE_START_GROUPS` (without
    :data:`RUN_COMPILES_WITH_MAPS`) when a run starts on the reference, first when the first run
    does."""
    starts = list(starts)
    groups = WARMUP_GROUPS[what]
    if what == "simulator" and "reference" in starts:
        # the flatness map is the helper's longest group: the run compiles the CRBA itself then
        groups = tuple(g for g in groups if g not in RUN_COMPILES_WITH_MAPS)
        groups = (REFERENCE_START_GROUPS + groups if starts[0] == "reference"
                  else groups + REFERENCE_START_GROUPS)
    return groups


def say_if_compiling(what: str = "simulator", starts: Sequence[str] = ("rest",)) -> bool:
    """Print ``flexjoint: compiling the <what> (first run only, about N s)`` on stderr when
    :func:`needs_compile`, start the helper that compiles :data:`WARMUP_GROUPS` on the other core
    (and :data:`REFERENCE_START_GROUPS` when ``"reference"`` is among the runs' ``starts``, in
    run order: first when the first run starts there, else last; the run waits for those where
    it needs them: :func:`flexjoint._warmup.wait_for`), and compile :data:`FIRST_GROUPS` here
    meanwhile; returns whether it did."""
    if not needs_compile(what):
        return False
    _warmup.start(helper_groups(what, starts), wait=True)
    print(f"flexjoint: compiling the {what} (first run only, about {FIRST_COMPILE_S[what]} s)", file=sys.stderr,
          flush=True)
    _warmup.compile_groups(FIRST_GROUPS[what])
    return True
