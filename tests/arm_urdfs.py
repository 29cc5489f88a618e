"""Hand-written URDFs for the arms "as they come" tests: one per class of vendor-file trouble.

- :func:`continuous_arm` — a 3-joint spatial arm whose first joint is ``continuous`` about z
  (Pinocchio: ``JointModelRUBZ``) and whose third is ``continuous`` about the unaligned axis
  (0, 0.6, 0.8) (``JointModelRevoluteUnboundedUnaligned``); ``continuous=False`` writes the same
  arm with those joints as ``revolute`` with wide limits (±1000 rad), the reference the tests
  compare against;
- :func:`gripper_arm` — a 2-joint arm carrying a two-finger gripper: ``finger_left`` (prismatic)
  and ``finger_right``, which mimics it (multiplier −1, offset 0.01 m), plus a fixed joint with a
  ``<mimic>`` (which moves nothing);
- :func:`cad_inertia_arm` — a 2-joint arm whose second link's inertia breaks the triangle
  inequality by a given fraction (principal moments a, b, (1 + v)(a + b), rotated off the link
  axes so the tensor has off-diagonal entries), as CAD exports of rod-like links do;
- :func:`point_mass_wrist` — a 3-joint arm whose last joint turns a point mass about an axis
  through it: M(q) is singular everywhere, and only that joint is to blame.

Each function writes the file into ``folder`` and returns its path. Units: m, kg, kg·m².
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["continuous_arm", "gripper_arm", "cad_inertia_arm", "point_mass_wrist", "CAD_MOMENTS", "CAD_RPY"]

_NS = 'xmlns:flexjoint="urn:flexjoint:urdf:1"'


def _inertial(mass: float, xyz: str, rpy: str, ixx: float, ixy: float, ixz: float, iyy: float, iyz: float,
              izz: float) -> str:
    v = [repr(float(x)) for x in (mass, ixx, ixy, ixz, iyy, iyz, izz)]  # exact round trip
    return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{v[0]}"/>'
            f'<inertia ixx="{v[1]}" ixy="{v[2]}" ixz="{v[3]}" iyy="{v[4]}" iyz="{v[5]}" izz="{v[6]}"/>'
            '</inertial>')


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, rpy: str, axis: str, limit: str) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{limit}</joint>')


def _write(folder: Path, name: str, body: str) -> Path:
    path = Path(folder) / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}" {_NS}>\n{body}\n</robot>\n')
    return path


def continuous_arm(folder: Path, continuous: bool = True) -> Path:
    """The 3-joint arm with two continuous joints (module docstring); ``continuous=False``: the same
    arm with them written as revolute joints with limits ±1000 rad."""
    free = '<limit effort="40" velocity="2"/>' if continuous else \
        '<limit lower="-1000" upper="1000" effort="40" velocity="2"/>'
    kind = "continuous" if continuous else "revolute"
    body = "\n".join([
        '<link name="base"/>',
        f'<link name="l1">{_inertial(2.3, "0.03 -0.02 0.15", "0.1 -0.2 0.3", 0.031, 0.002, -0.003, 0.027, 0.001, 0.012)}</link>',
        '<link name="l2">' + _inertial(1.7, "0.21 0.04 -0.03", "-0.3 0.2 0.1", 0.006, -0.001, 0.0015, 0.024,
                                       0.0008, 0.022) + '</link>',
        '<link name="l3">' + _inertial(0.9, "0.05 0.01 0.02", "0.2 0.1 -0.4", 0.004, 0.0004, -0.0003, 0.006,
                                       0.0005, 0.005) + '</link>',
        _joint("spin", kind, "base", "l1", "0.01 0.02 0.10", "0.05 -0.1 0.2", "0 0 1", free),
        _joint("shoulder", "revolute", "l1", "l2", "0 0 0.3", "0.3 0 -0.2", "0 1 0",
               '<limit lower="-2" upper="1.5" effort="80" velocity="2"/>'),
        _joint("roll", kind, "l2", "l3", "0.4 0 0", "0 0.25 0", "0 0.6 0.8", free),
        '<flexjoint:gravity value="0 0 -9.81"/>',
    ])
    return _write(folder, "continuous_arm" if continuous else "continuous_arm_as_revolute", body)


def gripper_arm(folder: Path) -> Path:
    """A 2-joint arm with a two-finger gripper whose right finger mimics the left one."""
    rod = _inertial(1.0, "0.25 0 0", "0 0 0", 0.001, 0.0, 0.0, 0.02, 0.0, 0.02)
    finger = _inertial(0.05, "0 0 0.02", "0 0 0", 1e-5, 0.0, 0.0, 1e-5, 0.0, 1e-5)
    body = "\n".join([
        '<link name="base"/>', f'<link name="upper">{rod}</link>', f'<link name="fore">{rod}</link>',
        f'<link name="hand">{_inertial(0.3, "0 0 0.03", "0 0 0", 3e-4, 0, 0, 3e-4, 0, 2e-4)}</link>',
        f'<link name="left">{finger}</link>', f'<link name="right">{finger}</link>', '<link name="pad"/>',
        _joint("j1", "revolute", "base", "upper", "0 0 0.1", "0 0 0", "0 0 1",
               '<limit lower="-3" upper="3" effort="50" velocity="2"/>'),
        _joint("j2", "revolute", "upper", "fore", "0.5 0 0", "0 0 0", "0 1 0",
               '<limit lower="-2" upper="2" effort="30" velocity="2"/>'),
        _joint("wrist_mount", "fixed", "fore", "hand", "0.5 0 0", "0 0 0", "1 0 0", ""),
        _joint("finger_left", "prismatic", "hand", "left", "0 0.02 0.05", "0 0 0", "0 1 0",
               '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'),
        _joint("finger_right", "prismatic", "hand", "right", "0 -0.02 0.05", "0 0 0", "0 1 0",
               '<limit lower="-0.04" upper="0.01" effort="20" velocity="0.2"/>')
        .replace("</joint>", '<mimic joint="finger_left" multiplier="-1" offset="0.01"/></joint>'),
        _joint("pad_mount", "fixed", "left", "pad", "0 0 0.04", "0 0 0", "1 0 0", "")
        .replace("</joint>", '<mimic joint="finger_left"/></joint>'),
    ])
    return _write(folder, "gripper_arm", body)


#: Principal moments (a, b) of the CAD-rounded link [kg·m²]; the third is (1 + violation)(a + b).
CAD_MOMENTS = (0.0004, 0.0196)
#: Its principal axes: the rotation ``R = Rz(0.7) Ry(-0.4) Rx(0.3)`` of the link frame.
CAD_RPY = (0.3, -0.4, 0.7)


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def cad_tensor(violation: float) -> np.ndarray:
    """The CAD-rounded link's inertia tensor in its link frame [kg·m²] (principal moments
    :data:`CAD_MOMENTS` and ``(1 + violation)(a + b)``, axes :data:`CAD_RPY`)."""
    a, b = CAD_MOMENTS
    R = _rpy_matrix(*CAD_RPY)
    return R @ np.diag([a, b, (1.0 + violation) * (a + b)]) @ R.T


def cad_inertia_arm(folder: Path, violation: float = 0.01) -> Path:
    """A 2-joint arm whose second link (``rod``) breaks the triangle inequality by ``violation``."""
    I = cad_tensor(violation)
    rod = _inertial(1.2, "0.3 0 0", "0 0 0", I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])
    body = "\n".join([
        '<link name="base"/>',
        f'<link name="upper">{_inertial(2.0, "0 0 0.2", "0 0 0", 0.03, 0, 0, 0.03, 0, 0.01)}</link>',
        f'<link name="rod">{rod}</link>',
        _joint("j1", "revolute", "base", "upper", "0 0 0.1", "0 0 0", "0 0 1",
               '<limit lower="-3" upper="3" effort="50" velocity="2"/>'),
        _joint("j2", "revolute", "upper", "rod", "0 0 0.4", "0 0 0", "0 1 0",
               '<limit lower="-2" upper="2" effort="30" velocity="2"/>'),
    ])
    return _write(folder, "cad_inertia_arm", body)


def point_mass_wrist(folder: Path) -> Path:
    """A 3-joint arm whose last joint (``wrist``) turns a 0.5 kg point mass about an axis through it."""
    rod = _inertial(1.0, "0.25 0 0", "0 0 0", 0.001, 0.0, 0.0, 0.02, 0.0, 0.02)
    body = "\n".join([
        '<link name="base"/>', f'<link name="upper">{rod}</link>', f'<link name="fore">{rod}</link>',
        f'<link name="tip">{_inertial(0.5, "0 0 0", "0 0 0", 0, 0, 0, 0, 0, 0)}</link>',
        _joint("j1", "revolute", "base", "upper", "0 0 0.1", "0 0 0", "0 0 1",
               '<limit lower="-3" upper="3" effort="50" velocity="2"/>'),
        _joint("j2", "revolute", "upper", "fore", "0.5 0 0", "0 0 0", "0 1 0",
               '<limit lower="-2" upper="2" effort="30" velocity="2"/>'),
        _joint("wrist", "revolute", "fore", "tip", "0.5 0 0", "0 0 0", "1 0 0",
               '<limit lower="-3" upper="3" effort="5" velocity="2"/>'),
    ])
    return _write(folder, "point_mass_wrist", body)
