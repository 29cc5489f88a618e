"""``flexjoint animate RESULT.npz --out FILE.gif``: an animated GIF of a run's motion
(:func:`flexjoint.animation.animate`)."""

from __future__ import annotations

import argparse

from .. import _io
from ..errors import InvalidArgument
from ._robot_args import links_from_args, lock_item, positive_float, positive_int


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``animate`` on the ``flexjoint`` parser."""
    p = subparsers.add_parser(
        "animate",
        help="an animated GIF of a run's motion (from result.npz)",
        description=(
            "Draw a run written by 'flexjoint simulate' (its result.npz) as an animated GIF: the "
            "arm at the logged link positions q (solid), the arm at the reference q_r (dashed), "
            "and each joint's spring deflection theta - q as a bar on a fixed scale. The view is "
            "the plane in which the arm moves most; frames are spread evenly over the run (a "
            "time-lapse for long runs), the title gives the simulated time. The robot is the one "
            "the result names, unless --robot is given."
        ),
    )
    p.add_argument("result", metavar="RESULT", help="a result.npz of flexjoint simulate")
    p.add_argument("--out", required=True, metavar="FILE", help="the GIF to write (.gif)")
    p.add_argument("--robot", default=None, metavar="R",
                   help="the arm to draw (default: the one the result names)")
    p.add_argument("--lock", nargs="+", type=lock_item, default=(), metavar="JOINT[=POS]",
                   help="joints locked in the run (with --robot)")
    p.add_argument("--fps", type=positive_float, default=20.0, metavar="F",
                   help="frames per second of the GIF (default 20)")
    p.add_argument("--max-frames", type=positive_int, default=200, metavar="N",
                   help="at most N frames, spread evenly over the run (default 200, at least 2)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a progress bar over the frames on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=run, gravity=None, inertia="warn")
    return p


def run(args: argparse.Namespace) -> int:
    """Check the result, the robot and the output path, then draw and write; exit code."""
    if args.max_frames < 2:
        raise InvalidArgument("--max-frames", f"must be at least 2, got {args.max_frames}")
    from ..animation import animate  # lazy: CLI start-up (matplotlib, for this command only)
    from ..simulate import SimulationResult  # lazy: CLI start-up

    result = SimulationResult.from_npz(args.result)
    links = links_from_args(args) if args.robot is not None else None
    if links is not None and links.n != result.n:
        raise InvalidArgument("--robot", f"'{args.robot}' has {links.n} joints but {args.result} has {result.n}")
    path = _io.check_output_file(args.out, "--out", suffixes=(".gif",))
    frames = animate(result, path, links, fps=args.fps, max_frames=args.max_frames,
                     progress=args.progress)[1]
    print(f"{args.out}: {frames} frames of '{result.meta.get('robot', '?')}' over "
          f"{float(result.t[0]):g}–{float(result.t[-1]):g} s")
    return 0
