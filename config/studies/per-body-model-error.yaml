# Robustness of scenario 5 to a model error on one leg's piston and on the platform, with the
# noise given per group and the success bounds by name (the keys of docs/robustness.md's
# "The study file"). 3 eps x 2 noise_scale grid points x 10 samples = 60 runs of 1 s.
#   rpr-study config/studies/per-body-model-error.yaml --out studies/per-body-model-error
base: "5"                      # scenario of scenarios_file
scenarios_file: ../scenarios.yaml   # relative to this file: the shipped config/scenarios.yaml
grid:
  eps_deg: [0.5, 1.0, 2.0]
  noise_scale: [0, 1]          # times monte_carlo.noise.std
monte_carlo:
  samples: 10
  seed: 22
  noise:
    std: {positions: 1.0e-4, rates: 1.0e-2}   # every joint position [rad, m], every rate
  model_error:                 # relative std of each listed body's mass, inertia, centre offset
    leg2_piston: 0.1
    platform: 0.1
success:
  effort_limits: {theta1: 250.0, zeta1: 300.0, zeta2: 300.0}   # N.m, N, N
  error_after_crossing: {x: 3.0, y: 3.0, yaw: 0.5}            # mm, mm, deg
  cross_every_singularity: true
