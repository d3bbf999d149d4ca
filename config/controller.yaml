# controller parameters for launch/rpr.launch.py: scenario 5 of the thesis' Table 1
# (PD, w0 = 30 rad/s, eps = 0.5 deg, 5 % modelling error). rpr-run writes its own
# files from config/scenarios.yaml; test/test_launch.py keeps this file in step with it.
controller:
  ros__parameters:
    controller_type: PD
    omega0: 30.0
    c1: 0.0
    c2: 0.0
    c3: 0.0
    singularity_eps: 0.008726646259971648
    blend_width: 0.0
    switching: true
    saturate: false
    effort_limits:
    - 250.0
    - 300.0
    - 300.0
    trajectory: consistent
    path.type: line
    path.x0: 0.8
    path.y0: 0.916
    path.direction: 3.490658503988659
    path.length: 1.5
    path.theta3: 5.585053606381854
    duration: 1.0
    crossings.auto: false
    crossings.t:
    - 0.62
    crossings.v:
    - 1.7
    dt: 0.001
    model.mass_scale: 0.95
    model.factors:
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    manipulator.a: 1.0
    manipulator.b: 0.4
    manipulator.c: 0.2
    manipulator.alpha: 0.0
    manipulator.m1: 2.0
    manipulator.m2: 1.5
    manipulator.m3: 2.0
    manipulator.m4: 1.5
    manipulator.m5: 1.0
    manipulator.I1: 0.05
    manipulator.I2: 0.03
    manipulator.I3: 0.05
    manipulator.I4: 0.03
    manipulator.I5: 0.02
    manipulator.g1: 0.15
    manipulator.g2: 0.15
    manipulator.g3: 0.15
    manipulator.g4: 0.15
    manipulator.g5: 0.15
    manipulator.beta: 0.0
    manipulator.gravity: 9.81
