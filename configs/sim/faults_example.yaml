# Injected faults for `pi2rh experiment --sim FILE` (every kind once; times in simulated seconds).
# The same can be given as flags (--stall, --mocap-dropout, ...; flags win over the file).
faults:
  stall: {start_s: 1.0, duration_ms: 100, period_s: 2.0}   # the optimizer, every 2 s for 100 ms
  optimizer_error: {start_s: 30.0, duration_s: 1.0}        # plan() fails: hover, then the fallback
  link_loss: {start_s: 50.0, duration_s: 0.3}              # setpoints do not reach the vehicle
  # (the vehicle keeps the last rate setpoint for up to 500 ms: mid-manoeuvre that can tumble it)
  mocap_dropout: {start_s: 20.0, duration_s: 0.3}          # no frames
  mocap_freeze: {start_s: 24.0, duration_s: 0.2}           # a stuck tracker repeats its frame
  mocap_delay: {start_s: 26.0, duration_s: 0.5, delay_ms: 30}
  mocap_noise: {start_s: 28.0, duration_s: 0.2, std_m: 0.01}
  gust: {start_s: 8.0, duration_s: 0.3, force_n: [0.0, 0.1, 0.0]}
  land_request_s: [55.0]                                   # a SIGINT at 55 s ([t1, t2]: stop at t2)
firmware:                                                  # the simulated vehicle's watchdogs
  level_out_timeout_ms: 500
  shutdown_timeout_ms: 2000
