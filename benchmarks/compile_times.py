"""What a first run compiles: numba's compile events per function, for one CLI command.

Usage (an empty cache: delete the package's ``__pycache__`` folders first; with a warm cache
nothing compiles)::

    find src -name __pycache__ -exec rm -rf {} +
    python benchmarks/compile_times.py simulate --robot paper-printed --duration 2 --no-progress --out /tmp/ct

Prints the command's wall time and, per compiled function, its compile time *inclusive* of the
functions it compiles on the way (a callee compiled for a caller is counted in both; an
``inline="always"`` callee is compiled again inside each caller and counted only there).
docs/ARCHITECTURE.md holds the table this printed.
"""

from __future__ import annotations

import sys
import time
import warnings

from numba.core import event

#: compile seconds per function (module.qualname), one entry per compiled signature
COMPILES: dict[str, list[float]] = {}


class _Recorder(event.Listener):
    """Pairs each ``numba:compile`` start with its end (keyed by dispatcher and argument types)."""

    def __init__(self) -> None:
        self.started: dict[tuple[int, str], float] = {}

    def on_start(self, e: event.Event) -> None:
        self.started[id(e.data["dispatcher"]), str(e.data["args"])] = time.perf_counter()

    def on_end(self, e: event.Event) -> None:
        key = (id(e.data["dispatcher"]), str(e.data["args"]))
        seconds = time.perf_counter() - self.started.pop(key, time.perf_counter())
        fn = e.data["dispatcher"].py_func
        COMPILES.setdefault(f"{fn.__module__}.{fn.__qualname__}", []).append(seconds)


def main(argv: list[str], top: int = 25) -> int:
    warnings.simplefilter("ignore")
    event.register("numba:compile", _Recorder())
    t0 = time.perf_counter()
    from flexjoint.cli import main as cli

    rc = cli(argv)
    print(f"total {time.perf_counter() - t0:.1f} s (exit {rc})")
    for name, seconds in sorted(COMPILES.items(), key=lambda kv: -sum(kv[1]))[:top]:
        print(f"{sum(seconds):7.2f} s  {len(seconds):2d}× {name}")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
