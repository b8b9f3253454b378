<?xml version="1.0"?>
<!-- Three revolute joints with a fixed joint in the middle of the chain: the link
     after the fixed joint carries mass that must be merged into its parent
     (Robotics Toolbox issue #636 gets this wrong). Axes are not aligned. -->
<robot name="fixed_middle">
  <link name="base"/>
  <link name="a">
    <inertial><origin xyz="0.05 0.01 0.1" rpy="0.1 0 0.2"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.0" iyy="0.03" iyz="0.002" izz="0.025"/></inertial>
  </link>
  <link name="b">
    <inertial><origin xyz="0.15 0.0 0.02" rpy="0 0.3 0"/><mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0.0005" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <link name="mid">
    <inertial><origin xyz="0.05 0.02 0.0" rpy="0 0 0"/><mass value="0.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
  </link>
  <link name="c">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="0.7"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/><origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="a"/><child link="b"/><origin xyz="0.05 0 0.2" rpy="0.2 0.1 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/>
    <dynamics damping="0.3"/>
  </joint>
  <joint name="weld" type="fixed">
    <parent link="b"/><child link="mid"/><origin xyz="0.3 0 0" rpy="0 0 0.4"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="mid"/><child link="c"/><origin xyz="0.1 0.02 0" rpy="0 0 0"/>
    <axis xyz="0.6 0.8 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/>
    <dynamics damping="0.2"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="c"/><child link="tool"/><origin xyz="0.2 0 0.01" rpy="0 0 0"/>
  </joint>
</robot>
