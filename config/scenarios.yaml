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
