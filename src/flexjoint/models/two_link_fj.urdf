<?xml version="1.0"?>
<!--
  The paper's Table 1 arm as a *physical* two-link flexible-joint robot (flexjoint; docs/MODEL.md,
  section 4, "two-link-physical").

  Link side (read by Pinocchio / urdfdom):
    point masses m1 = 2 kg, m2 = 3 kg at the link tips, l1 = l2 = 1 m, two revolute joints with
    relative angles in the vertical x-z plane. Each link lies along +x of its joint frame; the joint
    axes are (0, -1, 0), so a positive angle raises the arm against gravity (-z); q = 0 is horizontal
    (gravity torque at rest on joint 1: (m1 + m2) g l1 + m2 g l2 = 78.4 N*m).
    The point masses have a zero rotational inertia about their centre of mass.

  Spring-motor layer (read by flexjoint, ignored by urdfdom, which skips unknown top-level elements):
    <flexjoint:transmission joint=... stiffness=K [N*m/rad] motor_inertia=J [kg*m^2]
                            motor_damping=B [N*m*s/rad]/>   per joint, eq. (1) of the paper;
    <flexjoint:gravity value="gx gy gz"/> [m/s^2], the world gravity (Table 1: g = 9.8).
-->
<robot name="two-link" xmlns:flexjoint="urn:flexjoint:urdf:1">

  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="100" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="100" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <!-- flexjoint extension: the spring-motor layer of eq. (1), Table 1 values. -->
  <flexjoint:transmission joint="joint1" stiffness="100" motor_inertia="1" motor_damping="0.9"/>
  <flexjoint:transmission joint="joint2" stiffness="100" motor_inertia="1" motor_damping="0.9"/>
  <flexjoint:gravity value="0 0 -9.8"/>

</robot>
