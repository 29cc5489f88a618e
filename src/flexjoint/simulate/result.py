"""The result of a closed-loop run: :class:`SimulationResult` (named arrays, joints last; an npz
round trip, a pandas table, the paper's figures)."""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_open
from ..errors import ResultFileError

__all__ = ["SimulationResult"]


@dataclass
class SimulationResult:
    """Logged closed-loop signals (python-control style: named arrays, joints last).

    Attributes
    ----------
    t : (T,)
        Sample times [s] (every ``log_every``-th control period).
    q, dq, theta, dtheta : (T, n)
        Link position [rad], velocity [rad/s], motor position [rad], velocity [rad/s].
    tau_cmd, tau : (T, n)
        Commanded and applied (saturated) motor torque [N·m], held over the period.
    ref : (T, 5, n)
        Reference jets ``q_r, q̇_r, …, q_r⁗``.
    estimates : (T, n, m+4)
        Observer state ``Λ̂0…Λ̂3, ξ̂0…ξ̂_{m−1}`` per joint (with model compensation ξ̂ estimates
        ``ξ + α0 Γ̂``, the part of ξ the nominal model does not explain).
    S : (T, n)
        Sliding variable (CSMC: eq. 12 with the applied torque; SMC/BLSMC: σ); zeros for ADRC.
    tau_v : (T, n)
        CSMC's integral term τ_v (eq. 13).
    true_jets : (T, 5, n)
        True ``q, q̇, q̈, q⃛, q⁗`` (reverse flatness map of the logged state).
    xi : (T, n)
        True lumped disturbance ξ = q⁗ − α0 τ (eq. 4).
    joint_names : tuple of str
    status : str
        ``"ok"``, ``"diverged at t = … s: …"`` or ``"tracking lost at t = … s: …"``.
    meta : dict
        Robot, controller, observer, scenario, dt, wall time, versions.
    torque_variation : (T, n) or None
        ``V(t_k) = Σ_{i<k} |τ_i − τ_{i−1}|`` [N·m], accumulated at every control period (not
        from the log), logged before period k's own change.
    torque_variation_end : (n,) or None
        V at the end of the run [N·m] (all periods done).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    ref: np.ndarray
    estimates: np.ndarray
    S: np.ndarray
    tau_v: np.ndarray
    true_jets: np.ndarray
    xi: np.ndarray
    joint_names: tuple
    status: str = "ok"
    meta: dict = field(default_factory=dict)
    torque_variation: np.ndarray | None = None
    torque_variation_end: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def t_end(self) -> float:
        """End of the simulated interval [s]: periods done × dt (from ``meta``), else the last
        sample plus one logging interval."""
        if "steps_done" in self.meta and "dt" in self.meta:
            return float(self.meta["steps_done"]) * float(self.meta["dt"])
        if self.t.size >= 2:
            return float(self.t[-1] + (self.t[-1] - self.t[-2]))
        return float(self.t[-1]) if self.t.size else 0.0

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``e = q_r − q`` (T, n) [rad]."""
        return self.ref[:, 0] - self.q

    @property
    def xi_hat(self) -> np.ndarray:
        """Observer's ξ̂0 (T, n)."""
        return self.estimates[:, :, 4]

    _ARRAYS = ("t", "q", "dq", "theta", "dtheta", "tau_cmd", "tau", "ref", "estimates", "S",
               "tau_v", "true_jets", "xi")
    _OPTIONAL = ("torque_variation", "torque_variation_end")

    def animate(self, path: str | os.PathLike, robot: Any = None, **kw: Any):
        """An animated GIF of the run (:func:`flexjoint.animation.animate`: the arm at ``q`` and
        at the reference, the spring deflection θ − q); returns ``(path, frames)``."""
        from ..animation import animate  # lazy: matplotlib's animation writer only when drawing

        return animate(self, path, robot, **kw)

    def to_npz(self, path: str | os.PathLike) -> Path:
        """Write all arrays and the metadata (JSON) to ``path`` atomically."""
        extra = {k: getattr(self, k) for k in self._OPTIONAL if getattr(self, k) is not None}
        with atomic_open(path) as fh:
            np.savez_compressed(
                fh, **{k: getattr(self, k) for k in self._ARRAYS}, **extra,
                joint_names=np.array(self.joint_names), status=np.array(self.status),
                meta=np.array(json.dumps(self.meta, default=str)),
            )
        return Path(path)

    @classmethod
    def from_npz(cls, path: str | os.PathLike) -> "SimulationResult":
        """Read a file written by :meth:`to_npz`.

        Raises
        ------
        ResultFileError
            The file is missing, empty, truncated, not an npz of this class (foreign), or its
            arrays disagree in shape (inconsistent); the message names the file.
        """
        path = Path(path)

        def bad(what: str) -> ResultFileError:
            return ResultFileError(f"{path}: {what}; expected a result written by "
                                   "SimulationResult.to_npz (flexjoint simulate's result.npz)")

        if not path.is_file():
            raise bad("no such file" if not path.exists() else "not a regular file")
        if path.stat().st_size == 0:
            raise bad("the file is empty")
        try:
            f = np.load(path, allow_pickle=False)
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise bad(f"unreadable or truncated ({type(exc).__name__})") from None
        if not isinstance(f, np.lib.npyio.NpzFile):
            raise bad("not an npz archive (a single .npy array)")
        try:
            names = set(f.files)
            missing = [k for k in (*cls._ARRAYS, "joint_names", "status", "meta") if k not in names]
            if missing:
                raise bad(f"foreign npz: missing {', '.join(missing)}")
            kw = {k: np.asarray(f[k]) for k in cls._ARRAYS}
            opt = {k: np.asarray(f[k]) for k in cls._OPTIONAL if k in names}
            joint_names = tuple(str(s) for s in np.atleast_1d(f["joint_names"]))
            status, meta_text = str(f["status"]), str(f["meta"])
        except ResultFileError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError):
            # truncated members, object arrays, corrupt data
            raise bad("a member is truncated, corrupt or not a plain numeric/text array") from None
        finally:
            f.close()
        try:
            meta = json.loads(meta_text)
        except json.JSONDecodeError:
            raise bad("the metadata is not valid JSON") from None
        res = cls(**kw, joint_names=joint_names, status=status,
                  meta=meta if isinstance(meta, dict) else {}, **opt)
        problem = res._inconsistency()
        if problem:
            raise bad(f"inconsistent arrays: {problem}")
        return res

    def _inconsistency(self) -> str:
        """'' if the arrays agree in shape, else what disagrees."""
        if self.t.ndim != 1 or self.q.ndim != 2:
            return f"t has shape {self.t.shape} and q {self.q.shape} (need (T,) and (T, n))"
        T, n = self.q.shape
        want = {"t": (T,), "dq": (T, n), "theta": (T, n), "dtheta": (T, n), "tau_cmd": (T, n),
                "tau": (T, n), "ref": (T, 5, n), "S": (T, n), "tau_v": (T, n),
                "true_jets": (T, 5, n), "xi": (T, n)}
        if self.torque_variation is not None:
            want["torque_variation"] = (T, n)
        if self.torque_variation_end is not None:
            want["torque_variation_end"] = (n,)
        for k, shape in want.items():
            if getattr(self, k).shape != shape:
                return f"{k} has shape {getattr(self, k).shape}, expected {shape}"
        e = self.estimates
        if e.ndim != 3 or e.shape[:2] != (T, n) or e.shape[2] < 5:
            return f"estimates has shape {e.shape}, expected ({T}, {n}, m+4)"
        if len(self.joint_names) != n:
            return f"{len(self.joint_names)} joint names for n = {n} joints"
        for k in self._ARRAYS:
            if getattr(self, k).dtype.kind != "f":
                return f"{k} is not a float array (dtype {getattr(self, k).dtype})"
        return ""

    def to_pandas(self):
        """One row per logged sample, labelled columns (``q[joint]``, ``tau[joint]``, …)."""
        import pandas as pd  # lazy: its import (start-up time) only when a table is asked for

        cols: dict[str, np.ndarray] = {"t": self.t}
        for j, name in enumerate(self.joint_names):
            cols[f"q_ref[{name}]"] = self.ref[:, 0, j]
            for key in ("q", "dq", "theta", "dtheta", "tau_cmd", "tau", "S", "tau_v", "xi"):
                cols[f"{key}[{name}]"] = getattr(self, key)[:, j]
            cols[f"e[{name}]"] = self.error[:, j]
            cols[f"xi_hat[{name}]"] = self.xi_hat[:, j]
        return pd.DataFrame(cols).set_index("t")

    def plot(self, kind: str = "tracking", ax=None):
        """Figure of the run: ``"tracking"`` (positions, errors, torques, Fig. 3/4) or
        ``"estimates"`` (Λ̂0…Λ̂3 and ξ̂0 against the true values, Fig. 5/6)."""
        from .. import plots  # lazy: matplotlib's import only when a figure is drawn

        if kind == "tracking":
            return plots.tracking_figure(self)
        if kind == "estimates":
            return plots.estimates_figure(self)
        raise ValueError(f"kind must be 'tracking' or 'estimates', got {kind!r}")
