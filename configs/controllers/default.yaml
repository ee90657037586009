# pi2rh's default controller ("default"): the paper's PI2-RH settings (Williams et al. 2014,
# Table 2: 1000 rollouts, 2 iterations per step, 50 steps of 0.02 s, per-step weighting as its
# Eq. 2) plus two additions the layout measurements justify (README, "Layouts the controller was
# never tuned on"); the task's cost is the paper's, unchanged.
# Use with: pi2rh experiment --controller configs/controllers/default.yaml
rollouts: 1000
horizon: 50
dt_s: 0.02
iterations: 2
lambda: 1.0
noise_std: [1.0, 1.0, 0.5, 0.05]   # roll, pitch, yaw rate (rad/s), thrust (N)
noise_hold_steps: 5
weighting: per_step
threads: 2
seed: 1
# Addition 1: a terminal cost-to-go of 30 per metre of geodesic distance (around the poles) from
# the horizon's end to the active waypoint. Alone it completes 30 of 50 random layouts (the
# paper's settings: 21) and flies the layouts both complete 5 % faster.
terminal_weight: 30
terminal_grid_m: 0.05
terminal_clearance_m: 0.05
# Addition 2: after 2 s without 0.1 m of progress towards the waypoint, the terminal cost x 30
# (900 per metre) until progress resumes. With it 50 of 50 complete, no crash, as with x 10; on
# the paper task x 30 completes 5 of 5 (31.3 s), x 10 4 of 5 (one trapped). 300 per metre all
# the time also completes the 50 but flies 11 % slower than the paper's settings where both do.
stall_time_s: 2.0
stall_progress_m: 0.1
stall_noise_scale: 1.0
stall_terminal_scale: 30.0
