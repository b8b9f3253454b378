<?xml version="1.0"?>
<!-- The chapter's two-link arm (Fig. 1, Table 1, Appendix 2) as a URDF.
     The arm moves in the world x-z plane: q1 is measured from the horizontal x axis
     and the joint axes point along -y, so positive angles turn x towards z (up);
     gravity is along -z. The links are uniform rods of length 2 lc (ERRATA.md):
     I_com = m (2 lc)^2 / 12 about the axes across the rod. -->
<robot name="two_link">
  <link name="base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0166666666666666667" iyz="0" izz="0.0166666666666666667"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0166666666666666667" iyz="0" izz="0.0166666666666666667"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.3" upper="6.3" effort="1000" velocity="100"/>
    <dynamics damping="1"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.3" upper="6.3" effort="1000" velocity="100"/>
    <dynamics damping="1"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
