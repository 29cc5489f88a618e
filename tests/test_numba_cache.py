"""The compiled-code cache is keyed by every flexjoint module a compiled function depends on.

numba stamps a cached function with its own file only; flexjoint's locator
(:mod:`flexjoint._numba_cache`) stamps it with the file and every flexjoint module it imports.
Each test works on a copy of the package (its own ``__pycache__``), runs a fresh interpreter on
it, edits a module the compiled function *calls but is not defined in*, and runs again.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import flexjoint
from flexjoint import _kernels, _numba_cache

SRC = Path(flexjoint.__file__).resolve().parent


def _copy_package(tmp_path: Path) -> Path:
    dst = tmp_path / "src" / "flexjoint"
    shutil.copytree(SRC, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _run(pkg: Path, code: str) -> str:
    env = dict(os.environ, PYTHONPATH=str(pkg.parent), NUMBA_DEBUG_CACHE="0")
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=900, cwd=pkg.parent)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.splitlines()[0]).resolve() == pkg.resolve() / "__init__.py"
    return out.stdout.splitlines()[-1]


PROBE_CALLER = '''
from numba import njit
from . import _probe_callee

@njit(cache=True)
def caller(x):
    return _probe_callee.callee(x) + 1.0
'''
PROBE_CALLEE = '''
from numba import njit

@njit(cache=True)
def callee(x):
    return 2.0 * x
'''
PROBE_RUN = ("import flexjoint; print(flexjoint.__file__); from flexjoint import _probe_caller; "
             "print(_probe_caller.caller(3.0), len(_probe_caller.caller.stats.cache_hits))")


def test_edit_of_a_called_module_recompiles_the_caller(tmp_path):
    pkg = _copy_package(tmp_path)
    (pkg / "_probe_caller.py").write_text(PROBE_CALLER)
    callee = pkg / "_probe_callee.py"
    callee.write_text(PROBE_CALLEE)
    assert _run(pkg, PROBE_RUN) == "7.0 0"  # compiled
    assert _run(pkg, PROBE_RUN) == "7.0 1"  # unchanged sources: from the cache
    callee.write_text(PROBE_CALLEE.replace("2.0 * x", "5.0 * x"))
    assert _run(pkg, PROBE_RUN) == "16.0 0"  # the callee's edit reaches the cached caller
    assert _run(pkg, PROBE_RUN) == "16.0 1"


def test_closure_follows_relative_and_absolute_imports():
    names = {f.name for f in _numba_cache.dependency_closure(SRC / "controllers.py")}
    assert {"controllers.py", "observers.py", "gains.py", "errors.py"} <= names
    # the package __init__ (and through it every module) is not pulled in by ``from . import x``
    assert "__init__.py" not in names and "loading.py" not in names


def _parsed_imports(path):
    """The package modules ``path`` imports, by a parse (the scan's second opinion)."""
    import ast

    here = _numba_cache._module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.Import):
            names |= {a.name[len("flexjoint") + 1:] for a in node.names
                      if a.name == "flexjoint" or a.name.startswith("flexjoint.")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                parts = parts[:len(parts) - (node.level - 1)] if node.level > 1 else parts
                mod = ".".join(p for p in (*parts, node.module or "") if p)
            elif node.module and (node.module == "flexjoint" or node.module.startswith("flexjoint.")):
                mod = node.module[len("flexjoint") + 1:]
            else:
                continue
            for a in node.names:
                sub = ".".join(p for p in (mod, a.name) if p)
                names.add(sub if _numba_cache._module_file(sub) is not None else mod)
    return {f for f in map(_numba_cache._module_file, names) if f is not None} - {path}


def test_the_import_scan_finds_every_import_a_parse_finds():
    files = sorted(_numba_cache.PACKAGE_DIR.rglob("*.py"))
    assert len(files) > 50
    for f in files:
        scanned = set(_numba_cache._imports(f, f.stat().st_mtime_ns, f.stat().st_size))
        parsed = _parsed_imports(f)
        assert parsed <= scanned, (f.name, sorted(p.name for p in parsed - scanned))
    # and the scan reads what it should from lines a parse would read the same way
    sample = SRC / "simulate" / "loop.py"
    assert {p.name for p in _numba_cache._imports(sample, 0, 0)} >= {"controllers.py", "flatness.py",
                                                                       "observers.py", "structures.py"}


def test_the_import_scan_reads_continued_and_parenthesized_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "flexjoint"
    (pkg / "sub").mkdir(parents=True)
    for name in ("__init__.py", "a.py", "b.py", "c.py", "d.py", "sub/__init__.py", "sub/e.py"):
        (pkg / name).write_text("")
    (pkg / "sub" / "m.py").write_text(
        "import numpy\n"
        "from .. import (a,\n    b as bb)\n"
        "def f():\n    from flexjoint.c import \\\n        thing\n"
        "    import flexjoint.d as dd, os\n"
        "from . import e  # a submodule\n")
    monkeypatch.setattr(_numba_cache, "PACKAGE_DIR", pkg)
    got = _numba_cache._imports(pkg / "sub" / "m.py", 1, 1)
    assert sorted(str(p.relative_to(pkg)) for p in got) == ["a.py", "b.py", "c.py", "d.py", "sub/e.py"]


def test_stamp_changes_with_any_file_of_the_closure(tmp_path):
    pkg = _copy_package(tmp_path)
    code = ("import flexjoint; print(flexjoint.__file__); from flexjoint import _numba_cache as c; "
            "print(c.source_stamp(c.PACKAGE_DIR / 'controllers.py'))")
    before = _run(pkg, code)
    (pkg / "gains.py").write_text((pkg / "gains.py").read_text() + "\n# an edit\n")
    assert _run(pkg, code) != before
    (pkg / "cli.py").write_text((pkg / "cli.py").read_text() + "\n# outside the closure\n")
    assert _run(pkg, code) == _run(pkg, code)


@pytest.mark.slow  # compiles the closed loop in a fresh copy (≈ 1–2 min on 2 cores)
def test_edit_of_the_csmc_law_changes_the_next_simulate(tmp_path):
    pkg = _copy_package(tmp_path)
    code = ("import flexjoint; print(flexjoint.__file__); import numpy as np; "
            "from flexjoint import controllers, scenarios, simulate; "
            "r = flexjoint.load('paper-printed'); "
            "res = simulate.simulate(r, controllers.CSMC.from_bandwidth(2), "
            "scenarios.paper_scenario(r, duration=0.5), log_every=10, compute_xi=False); "
            "print(repr(float(np.abs(res.error).sum())))")
    before = _run(pkg, code)
    law = pkg / "controllers.py"
    text = law.read_text()
    old = "state[S_TAU_V, j] += dt * params[P_LAMBDA, j] * sg"
    assert text.count(old) == 1
    law.write_text(text.replace(old, "state[S_TAU_V, j] += 0.5 * dt * params[P_LAMBDA, j] * sg"))
    after = _run(pkg, code)
    assert after != before  # half the sliding step: a different run
    law.write_text(text)
    assert _run(pkg, code) == before  # the original source again: the original numbers


PROBE_VERSIONS = ("import flexjoint; print(flexjoint.__file__); from flexjoint import _numba_cache as c, _probe_caller as p; "
                  "before = c.cached_versions(p.caller); p.caller(3.0); print(before, c.cached_versions(p.caller))")


def test_cached_versions_reads_the_index_numba_would_load(tmp_path):
    """0 before the first compile, 1 once compiled (in this process and, next time, from disk); 0
    again after an edit of a module the function calls (its stamp is stale)."""
    pkg = _copy_package(tmp_path)
    (pkg / "_probe_caller.py").write_text(PROBE_CALLER)
    callee = pkg / "_probe_callee.py"
    callee.write_text(PROBE_CALLEE)
    assert _run(pkg, PROBE_VERSIONS) == "0 1"  # nothing cached: the call compiled
    assert _run(pkg, PROBE_VERSIONS) == "1 1"  # from the on-disk index
    callee.write_text(PROBE_CALLEE.replace("2.0 * x", "5.0 * x"))
    assert _run(pkg, PROBE_VERSIONS) == "0 1"


def _cli(pkg: Path, *argv: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(pkg.parent))
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.run([sys.executable, "-m", "flexjoint.cli", *argv], env=env, capture_output=True, text=True,
                          timeout=1800, cwd=pkg.parent)


def _simulate_cli(pkg: Path, out: Path) -> subprocess.CompletedProcess:
    return _cli(pkg, "simulate", "--robot", "paper-printed", "--duration", "0.2", "--out", str(out))


@pytest.mark.slow  # compiles the closed loop in a fresh copy (≈ 1–4 min on 2 cores)
def test_the_first_simulate_says_it_compiles_and_later_ones_do_not(tmp_path):
    from flexjoint.commands._compile import FIRST_COMPILE_S

    pkg = _copy_package(tmp_path)
    note = f"flexjoint: compiling the simulator (first run only, about {FIRST_COMPILE_S['simulator']} s)"
    first = _simulate_cli(pkg, tmp_path / "a")
    assert first.returncode == 0, first.stderr
    assert first.stderr.splitlines().count(note) == 1
    again = _simulate_cli(pkg, tmp_path / "b")
    assert again.returncode == 0, again.stderr
    assert "compiling" not in again.stderr


@pytest.mark.slow  # compiles the flatness map in a fresh copy (≈ 1 min on 2 cores)
def test_the_first_design_says_it_compiles_the_flatness_map(tmp_path):
    from flexjoint.commands._compile import FIRST_COMPILE_S

    pkg = _copy_package(tmp_path)
    argv = ("design", "ur5", "--stiffness", "1000", "--motor-inertia", "0.5", "--motor-damping", "1")
    note = f"flexjoint: compiling the flatness map (first run only, about {FIRST_COMPILE_S['flatness map']} s)"
    first = _cli(pkg, *argv)
    assert first.returncode == 0, first.stderr
    assert first.stderr.splitlines().count(note) == 1 and "ω_o" in first.stdout
    again = _cli(pkg, *argv)
    assert again.returncode == 0, again.stderr
    assert "compiling" not in again.stderr


TYPED_LIST_RUN = (
    "import flexjoint, numpy as np; print(flexjoint.__file__); from flexjoint import _kernels as k; "
    "a = k.typed_list([(np.zeros(3), np.int64(1)), (np.ones(3), np.int64(2))]); "
    "from flexjoint._kernels import runtime as r; "
    "print(len(a), float(a[1][0].sum()), int(a[1][1]), "
    "sum(len(f.stats.cache_hits) for f in (r._list_of, r._append)), "
    "sum(len(f.stats.cache_misses) for f in (r._list_of, r._append)))")


def test_typed_lists_come_from_the_cache_in_a_new_process(tmp_path):
    """A typed list filled from Python compiles its methods in every process (numba does not cache
    them: ≈1 s per element type); :func:`flexjoint._kernels.typed_list` builds it with cached
    compiled functions, so the second interpreter compiles nothing: its calls are cache hits."""
    pkg = _copy_package(tmp_path)
    first = _run(pkg, TYPED_LIST_RUN).split()
    second = _run(pkg, TYPED_LIST_RUN).split()
    assert first[:3] == second[:3] == ["2", "3.0", "2"]
    assert int(first[4]) == 2 and int(second[3]) == 2 and int(second[4]) == 0  # misses, then hits
    with pytest.raises(ValueError, match="at least one"):
        _kernels.typed_list([])
