"""The metric column names of a results table, built and parsed here and nowhere else.

A results row (``flexjoint sweep``, ``flexjoint reproduce``; :meth:`flexjoint.metrics.RunMetrics.row`)
has, for joints named ``q1 … qn`` (1-based) and windows ``[t0, t1)`` [s] written
``{t0:g}_{t1:g}`` (:func:`window_label`):

``iae_<w>_q<j>``, ``itae_<w>_q<j>``, ``sat_<w>_q<j>``
    per window and joint (:data:`WINDOW_METRICS`);
``max_abs_error_last_1s_q<j>``, ``max_abs_tau_cmd_q<j>``, ``chattering_q<j>``
    per joint over the run (:data:`JOINT_METRICS`);
``t_end``
    once per row.

``{x:g}`` never writes an underscore, so a name splits back into its parts unambiguously
(:func:`parse`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable, Sequence

__all__ = ["WINDOW_METRICS", "JOINT_METRICS", "T_END", "Column", "window_label", "column",
           "metric_columns", "parse", "select", "windows_of", "joints_of"]

#: Metrics with one column per window and joint: ∫|e| dt [rad·s], ∫(t − t0)|e| dt [rad·s²], the
#: share of the window's samples where the torque saturated.
WINDOW_METRICS = ("iae", "itae", "sat")
#: Metrics with one column per joint: max |e| over the last second [rad], max |τ_cmd| [N·m],
#: the chattering index [N·m/s].
JOINT_METRICS = ("max_abs_error_last_1s", "max_abs_tau_cmd", "chattering")
#: The simulated time a run reached [s].
T_END = "t_end"

_NAME = re.compile(r"^(?P<metric>{})_(?:(?P<window>[^_]+_[^_]+)_)?q(?P<joint>[1-9][0-9]*)$".format(
    "|".join(sorted(WINDOW_METRICS + JOINT_METRICS, key=len, reverse=True))))


@dataclass(frozen=True)
class Column:
    """A parsed metric column name.

    Attributes
    ----------
    metric : str
        One of :data:`WINDOW_METRICS` or :data:`JOINT_METRICS`.
    joint : int
        Joint index, 0-based (the name's ``q<j>`` is ``joint + 1``).
    window : str or None
        The window label (``"0_10"``) of a per-window metric, else None.
    """

    metric: str
    joint: int
    window: str | None = None

    @property
    def name(self) -> str:
        """The column name back (``parse(c.name) == c``)."""
        return f"{self.metric}_{self.window}_q{self.joint + 1}" if self.window else f"{self.metric}_q{self.joint + 1}"


def window_label(window: Sequence[float]) -> str:
    """``(0.0, 10.0)`` → ``"0_10"``: a window ``[t0, t1)`` [s] as it appears in column names."""
    return f"{float(window[0]):g}_{float(window[1]):g}"


def column(metric: str, j: int, window: Sequence[float] | None = None) -> str:
    """The column of ``metric`` for joint index ``j`` (0-based), e.g. ``iae_0_10_q1``.

    Raises
    ------
    ValueError
        ``metric`` unknown, or a per-window metric without a window (or the reverse).
    """
    if metric in WINDOW_METRICS and window is not None:
        return Column(metric, int(j), window_label(window)).name
    if metric in JOINT_METRICS and window is None:
        return Column(metric, int(j)).name
    raise ValueError(f"no column for metric {metric!r} with window {window!r}; per window: "
                     f"{', '.join(WINDOW_METRICS)}; per joint: {', '.join(JOINT_METRICS)}")


def metric_columns(windows: Iterable[Sequence[float]], n: int) -> list[str]:
    """All metric columns of a row with these windows on an ``n``-joint robot, in table order:
    per window the per-window metrics (each over the joints), then the per-joint metrics, then
    :data:`T_END`."""
    cols = [column(m, j, w) for w in windows for m in WINDOW_METRICS for j in range(n)]
    cols += [column(m, j) for m in JOINT_METRICS for j in range(n)]
    return cols + [T_END]


def parse(name: str) -> Column | None:
    """The parts of a metric column name; None for any other column (``case_id``, ``t_end``, a
    case field, …)."""
    m = _NAME.match(name)
    if m is None:
        return None
    window = m["window"]
    if (m["metric"] in WINDOW_METRICS) != (window is not None):
        return None
    return Column(m["metric"], int(m["joint"]) - 1, window)


def select(names: Iterable[str], metric: str, windows: Iterable[str] | None = None) -> list[str]:
    """The columns among ``names`` of ``metric`` (optionally only those whose window label is in
    ``windows``), in their order."""
    keep = None if windows is None else set(windows)
    out = []
    for name in names:
        c = parse(name)
        if c is not None and c.metric == metric and (keep is None or c.window in keep):
            out.append(name)
    return out


def windows_of(names: Iterable[str]) -> list[str]:
    """The window labels of the per-window columns among ``names``, in first-seen order."""
    seen: dict[str, None] = {}
    for name in names:
        c = parse(name)
        if c is not None and c.window is not None:
            seen[c.window] = None
    return list(seen)


def joints_of(names: Iterable[str]) -> list[int]:
    """The joint indices (0-based) of the metric columns among ``names``, sorted."""
    return sorted({c.joint for c in map(parse, names) if c is not None})
