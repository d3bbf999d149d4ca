<?xml version="1.0"?>
<!--
  The 2-RPR planar parallel manipulator of Özdemir (2008), Chapter 4, as the
  open tree of its model: two legs pivoting on base_link at A (the origin) and
  C = (a, 0), each a cylinder barrel (revolute joint, angle theta) carrying a
  piston rod (prismatic joint, extension zeta), and the platform pinned to leg
  1's tip B.  Parameters: config/manipulator.yaml (thesis Section 4.6: a = 1 m,
  b = 0.4 m, c = 0.2 m, alpha = 0, beta = 0); edit both together.  SI units.

  The loop closure is in robot.yaml beside this file.  URDF describes trees
  only; the real mechanism also pins the platform to leg 2's tip at D.  Here
  leg 2 ends in its own link (leg2_piston, whose origin is D from leg 2) and
  the platform carries D at x = b from B (platform_D): robot.yaml's
  closed_loop [leg2_piston, platform_D] ('3d': a cut revolute) makes the two
  coincide, Eqs. (4.1)-(4.2).

  Joint values.  URDF joint values are relative to the parent link, the
  plant's are absolute angles from base_link's x axis:
    URDF joint            value                          plant /joint_states
    theta1                theta1 [rad]                   theta1
    zeta1                 zeta1 [m]                      zeta1
    theta3_minus_theta1   theta3 - theta1 [rad]          (not published: form it from theta3, theta1)
    theta2                theta2 [rad]                   theta2
    zeta2                 zeta2 [m]                      zeta2
  The platform's joint is named after its value so that a plant /joint_states
  (which carries the absolute theta3) is never mistaken for it: a
  robot_state_publisher needs theta3_minus_theta1 = theta3 - theta1 beside the
  other four.

  Frames.  Each leg link's x axis points along its leg: the barrel's origin is
  the leg's base, the piston's origin the leg's tip (B, D).  The platform's x
  axis points from B to D; platform_P is the platform point P of the task
  equations (4.5)-(4.7), c from B at angle alpha.  The mechanism moves in
  base_link's x-y plane with gravity along -y (a vertical plane in the thesis).

  Inertia.  Masses and centroidal moments about z (I1..I5), and mass-centre
  offsets g1..g5, beta of Eqs. (4.34)-(4.38): G1 at g1 from A, G2 at g2 before
  B, G3 at g3 from C, G4 at g4 before D (along the legs), G5 at g5 from B at
  angle beta from BD.  The planar model knows only izz; ixx = iyy = izz / 2
  (each body a lamina in the plane of motion: ixx + iyy = izz).

  Visuals.  Barrels and rods are cylinders of the visual length 0.75 m
  (rpr_plant.geometry.CYLINDER_LENGTH), as the markers draw them; the prismatic
  limits [0.75, 1.5] m are the strokes over which a rod's end stays inside its
  barrel.  Effort limits: the thesis' actuator limits (Section 4.6: 250 N.m,
  300 N).  Velocity limits are not in the thesis: 10 rad/s and 10 m/s, well
  above its motions' peaks (3.8 rad/s, 2.3 m/s), are bounds that no tool here
  enforces.
-->
<robot name="rpr_2rpr">
  <material name="barrel">
    <color rgba="0.55 0.57 0.60 1.0"/>
  </material>
  <material name="rod">
    <color rgba="0.30 0.30 0.33 1.0"/>
  </material>
  <material name="platform">
    <color rgba="0.12 0.47 0.71 1.0"/>
  </material>

  <link name="base_link"/>

  <!-- Leg 1: A to B -->
  <joint name="theta1" type="continuous">
    <parent link="base_link"/>
    <child link="leg1_cylinder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="250.0" velocity="10.0"/>
  </joint>
  <link name="leg1_cylinder">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0.375 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.025" length="0.75"/>
      </geometry>
      <material name="barrel"/>
    </visual>
  </link>
  <joint name="zeta1" type="prismatic">
    <parent link="leg1_cylinder"/>
    <child link="leg1_piston"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.75" upper="1.5" effort="300.0" velocity="10.0"/>
  </joint>
  <link name="leg1_piston">
    <inertial>
      <origin xyz="-0.15 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.015" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="-0.375 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.0125" length="0.75"/>
      </geometry>
      <material name="rod"/>
    </visual>
  </link>

  <!-- The platform, pinned at B; D is at x = b on it -->
  <joint name="theta3_minus_theta1" type="continuous">
    <parent link="leg1_piston"/>
    <child link="platform"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="platform">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.4 0.03 0.01"/>
      </geometry>
      <material name="platform"/>
    </visual>
  </link>
  <joint name="platform_point" type="fixed">
    <parent link="platform"/>
    <child link="platform_P"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
  <link name="platform_P"/>
  <joint name="platform_pin" type="fixed">
    <parent link="platform"/>
    <child link="platform_D"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <link name="platform_D"/>

  <!-- Leg 2: C to D -->
  <joint name="theta2" type="continuous">
    <parent link="base_link"/>
    <child link="leg2_cylinder"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="leg2_cylinder">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0.375 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.025" length="0.75"/>
      </geometry>
      <material name="barrel"/>
    </visual>
  </link>
  <joint name="zeta2" type="prismatic">
    <parent link="leg2_cylinder"/>
    <child link="leg2_piston"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.75" upper="1.5" effort="300.0" velocity="10.0"/>
  </joint>
  <link name="leg2_piston">
    <inertial>
      <origin xyz="-0.15 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.015" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="-0.375 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.0125" length="0.75"/>
      </geometry>
      <material name="rod"/>
    </visual>
  </link>
</robot>
