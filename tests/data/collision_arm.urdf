<?xml version="1.0"?>
<!-- A small arm written for the collision tests of tests/unit/robot/: every URDF collision primitive (box, sphere,
     cylinder), with and without <origin>, on the root, on chain links, on links behind fixed joints and on locked
     fingers; a mesh-only link and a link without <collision>. The mesh is example-robot-data's (a test dependency),
     so that Pinocchio, which loads meshes, can read this file; trajplan never loads it. -->
<robot name="collision_arm">
  <link name="base">
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0.2"/>
      <geometry><box size="0.3 0.2 0.05"/></geometry>
    </collision>
  </link>
  <joint name="mount" type="fixed">
    <parent link="base"/>
    <child link="pedestal"/>
    <origin xyz="0.01 -0.02 0.05" rpy="0 0 0.3"/>
  </joint>
  <link name="pedestal">
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="pedestal"/>
    <child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.15 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
    <collision>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </collision>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0.3 0 0" rpy="0.1 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <collision>
      <origin xyz="0.12 0.01 -0.02" rpy="0.2 0.3 0.4"/>
      <geometry><box size="0.24 0.05 0.04"/></geometry>
    </collision>
  </link>
  <joint name="cover_joint" type="fixed">
    <parent link="l2"/>
    <child link="cover"/>
    <origin xyz="0.2 0 0.03" rpy="0.5 -0.2 0.7"/>
  </joint>
  <link name="cover">
    <collision>
      <origin xyz="0.01 0.02 0.03"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="cover"/>
    <child link="l3"/>
    <origin xyz="0.05 0 0" rpy="0 0.4 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" effort="100" velocity="0.5"/>
  </joint>
  <link name="l3">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <collision>
      <geometry>
        <mesh filename="package://example-robot-data/robots/ur_description/meshes/ur5/collision/wrist3.stl"/>
      </geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="l3"/>
    <child link="tool"/>
    <origin xyz="0.08 0 0"/>
  </joint>
  <link name="tool"/>
  <joint name="finger_a_joint" type="revolute">
    <parent link="l3"/>
    <child link="finger_a"/>
    <origin xyz="0.05 0.02 0" rpy="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="5" velocity="1"/>
  </joint>
  <link name="finger_a">
    <collision>
      <origin xyz="0.02 0 0" rpy="0 0 0.3"/>
      <geometry><box size="0.04 0.01 0.01"/></geometry>
    </collision>
  </link>
  <joint name="finger_b_joint" type="revolute">
    <parent link="l3"/>
    <child link="finger_b"/>
    <origin xyz="0.05 -0.02 0" rpy="0 0 -0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="5" velocity="1"/>
  </joint>
  <link name="finger_b">
    <collision>
      <origin xyz="0.02 0 0" rpy="0.1 0.2 -0.3"/>
      <geometry><cylinder radius="0.005" length="0.04"/></geometry>
    </collision>
  </link>
</robot>
