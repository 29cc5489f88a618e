"""Atomic result files and run metadata shared by the simulator, the CLI, reports and benchmarks."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import tempfile
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_open", "atomic_write", "write_json", "versions", "machine"]


def _umask() -> int:
    um = os.umask(0)
    os.umask(um)
    return um


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """Open a temporary file beside ``path`` for binary writing; on success it is flushed,
    fsynced and renamed onto ``path`` (:func:`os.replace`), on error removed. Readers never see a
    partial file and an existing ``path`` survives a failed write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; outputs get the usual mode
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns the path."""
    with atomic_open(path) as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented, strict JSON (no NaN) to ``path`` atomically."""
    return atomic_write(path, json.dumps(obj, indent=2, allow_nan=False, ensure_ascii=False) + "\n")


def versions() -> dict[str, str | None]:
    """Versions of Python, flexjoint and the packages its numbers depend on."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("flexjoint", "numpy", "numba", "scipy", "sympy", "pin", "matplotlib", "tqdm",
                 "example-robot-data", "example-robot-data-loaders"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    try:
        import pinocchio

        out["pinocchio"] = pinocchio.__version__
    except ImportError:  # pragma: no cover - a dependency
        out["pinocchio"] = None
    return out


def machine() -> dict[str, Any]:
    """Where a number was measured: platform, processor, CPU count."""
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor(), "cpu_count": os.cpu_count(),
            "python": platform.python_version()}
