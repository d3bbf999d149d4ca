# A symmetric 3-RPR with prismatic actuators (robot.urdf says which); contract: docs/mechanisms.md.
closed_loop: [[rod2, platform_p2], [rod3, platform_p3]]   # legs 2 and 3 pinned to the platform
type: ['3d', '3d']
name_mot: [rho1, rho2, rho3]     # the three leg forces [N]
effector: platform_centre
task: [x, y, yaw]                # the platform centre [m] and its yaw [rad]
gravity: [0.0, -9.81, 0.0]
# The platform centred on the base, turned 30 degrees from the base triangle.
home: {theta1: -1.8678, rho1: 0.3418, phi: 2.3913, theta2: 0.2266, rho2: 0.3418, theta3: 2.3210, rho3: 0.3418}
# No singularity_angle: the distance is the unitless measure of A (rpr_mechanism.mechanism).
