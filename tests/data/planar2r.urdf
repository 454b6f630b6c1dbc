<?xml version="1.0"?>
<!-- A planar 2R arm in the horizontal plane (joint axes along z: no gravity torque), links 0.5 m and 0.4 m, with
     collision cylinders along its links: the obstacle and via point tests (tests/e2e/test_obstacles.py). -->
<robot name="planar2r">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="20" velocity="3"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.07" iyy="0.07" izz="0.07" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="3"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.03" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <collision>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.4"/></geometry>
    </collision>
  </link>
</robot>
