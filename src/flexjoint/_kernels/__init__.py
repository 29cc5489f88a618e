"""Compiled (numba) link-side kernels on a packed, immutable :class:`KernelModel`.

The per-sample flatness map and the fixed-step closed loop run on these, without Python overhead;
``tests/test_kernels.py`` cross-checks every kernel against Pinocchio (or the closed forms) on
fresh data. By concept:

- :mod:`.model` — :class:`KernelModel`, packing (:func:`pack_pinocchio`,
  :func:`closed_form_model`; joint types resolved once), the flat buffers (:func:`flatten`,
  :func:`unflatten`);
- :mod:`.spatial` — the spatial algebra: one placement ``liMi(q)`` per joint on a workspace row,
  motion/force transforms, body and articulated inertias on 3-vectors;
- :mod:`.dynamics` — ABA, CRBA, RNEA (``*_into``: no allocation; scratch from
  :func:`aba_workspace`) and :func:`id_jets`, the time derivatives of the inverse dynamics;
- :mod:`.jets` — those derivatives' arithmetic: higher-order Newton–Euler for chains, jet
  arithmetic for the closed forms;
- :mod:`.closed_forms` — the closed-form two-links' M, C, G (written once in
  :mod:`flexjoint.closed_forms`, for the kernels, the NumPy backend and SymPy) compiled;
- :mod:`.linalg` — the in-place Cholesky pair and α0 = M0⁻¹ K0 J0⁻¹ (eq. 4) from it;
- :mod:`.runtime` — :func:`plain` (one numba type for a constant flag),
  :func:`interruptible` (Ctrl-C through a ``nogil`` call), :func:`typed_list` (a typed list
  built by cached code) and pointers at an address (``f64_at``, ``i64_at``);
- :mod:`.passes` — the chain's ABA, CRBA and RNEA passes; :mod:`.calls` — those passes and the
  two jets compiled once per machine as C functions that every compiled caller reaches by
  address (importing it compiles nothing: :func:`.calls.resolve` does, on first use).

The names below are what the rest of flexjoint uses (``from . import _kernels as _k;
_k.aba_into``).
"""

from __future__ import annotations

from .closed_forms import closed_fd, closed_form_terms
from .dynamics import (aba, aba_chain_passes, aba_into, aba_workspace, crba, crba_chain_passes,
                       crba_closed_into, crba_into, id_jets, rnea, rnea_into)
from .linalg import (CHOLESKY_REASSOC_MIN, RECURSIVE_ALPHA0_MIN, alpha0_factor_into,
                     alpha0_inv_mul_into, alpha0_inv_mul_recursive, alpha0_matrix_into,
                     alpha0_mul_into, alpha0_mul_recursive, cho_solve_into, cholesky_into,
                     cholesky_reassociated_into, cholesky_sequential_into)
from .model import (CHAIN, CLOSED_FORM_CODES, PHYSICAL, PRINTED, PRISMATIC, REVOLUTE, KernelModel,
                    closed_form_model, flatten, pack_pinocchio, unflatten)
from .runtime import f64_at, i64_at, inlined, interruptible, plain, typed_list

__all__ = ["CHAIN", "PRINTED", "PHYSICAL", "REVOLUTE", "PRISMATIC", "CLOSED_FORM_CODES",
           "KernelModel", "pack_pinocchio", "closed_form_model", "flatten", "unflatten",
           "aba_workspace", "aba", "aba_into", "aba_chain_passes", "crba", "crba_into", "crba_chain_passes",
           "crba_closed_into", "rnea", "rnea_into", "id_jets",
           "closed_form_terms", "closed_fd", "CHOLESKY_REASSOC_MIN", "RECURSIVE_ALPHA0_MIN", "cholesky_into",
           "cholesky_sequential_into", "cholesky_reassociated_into",
           "cho_solve_into", "alpha0_factor_into", "alpha0_mul_into", "alpha0_inv_mul_into",
           "alpha0_matrix_into", "alpha0_mul_recursive", "alpha0_inv_mul_recursive", "inlined", "interruptible", "plain",
           "typed_list", "f64_at", "i64_at"]
