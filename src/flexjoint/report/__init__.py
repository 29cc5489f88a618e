r"""Renderers and the writer of the paper reproduction (``flexjoint reproduce``).

Input: the reproduction's findings, a :class:`flexjoint.experiments.findings.Findings`.
Renderers only format the values they are given — they load no robot, run no case and compute
no statistic (the findings did, once); :func:`render` builds every output in memory and
:func:`write` writes them as one set, each file atomically.

Files: ``table2.csv``, ``table2.json``, ``runs.csv``, ``investigation.json``, ``ablations.csv``
/ ``ablations.json`` (with ablations), ``metadata.json`` (:mod:`.files`);
``fig{3,4,5,6}_<scheme>_<kind>_<plant>.png`` (the paper's Figures 3–6 per plant) and
``investigation_printed.png`` (:mod:`.figures`); ``report.md`` (:mod:`.markdown`,
:mod:`~flexjoint.report.investigation`).
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

from .._io import ResultSet
from ..plots import figure_png
from .figures import Figures, figures, investigation_figure
from .files import (ablation_rows, ablations_csv, investigation_data, json_text, metadata, runs_csv, table2_csv,
                    table2_rows)
from .markdown import report_markdown

if TYPE_CHECKING:  # type hints only: the renderers never import the computing side
    from ..experiments.findings import Findings

__all__ = ["Figures", "table2_rows", "table2_csv", "investigation_data", "ablation_rows", "ablations_csv",
           "figures", "investigation_figure", "metadata", "report_markdown", "pngs", "render", "write"]


def render(f: "Findings", *, images: bool = True) -> dict[str, bytes | str]:
    """Every output file's content (file name → text or PNG bytes), nothing written; without
    ``images`` the PNGs are left out (the text still names them)."""
    out: dict[str, bytes | str] = {}
    out["table2.json"] = json_text(table2_rows(f))
    out["table2.csv"] = table2_csv(f)
    out["runs.csv"] = runs_csv(f)
    figs = figures(f)
    drawn = [item for items in figs.by_plant.values() for item in items]
    drawn += [figs.investigation] if figs.investigation is not None else []
    if images:
        out.update(zip((name for name, _, _ in drawn), pngs([draw for _, draw, _ in drawn])))
    if f.checks:
        out["investigation.json"] = json_text(investigation_data(f))
    if f.ablations:
        out["ablations.json"] = json_text(ablation_rows(f))
        out["ablations.csv"] = ablations_csv(f)
    meta = metadata(f, list(out) + [name for name, _, _ in drawn])
    out["metadata.json"] = json_text(meta)
    out["report.md"] = report_markdown(f, figs, meta)
    return out


#: The figures' draw functions while :func:`pngs` renders them on forked processes (a forked
#: child inherits them: nothing is pickled but the index and the PNG bytes).
_DRAWS: list = []


def _png_of(i: int) -> bytes:
    return figure_png(_DRAWS[i]())


def _forkable() -> bool:
    """Whether figures may be drawn on two forked processes: Linux (fork is the safe default
    there; macOS's system frameworks are not fork-safe, Windows has no fork) with two usable
    cores. The children only draw (matplotlib and NumPy): the OpenMP runtime the parent may have
    started (Pinocchio), which a forked child must not use, stays unused there; the run pools
    spawn their workers for that reason (:mod:`flexjoint.experiments.executors`)."""
    if not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2:
        return False
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


def pngs(draws: list) -> list[bytes]:
    """The PNG bytes of each ``draw()`` (a function returning a matplotlib Figure), in order.

    On Linux with two usable cores the figures are drawn on two forked processes (the same
    bytes: each figure is drawn the same way, only elsewhere; 9 figures of a reproduction in
    3.4 s instead of 5.1 s on 2 cores); anywhere else, or if the processes cannot
    be started, one after the other here.
    """
    if len(draws) < 2 or not _forkable():
        return [figure_png(d()) for d in draws]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    _DRAWS[:] = draws
    try:
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_png_of, range(len(draws))))
    except (BrokenProcessPool, OSError):  # no processes (limits) or one died: draw them here
        return [figure_png(d()) for d in draws]
    finally:
        _DRAWS.clear()


def write(files: dict[str, bytes | str], out: str | os.PathLike) -> list[str]:
    """Write rendered files into ``out`` as one set (:class:`flexjoint._io.ResultSet`, kind
    ``"reproduce"``): staged in a hidden folder and moved into place at the end, so a failed or
    interrupted write leaves ``out`` as it was; files of an earlier reproduce set that this one
    does not write (``*_printed.png`` after a ``--plant physical`` run) are removed and named on
    stderr. Returns the names written."""
    with ResultSet(out, argument="--out", kind="reproduce") as rs:
        for name, data in files.items():
            if isinstance(data, str):
                rs.write_text(name, data)
            else:
                rs.write_bytes(name, data)
    if rs.removed:
        print(f"flexjoint reproduce: removed {len(rs.removed)} file(s) of the earlier reproduce set "
              f"in {out} that this run does not write: {', '.join(map(str, rs.removed))}",
              file=sys.stderr)
    return list(files)
