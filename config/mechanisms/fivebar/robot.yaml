# A DexTAR-like five-bar (robot.urdf says which dimensions and masses); contract: docs/mechanisms.md.
closed_loop: [[tip1, tip2]]      # the two distal links' ends coincide (the cut revolute)
type: ['3d']
name_mot: [qa1, qa2]             # the two base motors [N.m]
effector: tip1
task: [x, y]                     # the end effector's position [m]
gravity: [0.0, 0.0, -9.81]       # horizontal: gravity along the normal does no work
# Elbows out, the end effector above the elbows (the assembly mode of tip (0, 0.13) m).
home: {qa1: 1.7996, qp1: -1.3098, qa2: 1.3420, qp2: 1.3098}
# Type II: the distal links aligned.
singularity_angle: [[distal1, tip1], [distal2, tip2]]
