"""Rules every entry point shares, each written once: how many control periods a run has, how
much memory its log takes, and whether that fits.

``simulate``, ``Scenario``, ``Case`` and the command line call these; they differ only in how
they name the argument in the message (``duration`` in the API, ``--duration`` on the command
line).
"""

from __future__ import annotations

import math
import os

from . import _io
from .errors import InvalidArgument

__all__ = ["MAX_PERIODS", "MEMORY_SHARE", "MIN_LOG_ROWS", "periods", "log_rows", "check_log_rows",
           "log_bytes", "memory_budget", "check_log_memory"]

#: Most control periods a run may have (a sanity bound far beyond any run that fits in memory).
MAX_PERIODS = 10**12
#: Share of the available memory a run's log may plan to use.
MEMORY_SHARE = 0.5
#: Fewest logged samples a run may have: the metrics integrate between samples.
MIN_LOG_ROWS = 2


def periods(duration: float, dt: float, *, duration_arg: str = "duration",
            dt_arg: str = "dt") -> int:
    """The number of control periods of a run: ``duration / dt``, which must be a positive
    integer (to 1e-9 relative).

    Parameters
    ----------
    duration, dt : float
        Simulated time and control period [s], finite and > 0.
    duration_arg, dt_arg : str
        How the caller names them in a message (``"--duration"`` on the command line).

    Raises
    ------
    InvalidArgument
        Naming ``dt_arg`` (not finite and > 0) or ``duration_arg`` (not finite and > 0, not a
        whole number of periods, or more than :data:`MAX_PERIODS`).
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise InvalidArgument(dt_arg, f"must be a finite number of seconds > 0, got {dt!r}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InvalidArgument(duration_arg, f"must be a finite number of seconds > 0, got {duration!r}")
    ratio = duration / dt
    if ratio > MAX_PERIODS:
        raise InvalidArgument(duration_arg, f"{duration:g} s at {dt_arg} {dt:g} s is {ratio:.3g} "
                                            f"control periods, more than {MAX_PERIODS:.0e}")
    steps = round(ratio)
    if steps < 1 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidArgument(duration_arg, f"{duration:g} s is not a whole number of {dt_arg} "
                                            f"{dt:g} s periods; give a multiple of {dt_arg}")
    return int(steps)


def log_rows(steps: int, log_every: int) -> int:
    """Logged rows of a run of ``steps`` periods logged every ``log_every``-th (the first
    period included)."""
    return -(-int(steps) // int(log_every))


def check_log_rows(steps: int, log_every: int, *, duration: float, dt: float,
                   log_every_arg: str = "log_every", duration_arg: str = "duration",
                   dt_arg: str = "dt") -> int:
    """Refuse a ``log_every`` that leaves fewer than :data:`MIN_LOG_ROWS` logged samples of a
    run of ``steps`` periods (``duration`` [s] at ``dt`` [s]); returns the number of rows.

    Raises
    ------
    InvalidArgument
        Naming ``log_every_arg``, with the largest value that would do (or asking for a longer
        ``duration_arg`` when none would).
    """
    rows = log_rows(steps, log_every)
    if rows < MIN_LOG_ROWS:
        most = int(steps) - 1
        raise InvalidArgument(log_every_arg, (
            f"{log_every} logs {rows} sample of a run of {steps} control periods "
            f"({duration_arg} {duration:g} s, {dt_arg} {dt:g} s); the metrics need at least "
            f"{MIN_LOG_ROWS}: " + (f"use {log_every_arg} ≤ {most}" if most >= 1 else f"use a longer {duration_arg}")))
    return rows


def log_bytes(n: int, observer_states: int, steps: int, log_every: int) -> int:
    """Bytes (float64) a run allocates for its log and its result.

    Per logged row: the loop's log (t; x, 4n; τ_cmd, τ, S, τ_v, torque variation, n each; the
    observer state, n·N with N = m + 4 observer states), the result's copies of it, and the
    post-run reference and true jets (5n each) and ξ (n)::

        8 · rows · (2 (1 + 9n + nN) + 11n)
    """
    rows = log_rows(steps, log_every)
    per_row = 2 * (1 + 9 * n + n * observer_states) + 11 * n
    return 8 * rows * per_row


def memory_budget() -> float:
    """Bytes a run's log may use: :data:`MEMORY_SHARE` of the memory available now (Linux
    ``MemAvailable``), else of the physical memory, else 8 GB."""
    avail = _io.available_memory()
    if avail is None:
        try:
            avail = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return 8e9
    return MEMORY_SHARE * avail


def check_log_memory(n: int, observer_states: int, steps: int, log_every: int, *,
                     duration_arg: str = "duration", log_every_arg: str = "log_every") -> int:
    """Refuse a run whose log cannot fit (:func:`log_bytes` over :func:`memory_budget`); returns
    the bytes it needs.

    Raises
    ------
    InvalidArgument
        Naming ``duration_arg``, with the size, the budget and what to change.
    """
    need = log_bytes(n, observer_states, steps, log_every)
    budget = memory_budget()
    if need > budget:
        raise InvalidArgument(duration_arg, (
            f"{steps:.4g} control periods logged every {log_every} need about {need / 1e9:.3g} GB "
            f"for the log; {budget / 1e9:.3g} GB can be used here: shorten {duration_arg} or raise "
            f"{log_every_arg}"))
    return need
