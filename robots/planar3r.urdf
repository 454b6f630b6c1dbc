<?xml version="1.0"?>
<!--
  Planar 3R arm: Bendali 2012, tables 4.2 (geometry and inertia) and 4.3 (limits).

  Geometry: the three joint axes are vertical (z), so gravity (0, 0, -9.81) gives no joint torque;
  the arm moves in the horizontal plane (in a vertical plane it could not even hold itself up within
  its torque limits). Joint zero and sign are the table's (theta_i = q_i): at q = 0 the arm is
  stretched along the base x axis. Link lengths 0.7, 0.5, 0.5 m (joint i+1 at x = L_i in link i's
  frame); the fixed joint "tool" puts a frame at the tip of link 3 (massless, the chain's leaf).

  Inertia (table 4.2): masses 7, 5, 5 kg; centres of mass 0.35, 0.5, 0.5 m from the joint along the
  link; Izz = 0.8, 0.5, 0.5 kg m^2 about the centre of mass (about the joint they would give negative
  centre-of-mass moments: 0.5 - 5 * 0.5^2 < 0, so the table cannot mean that).
  Ixx, Iyy (not given): every link only ever turns about z, so these moments never enter the
  torques; they are set equal to Izz, so that each tensor is physically realisable.

  Limits (table 4.3): position +-[pi, 3 pi/4, 3 pi/4] rad, velocity 3, 3, 3 rad/s, torque 30, 25,
  25 N m. Not URDF fields (the task files carry them): acceleration 8, 8, 8 rad/s^2, jerk 10, 15,
  20 rad/s^3.
-->
<robot name="planar3r">
  <link name="base_link"/>

  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="30" velocity="3"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.35 0 0" rpy="0 0 0"/>
      <mass value="7"/>
      <inertia ixx="0.8" iyy="0.8" izz="0.8" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.7 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="25" velocity="3"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="25" velocity="3"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
