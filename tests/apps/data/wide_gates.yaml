# A test fixture: the paper's navigation task as configs/tasks/paper.yaml laid it out before its
# gaps were narrowed to the paper's passing distances. The legs 0->1 and 1->2 each thread a 1.44 m
# gap (centre to centre) between two poles (the middle pole is shared), wide enough that the
# paper's controller settings at a quarter of the rollouts (K = 256) fly it reliably, so the
# lockstep tests exercise the shell rather than the controller's limits. Units: metres; z up.
name: wide_gates
laps: 4
switch_radius_m: 0.25        # the paper's goal-switching distance
max_time_s: 120
start_yaw_rad: 0.0
arena:
  x_m: [-2.5, 2.5]
  y_m: [-2.5, 2.5]
  z_max_m: 2.5
  floor_z_m: 0.0
  vehicle_radius_m: 0.05
waypoints_m:                 # the vehicle starts hovering at the first one
  - [-1.6, -1.2, 1.0]
  - [ 1.6, -1.2, 1.0]
  - [ 0.0,  1.6, 1.0]
obstacles:                   # vertical poles
  - {x_m: 0.36, y_m: -1.92, radius_m: 0.1}
  - {x_m: 0.36, y_m: -0.48, radius_m: 0.1}
  - {x_m: 1.61, y_m: 0.23, radius_m: 0.1}
cost:                        # DESIGN.md "The paper, in numbers"
  w_xy: 1.0
  w_z: 10.0
  w_attitude: 0.2
  w_velocity: 0.1
  w_obstacle: 100.0
  obstacle_sharpness: 10.0
  w_crash: 10.0
  control_cost_scale: 0.0    # the paper drops the control-cost term
