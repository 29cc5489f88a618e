"""flexjoint: flexible-joint (elastic-joint) robot arms on Pinocchio.

The link side ``M(q) q̈ + C(q, q̇) q̇ + G(q)`` comes from a URDF through Pinocchio (or from a
closed-form backend); a spring–motor layer (motor inertia J, damping B, joint stiffness K per
joint) turns it into the flexible-joint plant of eq. (1) of the paper (docs/MODEL.md).
"""

from . import _numba_cache, _numba_inline

_numba_cache.install()  # before any compiled function is defined: the cache sees every edit
_numba_inline.install()  # numba's inliner without its quadratic copy (first compiles)

from .loading import load  # noqa: E402
from .robot import FlexibleJointRobot, TruePlant  # noqa: E402

__all__ = ["FlexibleJointRobot", "TruePlant", "load"]
__version__ = "0.1.0"
