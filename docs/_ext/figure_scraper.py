"""A sphinx-gallery image scraper for matplotlib figures made without pyplot.

flexjoint's plots (:mod:`flexjoint.plots`, ``SimulationResult.plot``) build
``matplotlib.figure.Figure`` objects directly, so that they work headless and in threads; the
gallery's default matplotlib scraper only sees figures that pyplot manages. After each code
block this scraper saves every ``Figure`` bound to a name of the example's globals that it has
not saved before (pyplot's figures are left to the default scraper), in order of first appearance.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure
from sphinx_gallery.scrapers import figure_rst

_SEEN = "_flexjoint_figures_seen"


def scrape(block: Any, block_vars: dict, gallery_conf: dict, **kwargs: Any) -> str:
    """Save the example's new pyplot-free figures and return their reST.

    Parameters
    ----------
    block : tuple
        The code block just run (unused).
    block_vars : dict
        sphinx-gallery's state of the example: its globals and the image path iterator.
    gallery_conf : dict
        The gallery configuration (for the source folder).
    **kwargs
        Ignored (sphinx-gallery's scraper interface).

    Returns
    -------
    str
        The reST of the images, or an empty string.
    """
    g = block_vars["example_globals"]
    seen = g.setdefault(_SEEN, set())
    paths = []
    for value in list(g.values()):
        if isinstance(value, Figure) and id(value) not in seen and value.canvas.manager is None:
            seen.add(id(value))
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=100)
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])
