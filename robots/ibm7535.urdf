<?xml version="1.0"?>
<!--
  IBM 7535 B04, simplified to a planar 2R SCARA: Bendali 2012, table 4.1 (modified DH, Khalil's convention).

  Geometry: both joint axes vertical (z), so gravity (0, 0, -9.81) gives no joint torque; the arm
  moves in the horizontal plane. Joint zero and sign are the table's (theta_i = q_i): at q = 0 both
  links lie along the base x axis. Link 1 is 0.4 m long (joint 2 at x = 0.4 m in link 1's frame),
  link 2 is 0.25 m long; the fixed joint "tool" puts a frame at the tip of link 2, so a payload at
  the tip has its centre of mass at (0, 0, 0) in the tip link "tool" (massless, the chain's leaf).

  Link 1: the table gives Izz = 1.6 kg m^2 about joint axis 1 and no mass: mass 0, centre of mass at
    the joint (any point would do with no mass), Izz = 1.6 kg m^2.
  Link 2: mass 15 kg, centre of mass 0.125 m from joint 2 along the link. The table's 0.43 kg m^2 is
    about joint 2 (Khalil's convention, the one the thesis writes its tables in, and the only reading
    under which the thesis's example-1 times are attainable); about the centre of mass, as URDF
    needs it: 0.43 - 15 * 0.125^2 = 0.195625 kg m^2.
  Ixx, Iyy (not given): both links only ever turn about z, so the angular velocity stays along z and
    these moments never enter the torques; they are set equal to Izz, so that each tensor is
    physically realisable (positive, triangle inequality holds strictly).
  Payload of examples 1 and 2 (6 kg, 0.01 kg m^2 at the tip of link 2): a task-level payload, not
    part of this file.

  Limits (table 4.1): torque 25, 9 N m. The thesis gives no position limit (joints are "continuous"),
  no velocity limit (velocity="0" is URDF's placeholder: 0 means "not given by the thesis", not a
  zero limit), and no acceleration or jerk limits.
-->
<robot name="ibm7535">
  <link name="base_link"/>

  <joint name="j1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="25" velocity="0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="1.6" iyy="1.6" izz="1.6" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.195625" iyy="0.195625" izz="0.195625" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
