<?xml version="1.0"?>
<!-- TRUE model: m0 = 300 kg, I0 = 70, m1 = 10, m2 = 12 kg, a1 = 0.6, a2 = 0.4, b0 = 0.5, b1 = 0.5, b2 = 0.6 m, I1 = 1.2, I2 = 1.0 kg m^2.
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
<robot name="two_link_space_robot">
  <material name="base_grey"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="link_orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="300"/>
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
      <origin xyz="0.6 0 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.2"/>
    </inertial>
    <visual>
      <origin xyz="0.55 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="1.1"/></geometry>
      <material name="link_blue"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <mass value="12"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="1.0"/></geometry>
      <material name="link_orange"/>
    </visual>
  </link>
  <joint name="end_effector_joint" type="fixed">
    <parent link="link2"/>
    <child link="end_effector"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector"/>
</robot>
