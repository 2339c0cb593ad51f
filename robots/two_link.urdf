<?xml version="1.0"?>
<!--
  The two-joint arm of the paper "Fractional non-singular fast terminal sliding mode
  control based on disturbance observer" (section 4), as a rigid-body model.

  With gravity 9.8 m/s^2 along -z, Pinocchio's CRBA, Coriolis matrix and generalized
  gravity of this model equal the paper's closed forms
    M = [[v + q01 + 2 q02 cos q2, q01 + q02 cos q2], [q01 + q02 cos q2, q01]],
    C = [[-q02 dq2 sin q2, -q02 (dq1 + dq2) sin q2], [q02 dq1 sin q2, 0]],
    G = [15 g cos q1 + 8.75 g cos(q1 + q2), 8.75 g cos(q1 + q2)],
  with v = 13.33, q01 = 8.98, q02 = 8.75:
    link 1: l1 = 1 m, m1 = 12.5 kg, c.o.m. at 0.5 m, I1 = 1.455 kg m^2 about the joint axis at the c.o.m.
    link 2: m2 = 8.75 kg, c.o.m. at 1.0 m from joint 2, I2 = 0.23 kg m^2 about the joint axis at the c.o.m.
  Both joint axes point along (0, -1, 0); the links point along +x, so q = 0 is horizontal
  and positive angles raise the arm.

  The paper gives no actuator limits; the effort limits below (800 / 400 N m) are this
  project's choice for the "realistic conditions" study: 1.5 and 1.8 times the largest torque
  that inverse dynamics needs along the paper's reference (541 / 222 N m), leaving headroom for
  the disturbance and the transient. The paper case itself runs without saturation.
-->
<robot name="two_link">
  <material name="blue"><color rgba="0.20 0.40 0.80 1.0"/></material>
  <material name="orange"><color rgba="0.90 0.50 0.10 1.0"/></material>
  <material name="grey"><color rgba="0.50 0.50 0.50 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="800" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="12.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.455" iyz="0" izz="1.455"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.06 0.06"/></geometry>
      <material name="blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.06 0.06"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="400" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <mass value="8.75"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.23" iyz="0" izz="0.23"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
    </collision>
  </link>

  <link name="tool"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
