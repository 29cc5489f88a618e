r"""The paper as data: Table 1, Table 2, the Section 4 test's constants and windows, the default
gains, and the control schemes (name → controller factory).

This module is the single home of every number the paper gives; the command line, the
reproduction, the benchmarks and the tests read them from here.

- :data:`TABLE1` — the two-link arm's parameters (Table 1).
- :data:`TABLE2` — the paper's IAE and ITAE per scheme, window and joint (Table 2).
- :data:`WINDOWS` — Table 2's evaluation windows ``[t0, t1)`` [s].
- :data:`SECTION4` — the Section 4 test: duration, sampling period, torque limit, the parameter
  variations and the disturbance levels (the scenario itself is
  :func:`flexjoint.scenarios.paper_scenario`).
- :data:`GAINS` — the paper's gains (ω_o, ω_c, λ) and the default observer order per law.
- :data:`SCHEMES` — :class:`Scheme` per name (``csmc``, ``adrc``, ``smc``, ``blsmc``), each with a
  :meth:`Scheme.controller` factory; :data:`PAPER_SCHEMES` maps Table 2's row names ("proposed",
  "ADRC") to scheme names.
- :data:`PLANTS` — the two plants of the reproduction ("printed": the paper's M, C, G as
  printed; "physical": the Table 1 two-link URDF) → :func:`flexjoint.load` source.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

from .errors import InvalidArgument
from . import controllers as ctl

__all__ = [
    "TABLE1", "TABLE2", "WINDOWS", "SECTION4", "GAINS", "Scheme", "SCHEMES", "PAPER_SCHEMES",
    "PLANTS", "PLANT_TEXT", "scheme", "table2_cell",
]

#: Table 1: masses m1, m2 [kg], lengths l1, l2 [m], motor inertia J [kg·m²], motor damping
#: B [N·m·s/rad], joint stiffness K [N·m/rad] (same for both joints), gravity g [m/s²].
TABLE1: Mapping[str, float] = MappingProxyType({
    "m1": 2.0, "m2": 3.0, "l1": 1.0, "l2": 1.0, "J": 1.0, "B": 0.9, "K": 100.0, "g": 9.8,
})

#: Table 2's windows ``[t0, t1)`` [s].
WINDOWS: tuple[tuple[float, float], ...] = ((0.0, 10.0), (10.0, 30.0), (30.0, 50.0))

#: Table 2: (row, window) → (IAE [q1, q2] rad·s, ITAE [q1, q2] rad·s²); rows "proposed"
#: (GPIO m = 5 + CSMC) and "ADRC"; the paper's own (printed) plant only.
TABLE2: Mapping[tuple[str, tuple[float, float]], tuple[tuple[float, float], tuple[float, float]]] = MappingProxyType({
    ("ADRC", (0.0, 10.0)): ((0.4808, 0.5389), (2.2037, 2.1948)),
    ("ADRC", (10.0, 30.0)): ((0.7354, 0.8552), (7.7594, 8.6446)),
    ("ADRC", (30.0, 50.0)): ((0.7428, 0.8588), (7.3013, 8.5130)),
    ("proposed", (0.0, 10.0)): ((0.0839, 0.1003), (0.0335, 0.0390)),
    ("proposed", (10.0, 30.0)): ((0.0075, 0.0754), (0.0789, 1.0548)),
    ("proposed", (30.0, 50.0)): ((0.0032, 0.0146), (0.0212, 0.1145)),
})

#: The Section 4 test. Parameter variations (true = nominal + amplitude · sin/cos(ω t)):
#: ΔK = 5 cos(0.5 t) N·m/rad, ΔJ = 0.2 sin(0.2 t) kg·m², Δm_b = 0.2 sin(0.5 t) kg per body.
#: Disturbances: d1 = 2 N·m on [10, 20) s, 2d on [20, 30) s; d2 = 7 N·m on [30, 40) s,
#: 7d on [40, 50) s, with d = exp(−sin²(10t)) cos²(5t).
SECTION4: Mapping[str, Any] = MappingProxyType({
    "duration": 50.0,            # s
    "dt": 1e-4,                  # s, sampling period
    "torque_limit": 100.0,       # N·m, |τ| ≤ 100
    "delta_K": (5.0, 0.5),       # amplitude N·m/rad, angular frequency rad/s (cosine)
    "delta_J": (0.2, 0.2),       # kg·m², rad/s (sine)
    "delta_mass": (0.2, 0.5),    # kg, rad/s (sine)
    "d1": (2.0, (10.0, 20.0), (20.0, 30.0)),  # N·m; constant window, d-shaped window
    "d2": (7.0, (30.0, 40.0), (40.0, 50.0)),
})

#: The paper's gains: observer bandwidth ω_o [rad/s] (L from (s + ω_o)^(m+4)), tracking bandwidth
#: ω_c [rad/s] (H from (s + ω_c)^4), CSMC gain λ (eq. 13), and the defaults of the two
#: comparison laws' baselines (SMC/BLSMC switching gain η, boundary layer φ).
GAINS: Mapping[str, float] = MappingProxyType({
    "omega_o": 40.0, "omega_c": 9.0, "lam": 2500.0, "eta": 10.0, "phi": 0.5,
})

#: Plant names of the reproduction → :func:`flexjoint.load` source.
PLANTS: Mapping[str, str] = MappingProxyType({"printed": "paper-printed", "physical": "two-link"})

#: One line per plant, for reports.
PLANT_TEXT: Mapping[str, str] = MappingProxyType({
    "printed": "the paper's Section 4 M, C, G exactly as printed (closed form, Table 1 values; "
               "`flexjoint.load(\"paper-printed\")`)",
    "physical": "the physical two-link arm of Table 1 (point masses at the link tips, gravity in the "
                "arm's plane; URDF on Pinocchio, `flexjoint.load()`)",
})


@dataclass(frozen=True)
class Scheme:
    """A control scheme: a law on a GPIO of default order ``order``.

    Attributes
    ----------
    name : str
        The command-line name (``flexjoint simulate --controller``).
    law : str
        Class name in :mod:`flexjoint.controllers`.
    order : int
        Default GPIO order m (1 is the ESO).
    text : str
        One line for reports, with the paper's equation numbers.
    """

    name: str
    law: str
    order: int
    text: str

    def controller(self, n: int, *, omega_o: float = GAINS["omega_o"], omega_c: float = GAINS["omega_c"],
                   order: int | None = None, lam: float = GAINS["lam"], anti_windup: str | None = None,
                   eta: float = GAINS["eta"], phi: float = GAINS["phi"], compensation: str | None = None,
                   disturbance_lead: float = 0.0, observer_start: str = "zero"):
        """The law for ``n`` joints (gains from bandwidths; ``lam``/``anti_windup`` are CSMC's,
        ``eta`` SMC/BLSMC's, ``phi`` BLSMC's; ``compensation`` (``None`` or ``"model"``),
        ``disturbance_lead`` and ``observer_start`` (beyond the paper; the defaults are the
        paper's law, :mod:`flexjoint.controllers`) CSMC's and ADRC's; the others ignore them)."""
        m = int(self.order if order is None else order)
        kw = {"omega_c": float(omega_c), "omega_o": float(omega_o), "m": m}
        beyond = {"compensation": compensation, "disturbance_lead": disturbance_lead,
                  "observer_start": observer_start}
        if self.name == "csmc":
            aw = None if anti_windup in (None, "none") else anti_windup
            return ctl.CSMC.from_bandwidth(n, lam=float(lam), anti_windup=aw, **beyond, **kw)
        if self.name == "adrc":
            return ctl.ADRC.from_bandwidth(n, **beyond, **kw)
        if self.name == "smc":
            return ctl.SMC.from_bandwidth(n, eta=float(eta), **kw)
        return ctl.BLSMC.from_bandwidth(n, eta=float(eta), phi=float(phi), **kw)


#: The schemes by command-line name.
SCHEMES: Mapping[str, Scheme] = MappingProxyType({
    "csmc": Scheme("csmc", "CSMC", 5, "GPIO (m = 5) + continuous sliding mode (CSMC), eqs. (6), (12)–(13)"),
    "adrc": Scheme("adrc", "ADRC", 1, "ESO (GPIO m = 1) + eq. (22)"),
    "smc": Scheme("smc", "SMC", 5, "GPIO (m = 5) + switching SMC, τ_v = η sign(σ)"),
    "blsmc": Scheme("blsmc", "BLSMC", 5, "GPIO (m = 5) + boundary-layer SMC, τ_v = η sat(σ/φ)"),
})

#: Table 2's row names → scheme names.
PAPER_SCHEMES: Mapping[str, str] = MappingProxyType({"proposed": "csmc", "ADRC": "adrc"})


def scheme(name: str) -> Scheme:
    """The :class:`Scheme` called ``name`` (also accepts Table 2's "proposed" and "ADRC")."""
    key = PAPER_SCHEMES.get(name, name)
    if key not in SCHEMES:
        raise InvalidArgument("scheme", f"unknown scheme {name!r}; valid: {', '.join(SCHEMES)} "
                                        f"(or the paper's {', '.join(PAPER_SCHEMES)})")
    return SCHEMES[key]


def table2_cell(row: str, window: tuple[float, float]) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The paper's (IAE, ITAE) for Table 2 row ``row`` ("proposed"/"ADRC") and ``window``, or None."""
    return TABLE2.get((row, (float(window[0]), float(window[1]))))
