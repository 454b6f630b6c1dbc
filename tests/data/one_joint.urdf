<?xml version="1.0"?>
<!--
  One revolute joint about the vertical axis carrying a body of inertia 0.5 kg·m² about that axis (its centre
  of mass on the axis), so gravity gives no torque and τ = I q̈ exactly: the closed-form cases of the
  refinement's tests (one joint under an acceleration, velocity or torque limit). Made up for the tests.
-->
<robot name="one_joint">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="body"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="100"/>
  </joint>
  <link name="body">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.5"/>
    </inertial>
  </link>
</robot>
