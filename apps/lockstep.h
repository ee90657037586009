// The lockstep shell: one simulated clock steps the truth simulator, the simulated mocap, the
// estimator, the optimizer and the commander in order. Deterministic for a seed; runs as fast as
// the machine allows. The controller sees the vehicle only through the simulated mocap.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>

#include "apps/trial_log.h"
#include "control/optimizer.h"
#include "control/task.h"
#include "estimation/mocap_estimator.h"
#include "models/quad_params.h"
#include "sim/mocap_sim.h"
#include "sim/propagation_error.h"
#include "sim/truth_sim.h"

namespace pi2rh {

struct LockstepConfig {
  Task task;
  QuadParams model_params;  // what the controller believes about the vehicle
  TruthSimConfig truth;     // what the vehicle really is
  MocapSimConfig mocap;
  MocapEstimatorConfig estimator;
  double control_period_ms = 20.0;  // one plan per period (the paper: 50 Hz)
  double compute_latency_ms = 5.0;  // a plan takes effect this long after the state it used
  double sim_step_ms = 2.0;         // runner step (the truth simulator substeps within it)
  double pass_radius_m = 1.0;       // a "pass" by an obstacle: a stretch closer than this
  // Trapped: the true position came no closer than trap_progress_m to its best distance to the
  // active waypoint for trap_time_s (control/progress_watch.h); the trial ends there. 0: off.
  double trap_time_s = 0.0;
  double trap_progress_m = 0.1;
  std::string validate() const;
};

struct TrialResult {
  int trial = 0;
  bool completed = false;  // all laps flown without contact
  bool timed_out = false;
  bool trapped = false;  // ended for no progress (LockstepConfig::trap_time_s)
  Contact contact = Contact::kNone;
  double time_s = 0.0;      // to completion, or to the end of the trial
  double total_cost = 0.0;  // the task's running cost of the true state, summed at 50 Hz
  double cost_per_s = 0.0;
  double closest_passes_mean_m = 0.0;  // mean of the 8 closest passes (centre to pole axis)
  int passes = 0;
  int laps_done = 0;
  long plans = 0;
  long hover_fallback_steps = 0;  // commander steps that used hover (no valid estimate or plan)
  double plan_ms_median = 0.0;    // wall time of plan() on this machine
  double plan_ms_p99 = 0.0;
};

// Called now and then with (trial, sim time s, laps done).
using ProgressFn = std::function<void(int trial, double t_s, int laps_done)>;

// Runs one trial. csv (may be null) receives the per-control-step log (header included) in the
// format tools/plot_trial.py and `pi2rh train` read; flight (may be null) the same rows' true
// states and commands, for model-error analysis. A row at control step t holds the state at t and,
// as its command, the mean of the commands applied over [t, t + control period) (the plan that
// takes over compute_latency_ms after t included), so the row's command is the one the state
// evolves under until the next row. Throws std::runtime_error for a bad config.
TrialResult run_trial(const LockstepConfig& cfg, Optimizer& optimizer, int trial,
                      std::uint64_t seed, std::ostream* csv, const ProgressFn& progress,
                      FlightLog* flight = nullptr);

}  // namespace pi2rh
