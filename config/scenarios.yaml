# Scenarios of Özdemir (2008), Table 1, plus the two inconsistent-trajectory runs
# of Section 4.6 (Figures 8-14), then paths of our own.  Every scenario starts
# from `defaults` and overrides what it lists (a path of another `type` replaces
# the defaults' path whole).  Units: SI; angles named *_deg are in degrees.
# Paths: {type: line, x0, y0, direction_deg, length, theta3_deg} (no type: line),
# {type: arc, center: [x, y], radius, start_deg, sweep_deg (> 0 counter-clockwise),
# theta3_deg, theta3_end_deg (optional)}, {type: waypoints, points: [[x, y, theta3_deg], ...]}.
# The consistent law takes `crossings: [{t, v}, ...]` (one per crossing of the path,
# in path order) or `crossings: auto`; t_d / v_d time a path's only crossing.
# `rpr-plan --scenario ID` checks a scenario before it runs.
defaults:
  duration: 1.0            # s, length of the run
  dt: 0.001                # s, control period and RK4 step
  initial_q: [1.0439, 1.1960, 1.7023, 0.7729, 5.5501]   # rad, m, rad, m, rad; projected onto the loop closure
                           # (null: start on the path's first pose)
  path:
    x0: 0.800              # m
    y0: 0.916              # m
    direction_deg: 200.0
    length: 1.5            # m
    theta3_deg: 320.0
  trajectory: consistent   # consistent | thesis_sextic | cubic
  t_d: 0.62                # s, time of the path's crossing (consistent)
  v_d: 1.7                 # m/s, path speed there (consistent)
  controller:
    controller_type: PD
    omega0: 30.0           # rad/s
    eps_deg: 0.5
    blend_width_deg: 0.0   # band above eps_deg where the two laws are blended (0: the thesis' switch)
    switching: true
    saturate: false
    effort_limits: [250.0, 300.0, 300.0]   # N.m, N, N
  mass_scale: 1.0          # controller model masses and inertias / true ones

scenarios:
  "1":  {controller: {omega0: 30.0, eps_deg: 0.5}}
  "2":  {controller: {omega0: 50.0, eps_deg: 0.5}}
  "3":  {controller: {omega0: 30.0, eps_deg: 1.0}}
  "4":  {controller: {omega0: 50.0, eps_deg: 1.0}}
  "5":  {mass_scale: 0.95, controller: {omega0: 30.0, eps_deg: 0.5}}
  "6":  {mass_scale: 0.95, controller: {omega0: 50.0, eps_deg: 0.5}}
  "7":  {mass_scale: 0.95, controller: {omega0: 30.0, eps_deg: 1.0}}
  "8":  {mass_scale: 0.95, controller: {omega0: 50.0, eps_deg: 1.0}}
  "9":  {mass_scale: 0.95, controller: {controller_type: PID, omega0: 30.0, eps_deg: 0.5}}
  "10": {mass_scale: 0.95, controller: {controller_type: PID, omega0: 50.0, eps_deg: 0.5}}
  "11": {mass_scale: 0.95, controller: {controller_type: PID, omega0: 30.0, eps_deg: 1.0}}
  "12": {mass_scale: 0.95, controller: {controller_type: PID, omega0: 50.0, eps_deg: 1.0}}
  inconsistent:
    trajectory: cubic
    controller: {switching: false}
  inconsistent-saturated:
    trajectory: cubic
    controller: {switching: false, saturate: true, effort_limits: [250.0, 300.0, 300.0]}
  # P round an arc that cuts the singular locus twice (the platform at 300 deg): the
  # planner chooses both crossings' times and speeds from the minimum-jerk motion.
  arc-two-crossings:
    initial_q: null
    path: {type: arc, center: [0.60, 0.69], radius: 0.30, start_deg: 50.0, sweep_deg: 300.0,
           theta3_deg: 300.0}
    crossings: auto
  # A curve through four poses with the platform turning from 320 to 280 deg: it
  # crosses once, at the time and speed given here.
  waypoints-rotating:
    initial_q: null
    path: {type: waypoints, points: [[0.80, 0.92, 320.0], [0.35, 0.92, 307.0],
                                     [-0.04, 0.69, 293.0], [-0.26, 0.30, 280.0]]}
    crossings: [{t: 0.42, v: 2.4}]
  # Half a circle clockwise, the platform turning from 320 to 330 deg, that never
  # meets the singularity: the regular law runs throughout.
  arc-no-crossing:
    initial_q: null
    path: {type: arc, center: [0.80, 0.616], radius: 0.30, start_deg: 90.0, sweep_deg: -180.0,
           theta3_deg: 320.0, theta3_end_deg: 330.0}
  # Table 1's scenarios 5 and 8 with the two laws blended over 1 deg above eps
  # (docs/blending.md): the jumps of Tables 7-8 spread over the band (5: no step larger
  # than twice an ordinary one; 8, eps = 1 deg: the largest cut to a quarter).
  "5-blend": {mass_scale: 0.95, controller: {omega0: 30.0, eps_deg: 0.5, blend_width_deg: 1.0}}
  "8-blend": {mass_scale: 0.95, controller: {omega0: 50.0, eps_deg: 1.0, blend_width_deg: 1.0}}

  # The shipped five-bar and 3-RPR (config/mechanisms/; issue 21, item 4): run through
  # the engine (`mechanism:`, docs/mechanisms.md "Scenarios for a mechanism"), their paths
  # in task coordinates; each crosses its drive singularity on a line and on an arc
  # (`crossings: auto`) and keeps away from it on a third path.  How they were chosen and
  # what they measure: docs/mechanism-scenarios.md.  The five-bar's distance is the distal
  # links' angle (eps_deg); the 3-RPR has no singularity_angle, so its eps is the unitless
  # measure of A.  rpr-sim runs them; rpr-run, rpr-study and sweeps refuse them until
  # issue 22 (the ROS nodes run the hand-derived 2-RPR).  The figures below: zoh, no model
  # error (docs/mechanism_scenarios.py): the planned crossing, the peak |effort| per
  # actuator (name_mot order), the largest position error after the neighbourhood, and
  # what the cubic time law with switching off needs on the same path.
  # Five-bar, a line up through the distal links' alignment (at (0.0123, 0.0835) m).
  # Crossing: s = 0.015756 m, t = 0.129797 s, v = 0.288285 m/s, a = -0.122263 m/s^2.
  # Peak |effort| [qa1, qa2] = [0.1451, 0.1081] N.m; error after the neighbourhood 0.032 mm.
  # Cubic, no switching: [24.51, 22.84] N.m (170-210 times), error 0.12 mm; saturated at
  # effort_limits: error 0.17 mm.
  fivebar-line:
    mechanism: fivebar
    duration: 0.4
    dt: 0.001
    mass_scale: 1.0
    path: {type: line, x0: 0.015, y0: 0.068, direction_deg: 100.0, length: 0.08}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps_deg: 1.0, switching: true,
                 saturate: false, effort_limits: [0.3, 0.22]}
  # Five-bar, a counter-clockwise arc from below the singular curve to above it, once.
  # Crossing: s = 0.051015 m, t = 0.265170 s, v = 0.341086 m/s, a = -2.655754 m/s^2.
  # Peak |effort| [qa1, qa2] = [0.1347, 0.0924] N.m; error after the neighbourhood 0.043 mm.
  # Cubic, no switching: [721.7, 606.9] N.m (5400-6600 times), error 3.3 mm; saturated at
  # effort_limits: error 0.48 mm.
  fivebar-arc:
    mechanism: fivebar
    duration: 0.5
    dt: 0.001
    mass_scale: 1.0
    path: {type: arc, center: [0.0, 0.1], radius: 0.035, start_deg: -120.0, sweep_deg: 150.0}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps_deg: 1.0, switching: true,
                 saturate: false, effort_limits: [0.27, 0.19]}
  # Five-bar, a horizontal line above the singular curve (distance >= 43.6 deg): the
  # regular law throughout (the plan is the cubic).
  # Peak |effort| [qa1, qa2] = [0.0339, 0.0339] N.m; largest error 0.0062 mm.
  fivebar-no-crossing:
    mechanism: fivebar
    duration: 0.4
    dt: 0.001
    mass_scale: 1.0
    path: {type: line, x0: -0.03, y0: 0.12, direction_deg: 0.0, length: 0.06}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps_deg: 1.0, switching: true,
                 saturate: false, effort_limits: [0.07, 0.07]}
  # 3-RPR, a line on which the platform turns from -9 to 30 deg: it crosses where the
  # platform is parallel to the base (yaw 0).
  # Crossing: s = 0.034615 m, t = 0.208293 s, v = 0.385238 m/s, a = -1.415135 m/s^2.
  # Peak |effort| [rho1, rho2, rho3] = [33.36, 20.32, 22.57] N; error after the
  # neighbourhood 0.064 mm (yaw 0.056 deg).
  # Cubic, no switching: [9167, 9297, 7611] N (275-460 times), error 0.042 mm; saturated
  # at effort_limits: error 4.5 mm.
  3rpr-line:
    mechanism: 3rpr
    duration: 0.6
    dt: 0.001
    mass_scale: 1.0
    path: {type: line, x0: -0.06, y0: 0.03, direction_deg: -30.0, length: 0.15,
           yaw_deg: -9.0, yaw_end_deg: 30.0}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps: 0.02, switching: true,
                 saturate: false, effort_limits: [67.0, 41.0, 45.0]}
  # 3-RPR, a counter-clockwise arc, the platform turning from -9 to 30 deg: one crossing.
  # Crossing: s = 0.036249 m, t = 0.208293 s, v = 0.403420 m/s, a = 0.221939 m/s^2.
  # Peak |effort| [rho1, rho2, rho3] = [27.14, 10.81, 11.69] N; error after the
  # neighbourhood 0.044 mm (yaw 0.023 deg).
  # Cubic, no switching: [5745, 7322, 7451] N (210-680 times), error 0.030 mm; saturated
  # at effort_limits: error 1.5 mm.
  3rpr-arc:
    mechanism: 3rpr
    duration: 0.6
    dt: 0.001
    mass_scale: 1.0
    path: {type: arc, center: [0.0, 0.02], radius: 0.06, start_deg: -120.0, sweep_deg: 150.0,
           yaw_deg: -9.0, yaw_end_deg: 30.0}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps: 0.02, switching: true,
                 saturate: false, effort_limits: [54.0, 22.0, 23.0]}
  # 3-RPR, a line with the platform turning from 20 to 35 deg, away from yaw 0 (distance
  # >= 0.22): the regular law throughout (the plan is the cubic).
  # Peak |effort| [rho1, rho2, rho3] = [12.86, 8.21, 12.25] N; largest error 0.0057 mm.
  3rpr-no-crossing:
    mechanism: 3rpr
    duration: 0.6
    dt: 0.001
    mass_scale: 1.0
    path: {type: line, x0: -0.05, y0: 0.0, direction_deg: 30.0, length: 0.1,
           yaw_deg: 20.0, yaw_end_deg: 35.0}
    trajectory: consistent
    crossings: auto
    controller: {controller_type: PD, omega0: 30.0, eps: 0.02, switching: true,
                 saturate: false, effort_limits: [26.0, 16.0, 25.0]}
