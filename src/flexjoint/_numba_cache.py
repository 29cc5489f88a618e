"""numba's on-disk cache, keyed by the sources compiled code depends on.

numba's ``cache=True`` stamps a cached function with the contents of *its own* source file only
(numba's documented cache limits): an edit of a function it calls in another module (a law in
``controllers.py`` called by the simulator's loop in another file) leaves the cached machine code
in use, and every later run gives the old numbers until the cache files are deleted.

This module installs a cache locator for flexjoint's own files (other libraries keep numba's
locators) whose source stamp is the SHA-256 of the file *and of every flexjoint module it imports,
transitively* (relative and absolute imports, found by parsing the sources). An edit anywhere in
that closure changes the stamp, numba treats the index as stale and recompiles what it must; an
unchanged install keeps its stamp and starts from the cache. The cache lives where numba would put
it (``__pycache__`` beside the sources, or numba's user-wide cache folder when that is not
writable).

It must be imported before any module that defines a cached compiled function (the package's
``__init__`` imports it first). :func:`cached_versions` reads a function's index the way numba
does when it looks for a cached version, so a command can tell before a call whether the call
compiles (``flexjoint: compiling the simulator (first run only, …)``).
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from pathlib import Path

__all__ = ["PACKAGE_DIR", "dependency_closure", "source_stamp", "install", "cached_versions"]

#: The flexjoint package folder (the files this locator serves).
PACKAGE_DIR = Path(__file__).resolve().parent
_PACKAGE = "flexjoint"


def _module_file(name: str) -> Path | None:
    """The source file of the flexjoint module ``name`` (dotted, without the package), or None."""
    base = PACKAGE_DIR.joinpath(*name.split(".")) if name else PACKAGE_DIR
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _module_name(path: Path) -> str:
    """``.../flexjoint/simulate/loop.py`` → ``"simulate.loop"``; a package's ``__init__`` → its
    name."""
    rel = path.relative_to(PACKAGE_DIR).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


#: An import statement at the start of a line (any indentation): ``from <dots><module> import
#: <names or (names)>`` or ``import <modules>``.
_IMPORT = re.compile(rb"^[ \t]*(?:from[ \t]+(\.*)[ \t]*([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#;]*)"
                     rb"|import[ \t]+([^\n#;]*))", re.M)


@functools.lru_cache(maxsize=None)
def _imports(path: Path, mtime_ns: int, size: int) -> tuple[Path, ...]:
    """The flexjoint module files ``path`` imports, at any depth of the file (a package's
    ``__init__`` only where it is imported from by name: compiled code reads its own module's
    globals and the modules it names, nothing else).

    A scan of the source's lines, not a parse: ``ast.parse`` of the package's files took 0.5–1 s
    of every process's start (numba stamps each cached function's file when it is decorated). A
    line that only looks like an import (inside a docstring) adds a file: the stamp then covers
    more than it must, which costs a recompile, never a stale result. An import that does not
    start its line (``x = 1; import y``, ``if c: import y``) is not seen: the package writes
    none, and ``tests/test_numba_cache.py`` holds the scan to a parse of every package file.
    """
    src = path.read_bytes().replace(b"\\\n", b" ")  # backslash continuations
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    names: set[str] = set()
    for m in _IMPORT.finditer(src):
        dots, module, what, plain = m.groups()
        if plain is not None:  # ``import flexjoint.x as y, numpy``
            for part in plain.decode().split(","):
                name = part.strip().split(" as ")[0].strip()
                if name == _PACKAGE or name.startswith(_PACKAGE + "."):
                    names.add(name[len(_PACKAGE) + 1:])
            continue
        mod = module.decode()
        if dots:
            parts = package.split(".") if package else []
            base_parts = parts[:len(parts) - (len(dots) - 1)] if len(dots) > 1 else parts
            mod = ".".join(p for p in (".".join(p for p in base_parts if p), mod) if p)
        elif mod == _PACKAGE or mod.startswith(_PACKAGE + "."):
            mod = mod[len(_PACKAGE) + 1:]
        else:
            continue
        for part in what.decode().strip("()").replace("\n", " ").split(","):
            alias = part.strip().split(" as ")[0].strip()
            if alias:  # ``from . import controllers``: a submodule, else a name
                sub = ".".join(p for p in (mod, alias) if p)
                names.add(sub if _module_file(sub) is not None else mod)
    files = {f for f in map(_module_file, names) if f is not None}
    files.discard(path)
    return tuple(sorted(files))


def dependency_closure(path: str | os.PathLike) -> tuple[Path, ...]:
    """``path`` and every flexjoint module file it imports, transitively, sorted."""
    start = Path(path).resolve()
    seen: set[Path] = set()
    todo = [start]
    while todo:
        f = todo.pop()
        if f in seen or not f.is_file():
            continue
        seen.add(f)
        st = f.stat()
        todo.extend(_imports(f, st.st_mtime_ns, st.st_size))
    return tuple(sorted(seen))


def source_stamp(path: str | os.PathLike) -> str:
    """SHA-256 (hex) over the relative names and contents of :func:`dependency_closure`."""
    files = dependency_closure(path)
    return _stamp(tuple((f, f.stat().st_mtime_ns, f.stat().st_size) for f in files))


@functools.lru_cache(maxsize=None)
def _stamp(files: tuple[tuple[Path, int, int], ...]) -> str:
    h = hashlib.sha256()
    for f, _mtime, _size in files:  # mtime and size: the memo key (an edit re-hashes)
        h.update(str(f.relative_to(PACKAGE_DIR)).encode())
        h.update(b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def _is_ours(py_file: str) -> bool:
    try:
        Path(py_file).resolve().relative_to(PACKAGE_DIR)
    except (ValueError, OSError):
        return False
    return py_file.endswith(".py")


def _locator_class():
    """A numba cache locator for flexjoint's files: numba's own in-tree (else user-wide) cache
    folder, stamped with :func:`source_stamp`."""
    from numba.core import caching

    class SourceClosureLocator(caching._CacheLocator):
        def __init__(self, py_func, py_file, inner):
            self._inner = inner  # numba's locator for the folder
            self._py_file = py_file

        def ensure_cache_path(self):
            self._inner.ensure_cache_path()

        def get_cache_path(self):
            return self._inner.get_cache_path()

        def get_source_stamp(self):
            return ("flexjoint-source-closure", source_stamp(self._py_file))

        def get_disambiguator(self):
            return self._inner.get_disambiguator()

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _is_ours(py_file):
                return None
            for inner_cls in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                              caching.UserWideCacheLocator):  # numba's order (NUMBA_CACHE_DIR first)
                inner = inner_cls.from_function(py_func, py_file)
                if inner is not None:
                    return cls(py_func, py_file, inner)
            return None

    return SourceClosureLocator


@functools.lru_cache(maxsize=None)
def install() -> bool:
    """Put the locator first in numba's list (once per process); False if numba's cache
    internals are not the ones this was written for (the cache then keeps numba's own stamps)."""
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.6x
        locators = impl._locator_classes
        cls = _locator_class()
    except (ImportError, AttributeError):
        return False
    if not any(getattr(c, "__name__", "") == cls.__name__ for c in locators):
        locators.insert(0, cls)
    return True


def cached_versions(dispatcher) -> int:
    """How many versions of a ``cache=True`` compiled function are ready without compiling: those
    compiled in this process, else the entries of its on-disk index that numba would load here —
    the index's source stamp is the current one (:func:`source_stamp` for flexjoint's files) and
    the entry's CPU target and bytecode hash are this machine's and this source's. 0: its first
    call compiles.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        An ``@njit(cache=True)`` function.
    """
    if getattr(dispatcher, "overloads", None):
        return len(dispatcher.overloads)
    cache = getattr(dispatcher, "_cache", None)
    index_file = getattr(cache, "_cache_file", None)
    if index_file is None:  # not cached (numba's NullCache)
        return 0
    try:
        index = index_file._load_index()  # {} for a missing index, another numba or a stale stamp
        here = cache._index_key(None, dispatcher.targetctx.codegen())[1:]
    except Exception:  # an unreadable index is one numba would recompile too
        return 0
    return sum(1 for key in index if tuple(key[1:]) == tuple(here))
