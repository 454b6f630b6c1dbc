<?xml version="1.0"?>
<!--
  A made-up revolute-prismatic-revolute arm for the dynamics tests: skewed (non-unit, non-axis-aligned)
  joint axes, rpy origins, inertial frames rotated by rpy, full inertia tensors, a fixed joint between
  two actuated joints and a fixed tool link. Not a real robot; every value is arbitrary but realisable.
-->
<robot name="rpr">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <origin xyz="0.1 -0.05 0.3" rpy="0.2 -0.1 0.4"/>
    <axis xyz="0.3 0.4 1.2"/>
    <limit lower="-3" upper="3" effort="80" velocity="2"/>
    <dynamics friction="1.5" damping="0.7"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.05 0.02 0.15" rpy="0.3 0.2 -0.5"/>
      <mass value="3.2"/>
      <inertia ixx="0.05" ixy="0.004" ixz="-0.003" iyy="0.06" iyz="0.002" izz="0.03"/>
    </inertial>
  </link>
  <joint name="j2" type="prismatic">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0.0 0.1 0.25" rpy="1.5707963267948966 0 0.3"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-0.2" upper="0.4" effort="200" velocity="0.5"/>
    <dynamics friction="4.0" damping="12.0"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="-0.02 0.1 0.03" rpy="0 0.4 0.1"/>
      <mass value="2.1"/>
      <inertia ixx="0.02" ixy="-0.001" ixz="0.002" iyy="0.015" iyz="0.0005" izz="0.025"/>
    </inertial>
  </link>
  <joint name="elbow_mount" type="fixed">
    <parent link="l2"/>
    <child link="mount"/>
    <origin xyz="0.05 0.2 0.0" rpy="0 -0.7 0.2"/>
  </joint>
  <link name="mount">
    <inertial>
      <origin xyz="0.01 0.0 0.02"/>
      <mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0009"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="mount"/>
    <child link="l3"/>
    <origin xyz="0.0 0.0 0.12" rpy="-0.3 0.5 0.0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="3"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0.0 0.08 0.01" rpy="0.1 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.008" ixy="0.0002" ixz="0" iyy="0.006" iyz="-0.0003" izz="0.007"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="l3"/>
    <child link="tool"/>
    <origin xyz="0 0.2 0" rpy="0 0 1.0"/>
  </joint>
  <link name="tool"/>
</robot>
