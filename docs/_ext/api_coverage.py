"""Fail the build when the API reference misses a public module or a name of ``flexjoint.__all__``.

Public: every module of the ``flexjoint`` package whose dotted path has no component starting
with ``_`` (found by walking the package on disk, so a new module is public the moment it is
added), every name in ``flexjoint.__all__`` as ``flexjoint.<name>``, and every name of the
``__all__`` of each public module. After the sources are read, each must be a documented
object of the Python domain (a ``py:module`` or an object described by autodoc) under that name
or, for a re-exported name, where it is defined; the check runs
at ``env-check-consistency`` and raises, so the build stops with the missing names listed,
with or without ``-W``.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment
from sphinx.errors import ExtensionError, PycodeError
from sphinx.pycode import ModuleAnalyzer


def public_modules(package: str = "flexjoint") -> list[str]:
    """Dotted names of the package's public modules (no ``_`` component), the package included.

    Parameters
    ----------
    package : str
        The top-level package.

    Returns
    -------
    list of str
        Sorted dotted module names.
    """
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def public_names(package: str = "flexjoint") -> list[str]:
    """Every name that the reference must document: the public modules and their ``__all__``.

    Parameters
    ----------
    package : str
        The top-level package.

    Returns
    -------
    list of str
        Dotted names, modules first.
    """
    modules = public_modules(package)
    names = list(modules)
    for mod in modules:
        for name in getattr(importlib.import_module(mod), "__all__", ()):
            names.append(f"{mod}.{name}")
    return names


def shadowed_names(package: str = "flexjoint") -> dict[str, list[str]]:
    """Names of a package's ``__all__`` that are also the names of its submodules.

    ``flexjoint.report.figures`` is both a function re-exported by ``flexjoint.report`` and a
    module; one dotted name can describe one object, so the package page leaves such names to
    the submodule's page (where the function is ``flexjoint.report.figures.figures``).

    Parameters
    ----------
    package : str
        The top-level package.

    Returns
    -------
    dict of str to list of str
        Package name → the shadowed member names (only packages that have some).
    """
    modules = set(public_modules(package))
    out: dict[str, list[str]] = {}
    for mod in modules:
        names = [n for n in getattr(importlib.import_module(mod), "__all__", ()) if f"{mod}.{n}" in modules]
        if names:
            out[mod] = names
    return out


def shadowed_modules(package: str = "flexjoint") -> list[str]:
    """Public modules that their package's namespace hides behind another object.

    ``flexjoint.experiments.findings`` imports the function ``investigation`` from its submodule
    ``investigation``: ``flexjoint.experiments.findings.investigation`` then names the function
    when imported by name, so autosummary cannot generate the module's page; these get a page
    written by :func:`write_module_pages`.

    Parameters
    ----------
    package : str
        The top-level package.

    Returns
    -------
    list of str
        Dotted module names, sorted.
    """
    out = []
    for mod in public_modules(package):
        parent, _, short = mod.rpartition(".")
        module = importlib.import_module(mod)  # sets parent.short, unless the parent rebinds it
        if parent and getattr(importlib.import_module(parent), short, None) is not module:
            out.append(mod)
    return out


def undocumented_data(package: str = "flexjoint") -> dict[str, list[str]]:
    """Per public module, the plain data names of its ``__all__`` that autodoc would leave out.

    ``automodule :members:`` documents a module-level constant only when it has a ``#:`` doc
    comment in that module; constants without one, and constants re-exported from another
    module, are listed here so that the page documents them with an explicit ``autodata``.

    Parameters
    ----------
    package : str
        The top-level package.

    Returns
    -------
    dict of str to list of str
        Module name → data names (only modules that have some).
    """
    out: dict[str, list[str]] = {}
    for mod in public_modules(package):
        module = importlib.import_module(mod)
        try:
            documented = {name for (ns, name) in ModuleAnalyzer.for_module(mod).find_attr_docs() if ns == ""}
        except PycodeError:  # no source to analyse (cannot happen for a source checkout)
            documented = set()
        names = [n for n in getattr(module, "__all__", ())
                 if n not in documented and not inspect.isclass(getattr(module, n, None))
                 and not inspect.ismodule(getattr(module, n, None))
                 and not inspect.isroutine(getattr(module, n, None))
                 and not hasattr(getattr(module, n, None), "py_func")]  # a numba function is a function
        if names:
            out[mod] = names
    return out


def module_page(mod: str, exclude: list[str], data: list[str]) -> str:
    """The reST of one module's reference page (what the autosummary template writes).

    Parameters
    ----------
    mod : str
        Dotted module name.
    exclude : list of str
        Member names left to a submodule's page (:func:`shadowed_names`).
    data : list of str
        Data names to document explicitly (:func:`undocumented_data`).

    Returns
    -------
    str
        The page.
    """
    lines = [mod, "=" * len(mod), "", f".. automodule:: {mod}", "   :members:", "   :show-inheritance:"]
    if exclude:
        lines.append(f"   :exclude-members: {', '.join(exclude)}")
    lines.append("")
    for name in data:
        lines += [f".. autodata:: {mod}.{name}", ""]
    return "\n".join(lines) + "\n"


def write_module_pages(out_dir: Path, package: str = "flexjoint") -> list[str]:
    """Write the pages of :func:`shadowed_modules` into ``out_dir`` (``<module>.rst``).

    Parameters
    ----------
    out_dir : Path
        The folder (``docs/_generated/modules``).
    package : str
        The top-level package.

    Returns
    -------
    list of str
        The modules written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    data = undocumented_data(package)
    exclude = shadowed_names(package)
    mods = shadowed_modules(package)
    for mod in mods:
        path = out_dir / f"{mod}.rst"
        text = module_page(mod, exclude.get(mod, []), data.get(mod, []))
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
    return mods


def _canonical(dotted: str) -> str | None:
    """Where the object behind ``module.name`` is defined (``module.qualname``), if it says so."""
    mod, _, name = dotted.rpartition(".")
    obj = getattr(importlib.import_module(mod), name, None)
    home, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    return f"{home}.{qual}" if isinstance(home, str) and isinstance(qual, str) else None


def missing(documented: set[str], package: str = "flexjoint") -> list[str]:
    """The public names that are not in ``documented``.

    Parameters
    ----------
    documented : set of str
        Dotted names the build documented (modules and objects).
    package : str
        The top-level package.

    Returns
    -------
    list of str
        The missing names, in the order of :func:`public_names`.
    """
    modules = set(public_modules(package))
    absent = []
    for name in public_names(package):
        if name in documented:
            continue
        if name not in modules and _canonical(name) in documented:
            continue  # documented where it is defined (a re-export shadowed by a submodule)
        absent.append(name)
    return absent


def _check(app: Sphinx, env: BuildEnvironment) -> None:
    domain = env.get_domain("py")
    documented = set(domain.modules) | set(domain.objects)
    absent = missing(documented)
    if absent:
        raise ExtensionError(
            f"api_coverage: {len(absent)} public name(s) missing from the API reference "
            f"(docs/api.rst): {', '.join(absent)}")


def setup(app: Sphinx) -> dict:
    app.connect("env-check-consistency", _check)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
