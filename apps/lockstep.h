// The lockstep shell: one simulated clock steps the truth simulator, the simulated mocap, the
// estimator, the optimizer and the commander (safety/commander.h: supervisor, hover controller,
// geofence, limits) in order, and hands each setpoint to the simulated firmware
// (sim/sim_firmware.h) unless a link loss swallows it. Deterministic for a seed; runs as fast as
// the machine allows. The controller sees the vehicle only through the simulated mocap.
//
// The vehicle starts hovering at waypoint 0; the commander starts in kHoverHold there and hands
// over to the optimizer after its hand-back count of on-time plans. A plan computed from the state
// at t takes effect at t + compute_latency_ms (plus an injected stall) and is on time while
// produced - measured <= safety.plan_deadline_ms and now - measured <= control period + deadline
// (rt::plan_timeliness). A trial ends when the task is done, at a contact (a floor contact during
// a landing at most touchdown_max_speed_m_s fast is a touchdown, not a crash), when the commander
// has landed or stopped the motors (once the vehicle is at rest), at the commander's trapped report
// (safety.trap_time_s without safety.trap_progress_m of progress; 0: never), or at the task's time
// limit.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "apps/lockstep_faults.h"
#include "apps/trial_log.h"
#include "control/optimizer.h"
#include "control/task.h"
#include "estimation/mocap_estimator.h"
#include "models/quad_params.h"
#include "safety/commander.h"
#include "sim/mocap_sim.h"
#include "sim/propagation_error.h"
#include "sim/sim_firmware.h"
#include "sim/truth_sim.h"

namespace pi2rh {

struct LockstepConfig {
  Task task;
  QuadParams model_params;  // what the controller believes about the vehicle
  TruthSimConfig truth;     // what the vehicle really is
  MocapSimConfig mocap;
  MocapEstimatorConfig estimator;
  CommanderConfig safety;
  SimFirmwareConfig firmware;
  LockstepFaults faults;
  double control_period_ms = 20.0;       // one plan per period (the paper: 50 Hz)
  double compute_latency_ms = 5.0;       // a plan takes effect this long after the state it used
  double sim_step_ms = 2.0;              // runner step (the truth simulator substeps within it)
  double pass_radius_m = 1.0;            // a "pass" by an obstacle: a stretch closer than this
  double touchdown_max_speed_m_s = 1.0;  // a slower floor contact while landing is a touchdown
  std::string validate() const;
};

// One hover-hold: from its entry to the next switch (or the end of the trial).
struct HoldRecord {
  double t_start_s = 0.0;
  double t_end_s = -1.0;  // -1: still holding at the end
  Cause cause = Cause::kNone;
  Mode next = Mode::kHoverHold;   // where it went
  double max_deviation_m = 0.0;   // largest |true position - the hover reference's position|
  double max_from_start_m = 0.0;  // largest distance from where the hold began
  double speed_at_start_m_s = 0.0;
};

struct TrialResult;
// The largest max_deviation_m over r.holds (0 without holds).
double max_hold_deviation(const TrialResult& r);

struct TrialResult {
  int trial = 0;
  bool completed = false;  // all laps flown without contact
  bool timed_out = false;
  // Ended at the commander's trapped report: no progress towards the active waypoint for
  // safety.trap_time_s (CommanderConfig; kTrapped in events).
  bool trapped = false;
  Contact contact = Contact::kNone;
  double time_s = 0.0;      // to completion, or to the end of the trial
  double total_cost = 0.0;  // the task's running cost of the true state, summed at 50 Hz
  double cost_per_s = 0.0;
  double closest_passes_mean_m = 0.0;  // mean of the 8 closest passes (centre to pole axis)
  int passes = 0;
  int laps_done = 0;
  long plans = 0;
  long hover_fallback_steps = 0;  // commander steps not flying the optimizer's plan
  double plan_ms_median = 0.0;    // wall time of plan() on this machine
  double plan_ms_p99 = 0.0;
  // The supervisor.
  Mode final_mode = Mode::kIdle;
  bool landed = false;               // the commander landed (touchdown) and stopped the motors
  double touchdown_speed_m_s = 0.0;  // vertical speed at the floor contact, when there was one
  long stalls = 0;                   // plan() calls delayed by an injected stall
  std::vector<double> stall_call_s;  // when each delayed call started
  long hover_engagements = 0;        // switches into kHoverHold (the start excluded)
  std::array<long, kNumCauses> switches{};  // switches by cause
  long link_losses = 0;                     // reported by the commander
  long plans_late = 0;
  long plans_rejected = 0;     // failed the geofence check
  bool fallback_used = false;  // switched to the fallback optimizer
  long blind_steps = 0;
  long level_outs = 0;                 // the simulated firmware's watchdog level-outs
  bool vehicle_locked = false;         // ... and its 2 s lock
  double level_out_at_s = -1.0;        // when the first level-out began (-1: never)
  double locked_at_s = -1.0;           // when the vehicle locked (-1: never)
  double max_outside_fence_m = 0.0;    // ... of the true position outside the fence, flying/holding
  std::vector<CommanderEvent> events;  // every commander event, in order
  std::vector<HoldRecord> holds;
};

// Called now and then with (trial, sim time s, laps done).
using ProgressFn = std::function<void(int trial, double t_s, int laps_done)>;

// Runs one trial. csv (may be null) receives the per-control-step log (header included) in the
// format tools/plot_trial.py and `pi2rh train` read; flight (may be null) the same rows' true
// states and commands, for model-error analysis. A row at control step t holds the state at t and,
// as its command, the mean of the commands the vehicle's rate loop got over [t, t + control
// period) (the plan that takes over compute_latency_ms after t included), so the row's command is
// the one the state evolves under until the next row. fallback (may be null) is the optimizer the
// commander's fallback request switches to; events (may be null) receives the event log. Throws
// std::runtime_error for a bad config.
TrialResult run_trial(const LockstepConfig& cfg, Optimizer& optimizer, int trial,
                      std::uint64_t seed, std::ostream* csv, const ProgressFn& progress,
                      FlightLog* flight = nullptr, Optimizer* fallback = nullptr,
                      std::ostream* events = nullptr);

// The task as the optimizer should see it: its arena's walls, ceiling and floor moved in to the
// commander's geofence (safety.fence), the walls also by its plan_margin_m (the plan check's
// margin), obstacles unchanged. A planner that treats the fence as
// walls keeps its plans where the supervisor lets them fly; one that sees only the arena plans
// paths a hold could not stop inside the fence from (safety/geofence.h, stop_distance) and has
// them refused. Build the optimizer with this task; the truth simulator keeps the real arena.
Task planning_task(const LockstepConfig& cfg);
// The commander's counters into a trial's row (both shells).
void add_commander_stats(const CommanderStats& cs, TrialResult* r);
Task planning_task(const Task& task, const GeofenceConfig& fence);  // both shells'

}  // namespace pi2rh
