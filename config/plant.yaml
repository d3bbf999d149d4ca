# plant parameters for launch/rpr.launch.py: scenario 5 of the thesis' Table 1
# (PD, w0 = 30 rad/s, eps = 0.5 deg, 5 % modelling error). rpr-run writes its own
# files from config/scenarios.yaml; test/test_launch.py keeps this file in step with it.
plant:
  ros__parameters:
    mode: lockstep
    dt: 0.001
    duration: 1.0
    initial_q:
    - 1.0439
    - 1.196
    - 1.7023
    - 0.7729
    - 5.5501
    required_subscribers: 2
    markers_eps: 0.008726646259971648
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
