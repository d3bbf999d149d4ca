# Robustness of scenario 5 (the thesis' line through the drive singularity, controller model
# masses 5 % low) to measurement noise, over the neighbourhood size eps and the gain omega0.
# 4 x 4 x 4 grid points x 20 Monte Carlo samples = 1280 runs of 1 s (1000 steps of 1 ms).
#   rpr-study config/studies/eps-omega0-noise.yaml --out studies/eps-omega0-noise
# What it teaches: docs/robustness.md.
base: "5"                      # scenario of config/scenarios.yaml
grid:
  eps_deg: [0.25, 0.5, 1.0, 2.0]
  omega0: [20, 30, 40, 50]
  noise_scale: [0, 0.3, 1, 3]  # times monte_carlo.noise.std
monte_carlo:
  samples: 20
  seed: 2008
  noise:
    distribution: gaussian
    # theta1 zeta1 theta2 zeta2 theta3 [rad, m], then their rates [rad/s, m/s]: an encoder of
    # about 2^16 counts per turn and 0.1 mm, velocities differentiated and filtered
    std: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-2, 1.0e-2, 1.0e-2, 1.0e-2, 1.0e-2]
  parameter_error:             # each body's mass, inertia and centre offset, each its own factor
    distribution: uniform
    width: 0.02                # factors in [0.98, 1.02], on top of the scenario's mass_scale 0.95
success:
  effort_limits: controller    # the scenario's effort_limits: 250 N.m, 300 N, 300 N
  error_after_crossing: [3.0, 3.0, 0.5]   # mm, mm, deg after the crossing's neighbourhood
  cross_every_singularity: true
