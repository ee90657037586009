# The paper's navigation task (Williams, Rombokas & Daniel 2014, §5): 3 waypoints, 3 pole
# obstacles, 4 laps. Layout chosen here: every lap crosses between obstacles twice (8 crossings
# in 4 laps, as the paper counts), both crossings next to waypoint 2 (the second listed):
# - leg 1 -> 2 passes between poles 0.75 m apart (centre to centre), the inner one on the
#   bisector of the corner at waypoint 2, 0.45 m from both legs and 0.90 m from the waypoint,
#   the outer one 0.30 m beyond the leg; flown through the middle, these are the closest passes,
#   about 0.37 m (the paper's vehicle: 0.19-0.33 m);
# - leg 2 -> 3 passes between that inner pole and a third 1.45 m from it, 0.3 m from the wall,
#   so that going around the outside of it is no way out.
# Units: metres; world frame z up.
name: paper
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
  - {x_m: 0.825, y_m: -1.500, radius_m: 0.1}
  - {x_m: 0.825, y_m: -0.750, radius_m: 0.1}
  - {x_m: 2.200, y_m: -0.300, radius_m: 0.1}
cost:                        # DESIGN.md "The paper, in numbers"
  w_xy: 1.0
  w_z: 10.0
  w_attitude: 0.2
  w_velocity: 0.1
  w_obstacle: 100.0
  obstacle_sharpness: 10.0
  w_crash: 10.0
  control_cost_scale: 0.0    # the paper drops the control-cost term
