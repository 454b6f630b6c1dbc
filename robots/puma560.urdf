<?xml version="1.0"?>
<!--
  PUMA 560, six joints: Bendali 2012, tables 4.6 (task), 4.7 (limits) and 4.8 (parameters), which
  are the parameters of Corke's classic "puma560" model (standard Denavit-Hartenberg, inertias about
  the centre of mass, no motor inertia, no friction), with two misprints of table 4.8 corrected from
  Corke: link 4's centre of mass p_y = 0.019 m (the thesis prints 0.19) and link 2's
  Iyy = 0.524 kg m^2 (the thesis prints 0.542).

  Geometry: standard DH places frame i in frame i-1 by Rot_z(theta_i) Trans_z(d_i) Trans_x(a_i)
  Rot_x(alpha_i), theta_i = q_i (no offset: joint zero and sign are the table's), with
  alpha = [pi/2, 0, -pi/2, pi/2, -pi/2, 0], a = [0, 0.4318, 0.0203, 0, 0, 0] m (the thesis's d_i),
  d = [0, 0, 0.15005, 0.4318, 0, 0] m (the thesis's r_i). DH frame i sits at the END of link i (its
  z is joint i+1's axis), so it cannot be a URDF joint's child frame; here URDF link i's frame is
  DH frame i-1 turned by q_i about joint i's axis (z). Then DH frame i is B_i = Trans_z(d_i)
  Trans_x(a_i) Rot_x(alpha_i) in URDF link i, which is joint i+1's origin: xyz = (a_i, 0, d_i),
  rpy = (alpha_i, 0, 0). Joint 1's origin is the base frame (= DH frame 0, z vertical), and the
  fixed joint "tool" puts the tip link "tool" (massless, the chain's leaf) at DH frame 6.

  Inertia (table 4.8): masses [0, 17.4, 4.8, 0.82, 0.34, 0.09] kg; centres of mass in DH frame i
  (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.070), (0, 0.019, 0), (0, 0, 0), (0, 0, 0.032) m for
  links 2-6; diagonal inertias about the centre of mass in DH frame i's axes
    Ixx = [0, 0.13, 0.066, 1.8e-3, 0.3e-3, 0.15e-3], Iyy = [0.35, 0.524, 0.086, 1.3e-3, 0.4e-3, 0.15e-3],
    Izz = [0, 0.539, 0.0125, 1.8e-3, 0.3e-3, 0.04e-3] kg m^2.
  Written below in URDF link i's frame: centre of mass B_i c_i, tensor R_x(alpha_i) I R_x(alpha_i)^T
  (alpha_i = +-pi/2 swaps Iyy and Izz, so the tensors stay diagonal and exact).
  Link 3's moments (Corke's, and the thesis's) break the triangle inequality: Ixx + Izz = 0.0785 <
  Iyy = 0.086 kg m^2, so the tensor is not physically realisable. It is written as it is, because it
  is the thesis's arm (and the golden values' and Corke's); the loader warns about it.
  Link 1 (no mass, 0.35 kg m^2 about joint axis 1): it only ever turns about joint axis 1, so its
  other two moments never enter the torques; Corke's 0 breaks the triangle inequality for no reason,
  so they are set equal to 0.35 (a realisable tensor, the same torques).

  Limits (table 4.7): position +-[pi, 3 pi/4, 3 pi/4, pi, 3 pi/4, 3 pi/4] rad, velocity
  [8, 10, 10, 5, 5, 5] rad/s, torque [97.6, 186.4, 89.4, 24.2, 20.1, 21.3] N m. Not URDF fields (the
  task files carry them): acceleration [10, 12, 12, 8, 8, 8] rad/s^2, jerk [30, 40, 40, 20, 20, 20]
  rad/s^3.
-->
<robot name="puma560">
  <link name="base_link"/>

  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="97.6" velocity="8"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0.35" iyy="0.35" izz="0.35" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="186.4" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.068 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" iyy="0.524" izz="0.539" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="89.4" velocity="10"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0 0.07 0.16415" rpy="0 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" iyy="0.0125" izz="0.086" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="24.2" velocity="5"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.4508" rpy="0 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" iyy="0.0018" izz="0.0013" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="20.1" velocity="5"/>
  </joint>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" iyy="0.0003" izz="0.0004" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.356194490192345" upper="2.356194490192345" effort="21.3" velocity="5"/>
  </joint>

  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" iyy="0.00015" izz="4e-05" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link6"/>
    <child link="tool"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
