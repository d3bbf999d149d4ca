<?xml version="1.0"?>
<!--
  A symmetric 3-RPR (a stated choice): base and platform equilateral triangles of
  circumradius 0.5 m and 0.2 m, base vertices B_i at 90, 210 and 330 degrees.  Each leg:
  a passive revolute at B_i (theta_i), an actuated prismatic joint (rho_i, the leg length
  from B_i to the platform vertex P_i) and a passive revolute at P_i.  Bodies: a barrel of
  0.5 kg (centre 0.2 m from B_i), a rod of 0.3 kg (centre 0.2 m before P_i), the platform
  1.0 kg at its centre; izz of uniform rods of 0.4 m and of a 0.2 m disc-like plate.
  The open tree: leg 1 carries the platform (revolute phi at P_1); legs 2 and 3 end at
  their tips, which coincide with the platform's vertices on the real mechanism
  (robot.yaml: closed_loop).  The platform frame: origin at P_1, x axis at the platform's
  yaw.  Similar triangles: the leg lines meet in one point (a drive singularity) whenever
  the platform is parallel to the base (yaw = 0).  Planar in base_link's x-y plane,
  gravity along -y (a vertical plane).
-->
<robot name="three_rpr">
  <link name="base_link"/>
  <joint name="theta1" type="continuous">
    <parent link="base_link"/>
    <child link="barrel1"/>
    <origin xyz="3.061617e-17 0.5 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="barrel1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00333333" ixy="0" ixz="0" iyy="0.00333333" iyz="0" izz="0.00666667"/>
    </inertial>
  </link>
  <joint name="rho1" type="prismatic">
    <parent link="barrel1"/>
    <child link="rod1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.05" upper="1.5" effort="300.0" velocity="5.0"/>
  </joint>
  <link name="rod1">
    <inertial>
      <origin xyz="-0.2 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="theta2" type="continuous">
    <parent link="base_link"/>
    <child link="barrel2"/>
    <origin xyz="-0.433012702 -0.25 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="barrel2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00333333" ixy="0" ixz="0" iyy="0.00333333" iyz="0" izz="0.00666667"/>
    </inertial>
  </link>
  <joint name="rho2" type="prismatic">
    <parent link="barrel2"/>
    <child link="rod2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.05" upper="1.5" effort="300.0" velocity="5.0"/>
  </joint>
  <link name="rod2">
    <inertial>
      <origin xyz="-0.2 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="theta3" type="continuous">
    <parent link="base_link"/>
    <child link="barrel3"/>
    <origin xyz="0.433012702 -0.25 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="barrel3">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00333333" ixy="0" ixz="0" iyy="0.00333333" iyz="0" izz="0.00666667"/>
    </inertial>
  </link>
  <joint name="rho3" type="prismatic">
    <parent link="barrel3"/>
    <child link="rod3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.05" upper="1.5" effort="300.0" velocity="5.0"/>
  </joint>
  <link name="rod3">
    <inertial>
      <origin xyz="-0.2 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.004"/>
    </inertial>
  </link>
  <joint name="phi" type="continuous">
    <parent link="rod1"/>
    <child link="platform"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="platform">
    <inertial>
      <origin xyz="-1.22465e-17 -0.2 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="platform_centre_frame" type="fixed">
    <parent link="platform"/>
    <child link="platform_centre"/>
    <origin xyz="-1.2246468e-17 -0.2 0" rpy="0 0 0"/>
  </joint>
  <link name="platform_centre"/>
  <joint name="platform_p2_frame" type="fixed">
    <parent link="platform"/>
    <child link="platform_p2"/>
    <origin xyz="-0.173205081 -0.3 0" rpy="0 0 0"/>
  </joint>
  <link name="platform_p2"/>
  <joint name="platform_p3_frame" type="fixed">
    <parent link="platform"/>
    <child link="platform_p3"/>
    <origin xyz="0.173205081 -0.3 0" rpy="0 0 0"/>
  </joint>
  <link name="platform_p3"/>
</robot>
