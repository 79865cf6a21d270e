<?xml version="1.0"?>
<!-- A series-elastic 2-link arm in the xz plane: each link driven through a spring. -->
<robot name="series_elastic_2link" xmlns:pc="urn:predictive-control:urdf:1">
  <link name="base"/>
  <!-- Motor 1 on a light rotor; its position and speed are limited. -->
  <joint name="motor1" type="revolute">
    <parent link="base"/>
    <child link="rotor1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1" upper="0.1" effort="0" velocity="0.2"/>
  </joint>
  <link name="rotor1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <!-- The spring between rotor 1 and link 1. -->
  <joint name="spring1" type="revolute">
    <parent link="rotor1"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="0" velocity="5"/>
    <dynamics damping="5" friction="0.0"/>
    <pc:passive stiffness="400" rest_position="0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.042" iyz="0" izz="0.042"/>
    </inertial>
  </link>
  <!-- Motor 2 on a light rotor at the end of link 1. -->
  <joint name="motor2" type="revolute">
    <parent link="link1"/>
    <child link="rotor2"/>
    <origin xyz="0.5 0 0" rpy="0 1.2 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="5"/>
  </joint>
  <link name="rotor2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <joint name="spring2" type="revolute">
    <parent link="rotor2"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="0" velocity="5"/>
    <dynamics damping="2" friction="0.0"/>
    <pc:passive stiffness="150" rest_position="0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.013" iyz="0" izz="0.013"/>
    </inertial>
  </link>
  <joint name="tcp_joint" type="fixed">
    <parent link="link2"/>
    <child link="tcp"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
</robot>
