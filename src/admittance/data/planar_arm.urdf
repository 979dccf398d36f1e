<?xml version="1.0"?>
<!-- A planar three-link arm moving in the vertical x-z plane (gravity along -z), shipped with
     admittance so that the robot tests and examples/planar_arm.toml need no large file.
     Links are uniform rods (lengths 0.40, 0.35, 0.25 m; masses 3.0, 2.0, 1.0 kg) along the
     link's x axis; the three revolute joints turn about y; the frame "tool" is at the tip. -->
<robot name="planar_arm">
  <link name="base"/>

  <link name="link1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="80.0" lower="-3.1416" upper="3.1416" velocity="3.0"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.175 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0204166667" iyz="0" izz="0.0204166667"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="40.0" lower="-2.6" upper="2.6" velocity="3.0"/>
    <dynamics damping="0.3" friction="0.0"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0052083333" iyz="0" izz="0.0052083333"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="15.0" lower="-2.6" upper="2.6" velocity="4.0"/>
    <dynamics damping="0.1" friction="0.0"/>
  </joint>

  <link name="tool"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
</robot>
