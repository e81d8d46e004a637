<?xml version="1.0"?>
<!--
  A generic 6-joint arm for examples/own_robot.py; not a real robot. Written by gpdmp (MIT),
  a copy of tests/data/arm6.urdf. Like real URDFs it references package:// meshes (gpdmp.arm.load_arm
  drops them: only the kinematics is needed), has rotated joint origins, a continuous joint,
  velocity limits, a fixed tip link (tool0) and a second fixed branch (camera_link), so the
  tip must be named: load_arm("arm6.urdf", tip="tool0").
-->
<robot name="arm6">
  <mujoco>
    <compiler meshdir="meshes_that_do_not_exist" fusestatic="true" discardvisual="false"/>
  </mujoco>

  <link name="base_link">
    <visual>
      <geometry><mesh filename="package://arm6_description/meshes/base.stl"/></geometry>
    </visual>
    <collision>
      <geometry><cylinder radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="link1">
    <inertial>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://arm6_description/meshes/link1.dae"/></geometry>
    </visual>
  </link>
  <link name="link2">
    <collision>
      <geometry><mesh filename="package://arm6_description/meshes/link2.stl" scale="0.001 0.001 0.001"/></geometry>
    </collision>
  </link>
  <link name="link3">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </visual>
  </link>
  <link name="link4"/>
  <link name="link5">
    <inertial>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="link6"/>
  <link name="tool0"/>
  <link name="camera_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="50" velocity="2.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0.05 0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9" upper="1.9" effort="50" velocity="2.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 -0.02 0.35" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="2.5"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.3 0 0.03" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="10" velocity="3.0"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.05" rpy="0 -1.5707963267948966 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="10" velocity="3.0"/>
  </joint>
  <joint name="joint6" type="continuous">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="5" velocity="4.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link6"/><child link="tool0"/>
    <origin xyz="0.06 0 0.01" rpy="0.1 0.2 0.3"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="link1"/><child link="camera_link"/>
    <origin xyz="0.05 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>
