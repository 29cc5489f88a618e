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
from .._kernels import CHAIN

__all__ = ["FIRST_COMPILE_S", "needs_compile", "compile_plan", "kinds_of", "say_if_compiling"]

#: What a command compiles → its first compile [s], measured on the 2-core development machine
#: (2026-12-25, 16:37–16:51 UTC, load 1.4–1.9, an empty cache): the simulator, 19.0–24.8 s for
#: ``flexjoint simulate --duration 1`` (a fresh clone and the work tree; the machine's speed varies
#: by up to 1.5× within the hour), 31–33 s for the whole ``flexjoint reproduce``; the flatness
#: map, 19.1 s for ``flexjoint design ur5 …``. Wall time grows with the load.
FIRST_COMPILE_S = {"simulator": 30, "flatness map": 20}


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


def compile_plan(what: str = "simulator", starts: Sequence[str] = ("rest",), kinds: Sequence[int] | None = None
                 ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """What a first run of ``what`` compiles where: ``(here, helper)``, the groups of
    :mod:`flexjoint._warmup` this process compiles before its runs, and those the helper
    compiles on the other core meanwhile, in order.

    ``starts``: the runs' starts in run order (``"reference"`` needs the forward flatness map);
    ``kinds``: the runs' kernel-model kinds, one per start (:data:`flexjoint._kernels.CHAIN` or
    a closed form; ``None``: both, a chain first), which decide the C functions
    (:mod:`flexjoint._kernels.calls`). A run compiles anything else it needs itself, after the
    code that calls it.

    The simulator: here the loop (the longest compile) and, for a chain, its CRBA (and its RNEA
    when a chain's run starts on the reference: the forward map's); in the helper first what the first
    run needs (the forward map when it starts on the reference, a chain's ABA before it, the
    reverse map of its ξ and the jets of ID after it), then the rest (a chain's ABA, which its
    loop needs first, the other kind's jets, the forward map for a later start on the
    reference). Compiled alone on the
    2-core EPYC (2026-12-25), the loop takes 11–19 s, the ABA 8–13 s, the CRBA 5–7 s, the
    reverse map 5 s, the jets 5–6 s (chain) and 2–3 s (closed form), the forward map 4.5 s.
    The flatness map (``flexjoint design``): the command compiles its maps; the helper the jets
    and the chain's RNEA they call.
    """
    starts = list(starts)
    runs = list(zip(starts, [CHAIN] * len(starts) if kinds is None else kinds))
    kinds = (CHAIN, -1) if kinds is None else tuple(dict.fromkeys(kinds))
    chain = CHAIN in kinds

    def jets(kind):
        return "chain-jets" if kind == CHAIN else "closed-jets"

    if what == "flatness map":
        return (), tuple(dict.fromkeys(jets(k) for k in kinds)) + (("chain-rnea",) if chain else ())
    first_ref, any_ref = starts[:1] == ["reference"], "reference" in starts
    chain_ref = any(start == "reference" and kind == CHAIN for start, kind in runs)
    first = kinds[0] if kinds else CHAIN
    here = ("loop",) + (("chain-crba",) if chain else ()) + (("chain-rnea",) if chain_ref else ())
    helper = ((("flat-map",) if first_ref else ()) + (("chain-aba",) if first == CHAIN else ())
              + ("reverse", jets(first)) + (("chain-aba",) if chain else ()) + tuple(jets(k) for k in kinds)
              + (("flat-map",) if any_ref else ()))
    return here, tuple(dict.fromkeys(helper))


def kinds_of(cases) -> list[int] | None:
    """The kernel-model kind of each case's robot, in run order (each robot loaded once, as the runs load it:
    :func:`flexjoint.experiments.robot_for`); ``None`` (both kinds) when one does not load, which
    its run then reports."""
    from ..experiments import robot_for  # lazy: the simulator's modules: not at start-up

    kinds: dict[str, int] = {}
    try:
        for case in cases:
            if case.robot not in kinds:
                kinds[case.robot] = robot_for(case).kernel_model.kind
    except Exception:  # noqa: BLE001 - only the compile's plan depends on it; the run reports the error
        return None
    return [kinds[case.robot] for case in cases]


def say_if_compiling(what: str = "simulator", starts: Sequence[str] = ("rest",), kinds: Sequence[int] | None = None
                     ) -> bool:
    """Print ``flexjoint: compiling the <what> (first run only, about N s)`` on stderr when
    :func:`needs_compile`, start the helper that compiles its part of :func:`compile_plan` on
    the other core (the run waits for those where it needs them:
    :func:`flexjoint._warmup.wait_for`), and compile this process's part meanwhile; returns
    whether it did."""
    if not needs_compile(what):
        return False
    here, helper = compile_plan(what, starts, kinds)
    _warmup.start(helper, wait=True)
    print(f"flexjoint: compiling the {what} (first run only, about {FIRST_COMPILE_S[what]} s)", file=sys.stderr,
          flush=True)
    _warmup.compile_groups(here)
    return True
