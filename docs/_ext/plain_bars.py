"""Render the docstrings' plain-text absolute values and norms, ``|e|``, as written.

The docstrings write ``|e|``, ``|τ_cmd|``, ``|G(q = 0)|`` in plain text (readable in the source
and in ``help()``); reStructuredText reads ``|…|`` as a substitution reference and fails on it.
At ``autodoc-process-docstring`` each ``|…|`` pair outside an inline literal (``…``) is escaped
to ``\\|…\\|``, which renders as the two bars. Lines that start with ``|`` (line blocks) and
``+``/``|`` grid tables are left alone.
"""

from __future__ import annotations

import re
from typing import Any

from sphinx.application import Sphinx

_LITERAL = re.compile(r"(``.+?``)")
_BARS = re.compile(r"(?<![\\|])\|(?=[^\s|])([^|`]*?)(?<=[^\s|])\|(?!\|)")


def escape_bars(line: str) -> str:
    """``line`` with every ``|…|`` outside inline literals escaped for reStructuredText.

    Parameters
    ----------
    line : str
        One docstring line.

    Returns
    -------
    str
        The line, bars escaped (``\\|``) where they would start a substitution reference.
    """
    if line.lstrip().startswith(("| ", "+-", "+=")) or line.strip() == "|":
        return line
    parts = _LITERAL.split(line)
    return "".join(p if i % 2 else _BARS.sub(r"\\|\1\\|", p) for i, p in enumerate(parts))


def _process(app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    lines[:] = [escape_bars(line) for line in lines]


def setup(app: Sphinx) -> dict:
    # after numpydoc (priority 500) has turned the sections into reST, before the parse
    app.connect("autodoc-process-docstring", _process, priority=600)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
