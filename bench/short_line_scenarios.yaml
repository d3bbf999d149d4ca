# A 0.3 s line through one crossing (at t = 0.12 s), 75 steps of 4 ms: the scenario of
# bench/study.py --quick and of test/test_study.py.
defaults:
  duration: 0.3
  dt: 0.004
  initial_q: null
  path:
    x0: 0.33
    y0: 0.745
    direction_deg: 200.0
    length: 0.5
    theta3_deg: 320.0
  trajectory: consistent
  crossings: auto
  controller:
    controller_type: PD
    omega0: 30.0
    eps_deg: 1.0
    switching: true
    saturate: false
    effort_limits:
    - 250.0
    - 300.0
    - 300.0
  mass_scale: 0.95
scenarios:
  short: {}
