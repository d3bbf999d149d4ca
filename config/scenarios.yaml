# Scenarios of Özdemir (2008), Table 1, plus the two inconsistent-trajectory runs
# of Section 4.6 (Figures 8-14).  Every scenario starts from `defaults` and
# overrides what it lists.  Units: SI; angles named *_deg are in degrees.
defaults:
  duration: 1.0            # s, length of the run
  dt: 0.001                # s, control period and RK4 step
  initial_q: [1.0439, 1.1960, 1.7023, 0.7729, 5.5501]   # rad, m, rad, m, rad; projected onto the loop closure
  path:
    x0: 0.800              # m
    y0: 0.916              # m
    direction_deg: 200.0
    length: 1.5            # m
    theta3_deg: 320.0
  trajectory: consistent   # consistent | thesis_sextic | cubic
  t_d: 0.62                # s, time of the singular point (consistent)
  v_d: 1.7                 # m/s, speed there (consistent)
  controller:
    controller_type: PD
    omega0: 30.0           # rad/s
    eps_deg: 0.5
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
