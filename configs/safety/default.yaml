# The safety supervisor's settings (safety/commander.h CommanderConfig), every key at its default.
# `pi2rh experiment --safety FILE`; only the keys given change. Sources and ranges: the headers.
plan_deadline_ms: 10              # a plan produced later than this after its state is late
handback_plans: 3                 # consecutive on-time accepted plans before the optimizer flies
# start_hold_s: 0.0               # hover at the start this long first (the thrust gain is learned
#                                 # there); 0 in lockstep, pi2rh fly 0.5 unless a file sets it
mocap_stale_hold_s: 0.5           # blind hold before landing
hold_timeout_s: 5.0               # hover-hold without recovery, then land (PX4 COM_FAIL_ACT_T)
armed_timeout_s: 30.0             # firmware PREFLIGHT_TIMEOUT_MS
link_timeout_ms: 100              # no ack this long: link lost (reported)
takeoff_height_m: 1.0
touchdown_tolerance_m: 0.03
touchdown_confirm_s: 0.2
blind_touchdown_wait_s: 1.0
trap_time_s: 15.0                 # no progress this long: trapped (ends a lockstep trial; 0: off)
trap_progress_m: 0.1              # progress towards the waypoint that resets the trap timer
fallback_backend: true            # on an optimizer error, switch to the CPU backend
thrust_gain_time_constant_s: 2.0
motor_tau_up_s: 0.0125            # CrazyS rotor time constants (crazyflie-protocol.md §11)
motor_tau_down_s: 0.025
onboard_attitude_gain_per_s: 6.0  # the firmware's attitude kp (crazyflie-protocol.md §5.4)
blind_max_tilt_rad: 0.5
fence:
  margin_m: 0.5                   # walls and ceiling moved in by this
  floor_margin_m: 0.2
  far_outside_m: 0.3              # beyond the fence by more: land instead of hold
  hold_inset_m: 0.15
  stop_check: false               # also refuse plans a hold could not stop inside the fence from
  stop_check_after_s: 0.05
  check_horizon_s: 0.7            # a plan's predicted path is checked this far ahead
  plan_margin_m: 0.05             # and must keep this far inside the walls (the optimizer plans so)
hover:
  pos_kp_per_s2: 12.0
  vel_kd_per_s: 6.0
  max_accel_xy_m_s2: 8.0
  max_accel_up_m_s2: 5.0
  max_accel_down_m_s2: 5.0
  max_tilt_rad: 0.7
  attitude_gain_per_s: 10.0
  yaw_gain_per_s: 3.0
  drag_linear_per_s: 0.30
  drag_quadratic_per_m: 0.069
reference:
  brake_accel_m_s2: 4.0
  max_accel_m_s2: 8.0
  lag_s: 0.08
  max_jerk_m_s3: 50.0
  approach_omega_per_s: 3.0
  approach_speed_m_s: 1.0
  land_speed_m_s: 0.5
  land_final_speed_m_s: 0.2
  land_slow_height_m: 0.2
  climb_speed_m_s: 0.5
