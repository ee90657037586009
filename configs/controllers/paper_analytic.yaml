# PI2-RH settings of the paper's analytic-model runs (Williams et al. 2014, Table 2: 1000 rollouts,
# 2 iterations per step, 50 steps of 0.02 s), weighted as the paper's Eq. 2 (per-step cost-to-go),
# terminal cost 0. Use with: pi2rh experiment --controller FILE
rollouts: 1000
horizon: 50
dt_s: 0.02
iterations: 2
lambda: 1.0
noise_std: [1.0, 1.0, 0.5, 0.05]   # roll, pitch, yaw rate (rad/s), thrust (N)
noise_hold_steps: 5
weighting: per_step                # the paper's Eq. 2; total is MPPI's one weight per rollout
threads: 2
seed: 1
