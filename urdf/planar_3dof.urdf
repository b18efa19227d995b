<?xml version="1.0"?>
<!--
  The planar three-link arm of Table I of "Trajectory Tracking of Robotic Manipulator using
  Terminal Sliding Mode Control" (after Ben Romdhane and Damak, 2015), for tsmc_pin.

  Geometry. Each link frame sits on its joint with x along the link. The arm moves in the
  vertical x-z plane: the joint axes are -y, so a positive angle lifts the link and, with
  Pinocchio's default gravity (0, 0, -9.81), the gravity torques have the paper's form
  G1 = k1 cos q1 + k2 cos(q1 + q2) + k3 cos(q1 + q2 + q3). At q = 0 the arm is horizontal
  along +x.

  Numbers (Table I): L1 = L2 = 0.5 m; Lc1 = 0.25, Lc2 = 0.35, Lc3 = 0.15 m;
  m1 = 0.5, m2 = 1.0, m3 = 0.2 kg; J1 = 0.12, J2 = 0.25, J3 = 0.3 kg m^2, each the link's moment
  of inertia about its centre of mass, about the joint axis (iyy). The other two principal
  moments are set equal to J_i: they do not enter the planar dynamics and keep the inertia
  physically valid (triangle inequality).

  L3 is not given in the paper. We choose L3 = 0.3 m, which puts the centre of mass of link 3
  (Lc3 = 0.15 m) at its middle. L3 places only the "tip" frame; it never enters the dynamics.

  Limits are not in the paper: +-pi rad (the reference 0.2 + 2 sin 2t stays within
  [-1.8, 2.2] rad), 10 rad/s and 200 N m, none of which the paper's experiment reaches.
  The numbers also live in tsmc_pin.PaperParameters; a test checks that the two agree.
-->
<robot name="planar_3dof">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link_blue"><color rgba="0.20 0.45 0.80 1"/></material>
  <material name="link_orange"><color rgba="0.93 0.55 0.15 1"/></material>
  <material name="link_green"><color rgba="0.25 0.65 0.35 1"/></material>
  <material name="joint_dark"><color rgba="0.15 0.15 0.15 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.1"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="200" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.12" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.12"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry>
      <material name="link_blue"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="200" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.35 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.25" ixy="0" ixz="0" iyy="0.25" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.018" length="0.5"/></geometry>
      <material name="link_orange"/>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="200" velocity="10"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.025" length="0.05"/></geometry>
      <material name="joint_dark"/>
    </visual>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
      <material name="link_green"/>
    </visual>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link3"/>
    <child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="joint_dark"/>
    </visual>
  </link>
</robot>
