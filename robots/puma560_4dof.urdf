<?xml version="1.0"?>
<!--
  PUMA 560 reduced to its first four joints: Bendali 2012, tables 4.4 (task) and 4.5 (parameters),
  modified Denavit-Hartenberg parameters of Khalil and Kleinfinger.

  Geometry: frame i is placed in frame i-1 by Rot_x(alpha_i) Trans_x(d_i) Rot_z(theta_i) Trans_z(r_i),
  theta_i = q_i (no offset: joint zero and sign are the table's). Rot_z(theta) commutes with
  Trans_z(r), so joint i's URDF origin is Trans_x(d_i) Rot_x(alpha_i) Trans_z(r_i), i.e.
  xyz = (d_i, -r_i sin(alpha_i), r_i cos(alpha_i)), rpy = (alpha_i, 0, 0), axis z, and each URDF link
  frame is the table's frame i. With alpha = [0, pi/2, 0, 0], d = [0, 0, 0.4318, 0.4331] m,
  r = [0, 0, -0.15, 0] m: origins (0,0,0), (0,0,0) rpy (pi/2,0,0), (0.4318,0,-0.15), (0.4331,0,0).
  Joint 1's axis is the base z axis (vertical: gravity (0, 0, -9.81) acts on joints 2-4).

  Inertia (table 4.5): masses [0, 17.4, 5.62, 2.34] kg, centres of mass (a, b, c) in frame i:
  (0,0,0), (0.068,-0.006,-0.2275), (0.12,0,0.012), (0.128,0,0) m. The table's inertias
    Ixx = [0, 1.031, 0.0143, 0.00503], Iyy = [0, 1.505, 0.2324, 0.00503],
    Izz = [0.35, 0.620, 0.2514, 0.05504], Iyz = [0, -0.023, 0, 0], Ixz = [0, 0.269, 0.0047, 0],
    Ixy = [0, 0.00709, 0, 0] kg m^2 (tensor entries)
  are about the link-frame origin (Khalil's standard parameters: link 2's values are Corke's
  centre-of-mass inertias shifted by the parallel-axis theorem). URDF wants them about the centre
  of mass: I_com = I_origin - m (|c|^2 E - c c^T), exact in decimals, written below.
  Shifted so, links 3 and 4 break the triangle inequality (link 3's principal moments 0.01245504 +
  0.15066272 < 0.17150768) and link 4 has a negative moment (iyy = -0.03330856): the
  thesis's data are not physically realisable. They are written as they are, because they are the
  thesis's arm; the loader warns about them.
  Link 1 (no mass, Izz = 0.35 about joint axis 1): it only ever turns about joint axis 1, so its
  Ixx and Iyy never enter the torques; the thesis gives 0, which breaks the triangle inequality for
  no reason, so they are set equal to Izz (a realisable tensor, the same torques).

  Limits (table 4.5): torque [97.6, 186.4, 89.4, 20.1] N m. The thesis gives no position limit for
  this arm (joints are "continuous"), no velocity limit (velocity="0" is URDF's placeholder: 0 means
  "not given by the thesis", not a zero limit), and no acceleration or jerk limits.
-->
<robot name="puma560_4dof">
  <link name="base_link"/>

  <joint name="j1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="97.6" velocity="0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0.35" iyy="0.35" izz="0.35" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="186.4" velocity="0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.068 -0.006 -0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.12981485" iyy="0.52398365" izz="0.538916" ixy="-9.2e-06" ixz="-0.000178" iyz="0.000751"/>
    </inertial>
  </link>

  <joint name="j3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 -0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="89.4" velocity="0"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.12 0 0.012" rpy="0 0 0"/>
      <mass value="5.62"/>
      <inertia ixx="0.01349072" iyy="0.15066272" izz="0.170472" ixy="0" ixz="0.0127928" iyz="0"/>
    </inertial>
  </link>

  <joint name="j4" type="continuous">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.4331 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="20.1" velocity="0"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="0.128 0 0" rpy="0 0 0"/>
      <mass value="2.34"/>
      <inertia ixx="0.00503" iyy="-0.03330856" izz="0.01670144" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
</robot>
