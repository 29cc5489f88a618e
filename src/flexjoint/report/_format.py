"""Number and table formatting shared by the reproduction's renderers (no computation: a
missing value prints as "—")."""

from __future__ import annotations

import csv
import io
import math
from typing import Iterable, Sequence

__all__ = ["num", "nums", "vec", "times", "joined_times", "wname", "wlabel", "seg_text", "md_table",
           "csv_text", "short_status", "pad"]


def num(x, nd: int = 4) -> str:
    """``x`` with ``nd`` decimals, or in exponent notation when tiny or large ("—" if missing)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    ax = abs(x)
    if ax != 0 and (ax < 10 ** -(nd - 1) or ax >= 1e4):
        return f"{x:.{max(nd - 2, 1)}e}"
    return f"{x:.{nd}f}"


def nums(v) -> str:
    """``[a, b]`` with :func:`num` per element ("—" for a missing vector)."""
    return "—" if v is None else "[" + ", ".join(num(x) for x in v) + "]"


def vec(v, fmt: str = "{:.4f}") -> str:
    """``[a, b]`` with ``fmt`` per element ("—" for a missing vector or a NaN element)."""
    if v is None:
        return "—"
    return "[" + ", ".join("—" if not math.isfinite(float(x)) else fmt.format(x) for x in v) + "]"


def times(r: float | None) -> str:
    """A ratio as "1.23" ("—" when missing)."""
    return "—" if r is None else f"{r:.2f}"


def joined_times(rs: Iterable[float | None]) -> str:
    """Per-joint ratios as "1.23× and 0.45×"."""
    return " and ".join(f"{times(r)}×" for r in rs)


def wname(w) -> str:
    """A window as "10–30 s"."""
    return f"{w[0]:g}–{w[1]:g} s"


def wlabel(w) -> str:
    """A window as "10_30" (column names)."""
    return f"{w[0]:g}_{w[1]:g}"


def seg_text(segs) -> str:
    """Stretches as "20.1–27.9 s, …" ("none" if empty)."""
    return ", ".join(f"{a:.1f}–{b:.1f} s" for a, b in segs) or "none"


def short_status(status: str) -> str:
    """"ok", or the first clause of why a run stopped."""
    return "ok" if status == "ok" else status.split(";")[0]


def pad(v: Sequence | None, n: int) -> list:
    """``v`` as a list, or ``n`` Nones when missing."""
    return list(v) if v is not None else [None] * n


def md_table(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def csv_text(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    """CSV text: floats with 6 significant digits, None as an empty cell."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return buf.getvalue()
