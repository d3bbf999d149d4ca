# The 2-RPR of Özdemir (2008), Chapter 4: the open tree of robot.urdf closed at D.
# The contract of this file: docs/mechanisms.md.
closed_loop: [[leg2_piston, platform_D]]   # leg 2's tip D and the platform's pin D coincide
type: ['3d']                               # a cut revolute: the points coincide
name_mot: [theta1, zeta1, zeta2]           # efforts [T1, F1, F2] [N.m, N, N]
effector: platform_P
task: [x, y, yaw]                          # x_P, y_P [m] and theta3 [rad] (Eqs. 4.5-4.7)
gravity: [0.0, -9.81, 0.0]                 # a vertical plane, gravity along -y (Section 4.6)
# The thesis' initial joint values (Section 4.6), theta3 - theta1 for the platform joint.
home: {theta1: 1.0439, zeta1: 1.1960, theta3_minus_theta1: 4.5062, theta2: 1.7023, zeta2: 0.7729}
# The drive singularity: leg 2 (C->D) along the platform (B->D), Eq. (4.104).
singularity_angle: [[leg2_cylinder, leg2_piston], [leg1_piston, platform_D]]
# Section 4.2 replaces the row of theta2 (Eq. 4.102's third) by the modified equation.
singular_row: theta2
