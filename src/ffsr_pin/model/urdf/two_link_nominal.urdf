<?xml version="1.0"?>
<!-- NOMINAL model (the paper's estimates): m0 = 280, m1 = 8, m2 = 15 kg, a1 = 0.5, a2 = 0.3, b1 = 0.45, b2 = 0.55 m; b0, I0, I1, I2 as in the true model.
     Planar two-link free-floating space robot of Zhang, Fang and Ye, Section 5.
     Reading of the paper's symbols: b0 is the vector from the base's centre of
     mass C0 to joint 1; a_i from joint J_i to link i's centre of mass C_i; b_i
     from C_i to joint J_(i+1) (b2: to the end effector, frame "end_effector").
     Both joints are revolute about z; every centre of mass lies in the xy
     plane, so the motion is planar.
     The paper gives only the in-plane (z) moments I0, I1, I2. Out-of-plane
     components are chosen physically valid (principal moments obey the
     triangle inequality) and never excited by the planar motion:
       base: a cube-like body, Ixx = Iyy = Izz = I0;
       links: slender rods along x, Iyy = Izz = I_i, Ixx = 0.01 kg m^2. -->
<robot name="two_link_space_robot_nominal">
  <material name="base_grey"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="280"/>
      <inertia ixx="70" ixy="0" ixz="0" iyy="70" iyz="0" izz="70"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 1.0 1.0"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.2"/>
    </inertial>
    <visual>
      <origin xyz="0.475 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.95"/></geometry>
      <material name="link_blue"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.95 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="0.425 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.85"/></geometry>
      <material name="link_orange"/>
    </visual>
  </link>
  <joint name="end_effector_joint" type="fixed">
    <parent link="link2"/>
    <child link="end_effector"/>
    <origin xyz="0.85 0 0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector"/>
</robot>
