"""Figures of a closed-loop run, laid out as the paper's Figures 3–6 (matplotlib, Agg backend).

- :func:`tracking_figure` — Fig. 3 (ADRC) / Fig. 4 (proposed): (a) link positions ``q`` against
  the references ``q_r``, (b) tracking errors ``e = q_r − q``, (c) applied torques ``τ``.
- :func:`estimates_figure` — Fig. 5 (ADRC) / Fig. 6 (proposed): (a) ``Λ_0 = q`` and ``Λ̂_0``,
  (b)–(d) ``Λ̂_1 … Λ̂_3`` against the true ``q̇, q̈, q⃛`` (``result.true_jets``, the reverse
  flatness map of the logged state), (e) ``ξ̂_0`` against the true ``ξ = q⁗ − α_0 τ``.

Both take a :class:`~flexjoint.simulate.SimulationResult` and return a
:class:`matplotlib.figure.Figure` built without pyplot (no global state, no display needed);
:func:`save_figure` writes it atomically. Importing this module does not change the user's
matplotlib backend: figures are rendered with the Agg canvas explicitly.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._io import atomic_open

__all__ = ["tracking_figure", "estimates_figure", "save_figure", "figure_png"]

#: Line colours per joint (true/reference dashed in the same colour, estimates/measured solid).
_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")


def _new_figure(rows: int, height: float) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(9.0, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    return fig, axes


def _color(j: int) -> str:
    return _COLORS[j % len(_COLORS)]


def _title(result, what: str) -> str:
    meta = getattr(result, "meta", {}) or {}
    obs = meta.get("observer", {}) or {}
    parts = [what, f"robot {meta.get('robot', '?')}", f"law {meta.get('controller', '?')}"]
    if obs:
        parts.append(f"GPIO m={obs.get('m', '?')} ({obs.get('discretization', '?')})")
    if "start" in meta:
        parts.append(f"start {meta['start']}")
    if result.status != "ok":
        parts.append("STOPPED: " + result.status)
    return " — ".join(str(p) for p in parts)


def _robust_ylim(ax, arrays, q: float = 0.5, pad: float = 0.15) -> bool:
    """Set y-limits to the [q, 100 − q] percentiles of the data (padded); True if data clipped."""
    data = np.concatenate([np.ravel(a)[np.isfinite(np.ravel(a))] for a in arrays])
    if data.size == 0:
        return False
    lo, hi = np.percentile(data, [q, 100.0 - q])
    full_lo, full_hi = data.min(), data.max()
    if hi <= lo:
        return False
    span = hi - lo
    lo, hi = lo - pad * span, hi + pad * span
    if full_lo >= lo and full_hi <= hi:
        return False
    ax.set_ylim(lo, hi)
    return True


def tracking_figure(result, *, joints=None) -> Figure:
    """Paper Fig. 3/4: (a) ``q`` vs ``q_r``, (b) ``e = q_r − q``, (c) applied ``τ``.

    Parameters
    ----------
    result : SimulationResult
        ``t`` (T,) [s], ``q`` (T, n) [rad], ``ref`` (T, 5, n), ``tau`` (T, n) [N·m].
    joints : sequence of int, optional
        Joints to draw (default all).

    Returns
    -------
    matplotlib.figure.Figure
        Three stacked axes sharing the time axis.
    """
    t = np.asarray(result.t, float)
    n = result.q.shape[1]
    joints = range(n) if joints is None else list(joints)
    names = list(result.joint_names)
    fig, (a, b, c) = _new_figure(3, 8.0)
    for j in joints:
        col = _color(j)
        a.plot(t, result.ref[:, 0, j], "--", color=col, lw=1.0, label=f"$q_{{r{j + 1}}}$")
        a.plot(t, result.q[:, j], "-", color=col, lw=0.8, alpha=0.8, label=f"$q_{{l{j + 1}}}$ ({names[j]})")
        b.plot(t, result.error[:, j], color=col, lw=0.8, label=f"$q_{{r{j + 1}}} - q_{{l{j + 1}}}$")
        c.plot(t, result.tau[:, j], color=col, lw=0.6, label=f"$\\tau_{j + 1}$")
    a.set_ylabel("position [rad]")
    a.set_title("(a) desired trajectories and link positions", loc="left", fontsize=9)
    b.set_ylabel("error [rad]")
    b.set_title("(b) tracking errors", loc="left", fontsize=9)
    c.set_ylabel("torque [N·m]")
    c.set_title("(c) control torques (applied, after saturation)", loc="left", fontsize=9)
    c.set_xlabel("t [s]")
    for ax in (a, b, c):
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    fig.suptitle(_title(result, "Tracking"), fontsize=9)
    return fig


def estimates_figure(result, *, joints=None, robust: bool = True) -> Figure:
    """Paper Fig. 5/6: GPIO estimates against their true values.

    (a) ``Λ_0`` (measured q) and ``Λ̂_0``; (b)–(d) ``Λ̂_1, Λ̂_2, Λ̂_3`` against the true
    ``q̇, q̈, q⃛`` (``result.true_jets[:, 1:4]``); (e) ``ξ̂_0`` against the true ξ.
    True values are dashed, estimates solid.

    Parameters
    ----------
    result : SimulationResult
        ``estimates`` (T, n, m+4), ``true_jets`` (T, 5, n), ``xi`` (T, n).
    joints : sequence of int, optional
        Joints to draw (default all).
    robust : bool
        Panels (b)–(e): y-limits from the 0.5–99.5 % percentiles of the drawn data, so that the
        start-up peaks (ξ reaches 10³–10⁴ rad/s⁴ in the first second from rest) do not flatten
        the rest; the panel title then says "(peaks clipped)". False: full range.

    Returns
    -------
    matplotlib.figure.Figure
        Five stacked axes sharing the time axis.
    """
    t = np.asarray(result.t, float)
    n = result.q.shape[1]
    joints = range(n) if joints is None else list(joints)
    fig, axes = _new_figure(5, 11.0)
    est = np.asarray(result.estimates, float)
    tj = np.asarray(result.true_jets, float)
    panels = [
        ("(a) link positions $\\Lambda_0$ and estimates $\\hat\\Lambda_0$", "[rad]", result.q, est[:, :, 0], ("\\Lambda", "0%d")),
        ("(b) $\\hat\\Lambda_1$ vs true $\\dot q$", "[rad/s]", tj[:, 1], est[:, :, 1], ("\\Lambda", "1%d")),
        ("(c) $\\hat\\Lambda_2$ vs true $\\ddot q$", "[rad/s²]", tj[:, 2], est[:, :, 2], ("\\Lambda", "2%d")),
        ("(d) $\\hat\\Lambda_3$ vs true $q^{(3)}$", "[rad/s³]", tj[:, 3], est[:, :, 3], ("\\Lambda", "3%d")),
        ("(e) $\\hat\\xi_0$ vs true $\\xi = q^{(4)} - \\alpha_0\\tau$", "[rad/s⁴]", result.xi, result.xi_hat, ("\\xi", "0%d")),
    ]
    for k, (ax, (title, unit, true, hat, sym)) in enumerate(zip(axes, panels)):
        drawn = []
        for j in joints:
            col = _color(j)
            base, sub = sym[0], sym[1] % (j + 1)
            ax.plot(t, true[:, j], "--", color=col, lw=1.0, label=f"${base}_{{{sub}}}$ (true)")
            ax.plot(t, hat[:, j], "-", color=col, lw=0.6, alpha=0.8, label=f"$\\hat{{{base}}}_{{{sub}}}$")
            drawn += [true[:, j], hat[:, j]]
        clipped = robust and k > 0 and _robust_ylim(ax, drawn)
        ax.set_title(title + ("  (peaks clipped)" if clipped else ""), loc="left", fontsize=9)
        ax.set_ylabel(unit)
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(result, "Estimates"), fontsize=9)
    return fig


def figure_png(fig: Figure, *, dpi: int = 110) -> bytes:
    """``fig`` rendered as PNG bytes (render first, write later: see :func:`save_figure`)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 110) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically (temporary file in the same directory, then
    :func:`os.replace`); returns the path."""
    with atomic_open(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)
