"""The package's import graph: one-way, and imports at the top of modules.

Two rules, read from the source with :mod:`ast` (nothing is imported):

- the module-level imports of flexjoint's own modules form no cycle (a package's ``__init__``
  importing its submodules is the one allowed back edge: Python runs it first);
- a function-local import of one of flexjoint's own modules states why on its line
  (``# lazy: <reason>``: the CLI's start-up, an optional extra, a heavy library), or sits under
  ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "flexjoint"
MARK = "# lazy:"


def _module_name(path: Path, root: Path = SRC) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _targets(module: str, is_package: bool, node: ast.AST, known: set[str]) -> list[str]:
    """The package-own modules an import statement loads (``from . import x`` → ``pkg.x``)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in known]
    assert isinstance(node, ast.ImportFrom)
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    out = []
    for alias in node.names:
        sub = f"{target}.{alias.name}"
        out.append(sub if sub in known else target)
    return [t for t in out if t in known]


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _scan_module(module: str, path: Path, known: set[str]) -> tuple[set[str], list[tuple[str, int, str]]]:
    """(own modules imported at module level, unexplained function-local own imports) of one file."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    is_package = path.name == "__init__.py"
    edges: set[str] = set()
    unexplained: list[tuple[str, int, str]] = []
    pending: list[tuple[ast.AST, bool]] = [(ast.parse(text, filename=str(path)), False)]
    while pending:
        node, in_function = pending.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                targets = _targets(module, is_package, child, known)
                if targets and not in_function:
                    edges.update(targets)
                elif targets and MARK not in lines[child.end_lineno - 1]:
                    unexplained.append((module, child.lineno, lines[child.lineno - 1].strip()))
            else:
                is_function = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                pending.append((child, in_function or is_function))
    return edges, sorted(unexplained, key=lambda u: u[1])


def scan(root: Path = SRC) -> tuple[dict[str, set[str]], list[tuple[str, int, str]]]:
    """(module-level edges {module: {imported own modules}}, function-local own imports without a
    stated reason as (module, line, source line))."""
    paths = {_module_name(p, root): p for p in root.rglob("*.py")}
    edges: dict[str, set[str]] = {}
    unexplained: list[tuple[str, int, str]] = []
    for module, path in sorted(paths.items()):
        edges[module], missing = _scan_module(module, path, set(paths))
        unexplained += missing
    return edges, unexplained


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph (a list of modules, first = last) or None; the edges of a package's
    ``__init__`` to its own submodules are left out."""
    graph = {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in edges.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in state:
                found = dfs(t)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = dfs(m)
            if found:
                return found
    return None


def test_module_level_imports_have_no_cycle():
    edges, _ = scan()
    assert len(edges) > 50  # the scan saw the package
    assert find_cycle(edges) is None, " -> ".join(find_cycle(edges))


def test_function_local_imports_of_the_package_state_a_reason():
    _, unexplained = scan()
    assert not unexplained, "function-local imports without '# lazy: <reason>':\n" + "\n".join(
        f"  {m}:{line}: {src}" for m, line, src in unexplained)


@pytest.fixture
def toy(tmp_path):
    """A small package with a cycle (a → b → a) and one unexplained local import."""
    pkg = tmp_path / "toy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from . import a\n")
    (pkg / "a.py").write_text("from . import b\n\ndef f():\n    from . import c\n    from . import b  # lazy: why\n")
    (pkg / "b.py").write_text("from .a import f\n")
    (pkg / "c.py").write_text("import os\n")
    return pkg


def test_the_checks_find_a_cycle_and_an_unexplained_import(toy):
    edges, unexplained = scan(toy)
    assert edges["toy"] == {"toy.a"} and edges["toy.a"] == {"toy.b"} and edges["toy.b"] == {"toy.a"}
    cycle = find_cycle(edges)
    assert cycle is not None and cycle[0] == cycle[-1] and set(cycle) == {"toy.a", "toy.b"}
    assert [(m, line) for m, line, _ in unexplained] == [("toy.a", 4)]
    (toy / "b.py").write_text("import os\n")
    assert find_cycle(scan(toy)[0]) is None


def test_the_cli_parser_loads_no_simulator_and_no_plotting():
    import subprocess
    import sys

    heavy = ("matplotlib", "tqdm", "pandas", "pyarrow", "sympy", "dask", "mujoco", "flexjoint.simulate",
             "flexjoint.experiments", "flexjoint.report", "flexjoint.design")
    code = ("import sys; import flexjoint.cli as c; c.build_parser(); "
            f"print(' '.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == ""  # `flexjoint --help` and the argument checks need none of them
