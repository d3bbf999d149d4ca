<?xml version="1.0"?>
<!--
  A DexTAR-like symmetric five-bar (a stated choice in the spirit of ETS Montreal's DexTAR):
  motors at A1 = (-d/2, 0) and A2 = (d/2, 0) with d = 0.118 m, proximal links of 0.09 m,
  distal links of 0.09 m.  Each link a uniform rod: proximal 0.2 kg, distal 0.1 kg,
  centre at mid-length, izz = m L^2 / 12 (ixx = iyy = izz / 2, a lamina in the plane).
  It moves in base_link's x-y plane (horizontal: gravity along -z does no work).
  The open tree is cut at the distal joint: tip1 (end of distal link 1) and tip2 (end of
  distal link 2) coincide on the real mechanism (robot.yaml: closed_loop).
-->
<robot name="fivebar">
  <link name="base_link"/>
  <joint name="qa1" type="revolute">
    <parent link="base_link"/>
    <child link="proximal1"/>
    <origin xyz="-0.059 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="5.0" velocity="20.0"/>
  </joint>
  <link name="proximal1">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="6.75e-05" ixy="0" ixz="0" iyy="6.75e-05" iyz="0" izz="0.000135"/>
    </inertial>
  </link>
  <joint name="qp1" type="continuous">
    <parent link="proximal1"/>
    <child link="distal1"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="distal1">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.375e-05" ixy="0" ixz="0" iyy="3.375e-05" iyz="0" izz="6.75e-05"/>
    </inertial>
  </link>
  <joint name="tip1_frame" type="fixed">
    <parent link="distal1"/>
    <child link="tip1"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip1"/>
  <joint name="qa2" type="revolute">
    <parent link="base_link"/>
    <child link="proximal2"/>
    <origin xyz="0.059 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="5.0" velocity="20.0"/>
  </joint>
  <link name="proximal2">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="6.75e-05" ixy="0" ixz="0" iyy="6.75e-05" iyz="0" izz="0.000135"/>
    </inertial>
  </link>
  <joint name="qp2" type="continuous">
    <parent link="proximal2"/>
    <child link="distal2"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="distal2">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.375e-05" ixy="0" ixz="0" iyy="3.375e-05" iyz="0" izz="6.75e-05"/>
    </inertial>
  </link>
  <joint name="tip2_frame" type="fixed">
    <parent link="distal2"/>
    <child link="tip2"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip2"/>
</robot>
