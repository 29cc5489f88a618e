"""Hand-written test URDFs (strings built into Pinocchio models); :mod:`flexjoint.chains` is the
library's generator of benchmark chains, this is the tests' fixed set.

``spatial_3dof_urdf()`` is a 3-joint *spatial* serial arm: a revolute joint about z, a revolute
joint about the non-principal axis (0, 0.6, 0.8) (Pinocchio: ``JointModelRevoluteUnaligned``), and a
prismatic joint along (0.6, 0, 0.8) (``JointModelPrismaticUnaligned``); the joint origins carry
non-trivial roll-pitch-yaw rotations, the links have off-centre centres of mass and full
(off-diagonal, physically valid: positive definite, triangle inequality) rotational inertias.

``tree_3dof_model()`` is a small *tree*: ``link1`` (revolute about y) carries two branches,
``left`` (revolute about the unaligned axis (0.8, 0, 0.6)) and ``right`` (prismatic along z).

Import them from any test as ``from urdf_fixtures import spatial_3dof_urdf`` (pytest's default "prepend"
import mode puts ``tests/`` on ``sys.path``).
"""

from __future__ import annotations

import os
import tempfile

__all__ = ["SPATIAL_3DOF_URDF", "TREE_3DOF_URDF", "spatial_3dof_urdf", "spatial_3dof_model", "tree_3dof_model"]

#: Units: m, kg, kg·m². Inertias are about the link's centre of mass, in the link frame.
SPATIAL_3DOF_URDF = """<?xml version="1.0"?>
<robot name="spatial_3dof">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.03 -0.02 0.15" rpy="0.1 -0.2 0.3"/>
      <mass value="2.3"/>
      <inertia ixx="0.031" ixy="0.002" ixz="-0.003" iyy="0.027" iyz="0.001" izz="0.012"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.21 0.04 -0.03" rpy="-0.3 0.2 0.1"/>
      <mass value="1.7"/>
      <inertia ixx="0.006" ixy="-0.001" ixz="0.0015" iyy="0.024" iyz="0.0008" izz="0.022"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.05 0.01 0.02" rpy="0.2 0.1 -0.4"/>
      <mass value="0.9"/>
      <inertia ixx="0.004" ixy="0.0004" ixz="-0.0003" iyy="0.006" iyz="0.0005" izz="0.005"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0.01 0.02 0.10" rpy="0.05 -0.1 0.2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="10"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.02 -0.03 0.30" rpy="0.4 0.3 -0.2"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="10"/>
  </joint>
  <joint name="j3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.35 0.05 -0.02" rpy="-0.2 0.5 0.1"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-0.2" upper="0.2" effort="100" velocity="1"/>
  </joint>
</robot>
"""


def spatial_3dof_urdf(directory: str | os.PathLike | None = None) -> str:
    """Write :data:`SPATIAL_3DOF_URDF` to a file and return its path.

    :param directory: folder to write ``spatial_3dof.urdf`` into (e.g. pytest's ``tmp_path``);
        ``None`` writes to a fresh temporary directory.
    """
    if directory is None:
        directory = tempfile.mkdtemp(prefix="flexjoint_chains_")
    path = os.path.join(os.fspath(directory), "spatial_3dof.urdf")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(SPATIAL_3DOF_URDF)
    return path


def spatial_3dof_model():
    """The arm as a ``pinocchio.Model`` (fixed base, nq = nv = 3, gravity (0, 0, −9.81))."""
    import pinocchio as pin

    return pin.buildModelFromXML(SPATIAL_3DOF_URDF)


#: A 3-joint tree: base → link1 (RY) → {left (RevoluteUnaligned), right (PZ)}.
TREE_3DOF_URDF = """<?xml version="1.0"?>
<robot name="tree_3dof">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.1 0.0 0.2" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.018" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="left">
    <inertial>
      <origin xyz="0.0 0.15 0.05" rpy="0.2 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.006" ixy="0" ixz="0.0005" iyy="0.003" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <link name="right">
    <inertial>
      <origin xyz="0.02 -0.1 0.0" rpy="0 0.3 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0.0002" izz="0.004"/>
    </inertial>
  </link>
  <joint name="t1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <joint name="t2" type="revolute">
    <parent link="link1"/><child link="left"/>
    <origin xyz="0.2 0.05 0.3" rpy="0 0.2 0.1"/><axis xyz="0.8 0 0.6"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/>
  </joint>
  <joint name="t3" type="prismatic">
    <parent link="link1"/><child link="right"/>
    <origin xyz="0.2 -0.05 0.3" rpy="0.3 0 -0.2"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.2" effort="10" velocity="1"/>
  </joint>
</robot>
"""


def tree_3dof_model():
    """:data:`TREE_3DOF_URDF` as a ``pinocchio.Model`` (joint t1 parents both t2 and t3)."""
    import pinocchio as pin

    return pin.buildModelFromXML(TREE_3DOF_URDF)
