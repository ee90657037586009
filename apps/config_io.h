// YAML config files -> the plain config structs of the cores. Set-up code: throws ConfigError with
// the file, the key and what is wrong; nothing here runs in a loop.
#pragma once

#include <stdexcept>
#include <string>

#include "apps/lockstep_faults.h"
#include "control/optimizer.h"
#include "control/task.h"
#include "estimation/mocap_estimator.h"
#include "safety/commander.h"
#include "sim/mocap_sim.h"
#include "sim/sim_firmware.h"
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

// Optional simulator file with sections `truth`, `mocap`, `estimator`, `firmware` and `faults`;
// only the keys given change. A section whose target is null is an error (the command has no use
// for it). `faults` holds the injected faults (see configs/sim/faults_example.yaml):
//   stall: {start_s, duration_ms, period_s}   optimizer_error / link_loss: {start_s, duration_s}
//   land_request_s: [t1] or [t1, t2]
//   mocap_dropout / mocap_freeze: {start_s, duration_s}   mocap_delay: {start_s, duration_s,
//   delay_ms}   mocap_noise: {start_s, duration_s, std_m}   gust: {start_s, duration_s, force_n}
struct SimConfigRefs {
  TruthSimConfig* truth = nullptr;
  MocapSimConfig* mocap = nullptr;
  MocapEstimatorConfig* estimator = nullptr;
  SimFirmwareConfig* firmware = nullptr;
  LockstepFaults* faults = nullptr;
};
void load_sim_config(const std::string& path, const SimConfigRefs& refs);
void load_sim_config(const std::string& path, TruthSimConfig* truth, MocapSimConfig* mocap,
                     MocapEstimatorConfig* estimator);

// Optional safety file: CommanderConfig keys (plan_deadline_ms, handback_plans,
// mocap_stale_hold_s, ...) and its sections fence, hover, reference (configs/safety/default.yaml
// lists every key with its default).
void load_safety_config(const std::string& path, CommanderConfig* cfg);

// The task as JSON (for the run folder and the plotting scripts).
std::string task_to_json(const Task& task, const std::string& name);

}  // namespace pi2rh
