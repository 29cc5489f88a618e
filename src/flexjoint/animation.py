"""A picture of the motion: an animated GIF of a closed-loop run, drawn from its link positions.

Each frame shows the arm at the logged link positions ``q`` (solid), the arm at the reference
``q_r`` (dashed), and the spring deflection ``θ − q`` of every joint as a bar [rad, or m for a
prismatic joint], on a fixed scale over the run so that a growing deflection is seen growing.

The arm is drawn as segments between joint origins (Pinocchio's forward kinematics of the link
side; the closed-form two-links from their lengths ``l1, l2``), each leaf body ending at the farthest of
its centre of mass and the frames it carries (a tool frame, the link's end). The view is the plane
in which the arm moves most: the two principal
directions of every drawn point over the run, turned so that the world's ``+z`` points up when it
lies in that plane. Frames are sampled evenly in time (a time-lapse for long runs); the title gives
the simulated time.

The GIF is written by matplotlib's Pillow writer (Pillow is a matplotlib dependency), to a
temporary file beside ``path`` that replaces ``path`` only once complete.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from tqdm.auto import tqdm

from .errors import InvalidArgument, InvalidArgumentType
from .links import ClosedFormLinks, LinkModel, PinocchioLinks
from .loading import load_links

__all__ = ["animate", "ArmDrawing"]

FloatArray = NDArray[np.float64]


class ArmDrawing:
    """The segments of an arm's drawing at a configuration, in world coordinates [m].

    Parameters
    ----------
    links : LinkModel
        The link side (``robot.links``): Pinocchio or a closed-form two-link.
    """

    def __init__(self, links: LinkModel) -> None:
        if not isinstance(links, (PinocchioLinks, ClosedFormLinks)):
            raise InvalidArgumentType("robot", f"expected a flexjoint robot or link model, got {type(links).__name__}")
        self.links = links
        self.n = int(links.n)
        if isinstance(links, PinocchioLinks):
            self._model = links.model
            self._data = links.model.createData()
            parents = list(links.model.parents)
            children = set(parents[1:])
            # segments parent joint origin → joint origin, then each leaf joint to the farthest of
            # its body's centre of mass and the frames it carries (a tool frame, the link's end)
            self._pairs = [(parents[i], i) for i in range(1, links.model.njoints)
                           if np.linalg.norm(links.model.jointPlacements[i].translation) > 0]
            self._tips = [(i, self._tip(i)) for i in range(1, links.model.njoints) if i not in children]

    def _tip(self, joint: int) -> FloatArray:
        """The drawn end of a leaf joint's body, in the joint's frame [m]."""
        model = self._model
        points = [np.asarray(model.inertias[joint].lever, dtype=float)]
        points += [np.asarray(f.placement.translation, dtype=float) for f in model.frames
                   if f.parentJoint == joint]
        return max(points, key=lambda p: float(np.linalg.norm(p)))

    def segments(self, q: FloatArray) -> FloatArray:
        """Segment end points at ``q``, shape ``(S, 2, 3)`` [m]."""
        q = np.asarray(q, dtype=float)
        if isinstance(self.links, ClosedFormLinks):
            p = self.links.params
            if self.links.kind == "paper-printed":  # the printed model's absolute second angle
                a1, a2 = q[0], q[1]
            else:
                a1, a2 = q[0], q[0] + q[1]
            e1 = np.array([p["l1"] * np.cos(a1), p["l1"] * np.sin(a1), 0.0])
            e2 = e1 + np.array([p["l2"] * np.cos(a2), p["l2"] * np.sin(a2), 0.0])
            return np.array([[np.zeros(3), e1], [e1, e2]])
        pin.forwardKinematics(self._model, self._data, q)
        o = self._data.oMi
        segs = [[o[a].translation.copy(), o[b].translation.copy()] for a, b in self._pairs]
        segs += [[o[i].translation.copy(), o[i].act(lever)] for i, lever in self._tips
                 if np.linalg.norm(lever) > 0]
        return np.array(segs, dtype=float)


def _view(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(origin, axes (2, 3))``: the plane of the largest spread of ``points`` (N, 3), its
    vertical axis the one nearer to world z, pointing up."""
    origin = points.mean(axis=0)
    _, sv, vt = np.linalg.svd(points - origin, full_matrices=False)
    axes = vt[:2] if sv.size >= 2 and sv[1] > 1e-9 * max(sv[0], 1e-300) else np.array([[1.0, 0, 0], [0, 0, 1.0]])
    if abs(axes[0, 2]) > abs(axes[1, 2]):
        axes = axes[::-1]
    if axes[1, 2] < 0:
        axes = axes * np.array([[1.0], [-1.0]])
    return origin, axes


def _links_of(robot: Any, result: Any) -> LinkModel:
    """The link side to draw: ``robot`` (a robot or link model), else the one the result names."""
    if robot is None:
        settings = result.meta.get("settings") or {}
        source = settings.get("source") or result.meta.get("robot")
        if not isinstance(source, str):
            raise InvalidArgument("robot", "the result does not name its robot; pass robot=")
        lock = settings.get("lock") or ()
        if any("=" in item for item in lock):
            lock = {k: (float(v) if s else None) for k, s, v in (item.partition("=") for item in lock)}
        return load_links(None if source == "two-link" else source, lock=lock if lock else ())
    return getattr(robot, "links", robot)


def animate(result: Any, path: str | os.PathLike, robot: Any = None, *, fps: float = 20.0,
            max_frames: int = 200, progress: bool | None = False) -> tuple[Path, int]:
    """Write an animated GIF of a run: the arm at ``q`` and at the reference, and ``θ − q``.

    Parameters
    ----------
    result : SimulationResult
        The run (``flexjoint.simulate`` or ``SimulationResult.from_npz``).
    path : path-like
        The GIF to write (replaced atomically).
    robot : FlexibleJointRobot or LinkModel, optional
        The arm to draw; default: the robot the result names (``meta["settings"]["source"]`` and
        its locked joints, as ``flexjoint simulate`` records them, else ``meta["robot"]``).
    fps : float
        Frames per second of the GIF (> 0).
    max_frames : int
        At most this many frames (≥ 2), sampled evenly over the run.
    progress : bool or None
        A progress bar over the frames on stderr (tqdm; None: when stderr is a terminal).

    Returns
    -------
    path : Path
        The GIF written.
    frames : int
        Its number of frames.

    Raises
    ------
    InvalidArgument
        A robot whose joint count differs from the result's, bad ``fps`` / ``max_frames``, or a
        result with fewer than 2 samples.
    """
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise InvalidArgument("fps", f"must be a number > 0, got {fps!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 2:
        raise InvalidArgument("max_frames", f"must be an integer ≥ 2, got {max_frames!r}")
    t = np.asarray(result.t, dtype=float)
    if t.size < 2:
        raise InvalidArgument("result", f"has {t.size} sample(s); an animation needs at least 2")
    drawing = ArmDrawing(_links_of(robot, result))
    if drawing.n != result.n:
        raise InvalidArgument("robot", f"has {drawing.n} joints but the result has {result.n}")
    frames = _frame_indices(t, fps, max_frames)
    figure = _render(result, drawing, frames)
    return _write(figure, path, fps, len(frames), progress), len(frames)


def _frame_indices(t: FloatArray, fps: float, max_frames: int) -> FloatArray:
    """Sample indices evenly spread in time: real time where it fits in ``max_frames``."""
    count = int(min(max_frames, max(2, round((t[-1] - t[0]) * fps) + 1)))
    idx = np.searchsorted(t, np.linspace(t[0], t[-1], count), side="left")
    return np.unique(np.minimum(idx, t.size - 1))


def _render(result: Any, drawing: ArmDrawing, frames: FloatArray) -> tuple:
    """The figure, its artists and their per-frame update (not yet written)."""
    q, qr = np.asarray(result.q), np.asarray(result.ref)[:, 0, :]
    defl = np.asarray(result.theta) - q
    arm = np.array([drawing.segments(q[k]) for k in frames])
    ref = np.array([drawing.segments(qr[k]) for k in frames])
    origin, axes = _view(np.concatenate([arm.reshape(-1, 3), ref.reshape(-1, 3)]))
    arm2, ref2 = (arm - origin) @ axes.T, (ref - origin) @ axes.T
    fig = Figure(figsize=(8, 4.2), layout="constrained")  # no pyplot: no global state, no display
    FigureCanvasAgg(fig)
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 1.2]})
    span = np.concatenate([arm2.reshape(-1, 2), ref2.reshape(-1, 2)])
    lo, hi = span.min(axis=0), span.max(axis=0)
    pad = 0.08 * max(float((hi - lo).max()), 1e-6)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("in-plane axis 1 [m]")
    ax.set_ylabel("in-plane axis 2 [m]")
    arm_lines = [ax.plot([], [], "-o", color="C0", lw=3.0, ms=4)[0] for _ in range(arm2.shape[1])]
    ref_lines = [ax.plot([], [], "--", color="C1", lw=1.5, zorder=3)[0] for _ in range(ref2.shape[1])]
    base = arm2[0, 0, 0]  # the first segment starts at the base, which does not move
    ax.plot([base[0]], [base[1]], "ks", ms=8, zorder=4)
    ax.legend([arm_lines[0], ref_lines[0]], ["arm (q)", "reference (q_r)"], loc="upper right", fontsize=8)
    title = ax.set_title("")
    names = [str(j) for j in result.joint_names]
    bars = bx.bar(range(len(names)), defl[frames[0]], color="C3")
    limit = float(np.abs(defl[frames]).max()) or 1.0
    bx.set_ylim(-1.1 * limit, 1.1 * limit)
    bx.set_xticks(range(len(names)), names, rotation=60, fontsize=7)
    bx.set_title("spring deflection θ − q [rad]", fontsize=9)
    bx.axhline(0.0, color="0.3", lw=0.8)

    def update(i: int):
        for line, seg in zip(arm_lines, arm2[i], strict=True):
            line.set_data(seg[:, 0], seg[:, 1])
        for line, seg in zip(ref_lines, ref2[i], strict=True):
            line.set_data(seg[:, 0], seg[:, 1])
        for bar, h in zip(bars, defl[frames[i]], strict=True):
            bar.set_height(h)
        title.set_text(f"{result.meta.get('robot', '')}  t = {float(result.t[frames[i]]):.2f} s")
        return [*arm_lines, *ref_lines, *bars, title]

    return fig, update


def _write(figure: tuple, path: str | os.PathLike, fps: float, count: int, progress: bool | None) -> Path:
    """Save the animation to a temporary GIF beside ``path``, then move it into place."""
    fig, update = figure
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".gif", dir=target.parent or ".")
    os.close(fd)
    bar = None
    try:
        anim = FuncAnimation(fig, update, frames=count, blit=False)
        if progress is not False:
            bar = tqdm(total=count, desc="animate", unit="frame", disable=None if progress is None else False)
        anim.save(tmp, writer=PillowWriter(fps=fps),
                  progress_callback=(lambda i, total: bar.update(1)) if bar is not None else None)
        os.replace(tmp, target)
    finally:
        if bar is not None:
            bar.close()
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target
