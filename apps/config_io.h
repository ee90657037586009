// YAML config files -> the plain config structs of the cores. Set-up code: throws ConfigError with
// the file, the key and what is wrong; nothing here runs in a loop.
#pragma once

#include <stdexcept>
#include <string>

#include "control/optimizer.h"
#include "control/task.h"
#include "estimation/mocap_estimator.h"
#include "sim/mocap_sim.h"
#include "sim/truth_sim.h"

namespace pi2rh {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// configs/tasks/*.yaml: arena, waypoints, obstacles, cost weights (see configs/tasks/paper.yaml).
Task load_task(const std::string& path);

// Optional controller file: keys of OptimizerConfig (rollouts, horizon, dt_s, iterations, lambda,
// noise_std [4], noise_hold_steps, threads, seed, backend, subrollouts, variance
// (auto | mean | mixture | confidence), cuda_kernel (auto | plain | fast), weighting
// (per_step | total), terminal_weight, terminal_grid_m, terminal_clearance_m, stall_time_s,
// stall_progress_m, stall_noise_scale, stall_terminal_scale). Unknown keys are errors (catches
// typos).
void load_optimizer_config(const std::string& path, OptimizerConfig* cfg);

// Optional simulator file with sections `truth`, `mocap`, `estimator`; only the keys given change.
void load_sim_config(const std::string& path, TruthSimConfig* truth, MocapSimConfig* mocap,
                     MocapEstimatorConfig* estimator);

// The task as JSON (for the run folder and the plotting scripts).
std::string task_to_json(const Task& task, const std::string& name);

}  // namespace pi2rh
