// The commander: the one function both shells call every command cycle to turn the newest
// estimate and plan into the setpoint that goes to the radio. It runs the supervisor's table
// (safety/supervisor.h) on conditions it computes from its inputs, flies the optimizer's plan in
// kFlying and the hover controller (safety/hover_controller.h) on a braking/landing/take-off
// reference (safety/motion_reference.h) otherwise, applies the command limits, and passes the
// result through one final "motors allowed" gate.
//
// How a shell calls it (lockstep: apps/lockstep.cc; real time: the commander thread):
//
//   Commander cmd;                                   // set-up: configure() may fail
//   if (cmd.configure(cfg, params, arena) != Status::kOk) ...;
//   cmd.reset(now, Commander::Start::kOnGround, nullptr);   // or kAirborne with the start state
//   every cycle, on the thread that writes the radio:
//     CommanderInput in;
//     in.now_ns = now;                               // read the plan and estimate, then the clock
//     in.estimate_valid = est.estimate(now, &in.estimate);   // MocapEstimator
//     in.mocap_frozen = est.frozen();  in.estimator_diverged = est.diverged();
//     in.plan = newest_plan;                         // nullptr until the first one
//     in.plan_on_time = deadline.check(now) == rt::PlanTimeliness::kOnTime;  // rt/deadline.h
//     in.optimizer_status = status_of_newest_plan_call;
//     in.link_last_ack_ns = link.stats().last_ack_ns;
//     in.has_goal = true;  in.goal = tracker.goal();
//     in.land_requests = signals_seen;  in.stop_request = estop;
//     CommanderOutput out;
//     cmd.step(in, &out);
//     radio.send(out.setpoint);                      // every cycle, also in hover (§3.4: the
//                                                    // vehicle levels out after 500 ms silence)
//     if (out.request_fallback) switch the optimizer thread to the fallback backend;
//     log out.events[0 .. out.n_events) (every mode switch with its cause).
//
// Deadline: the shell says whether the newest plan is on time at now (rt::PlanDeadline with
// compute budget = the deadline and max age = control period + deadline: a plan born late, or
// the previous plan once the new one is overdue, is not on time). A cycle whose plan is not on
// time gets the hover command in that same step() call; the optimizer flies again after
// handback_plans consecutive on-time plans that pass the geofence check.
//
// One mode switch per step (the first matching row, as the firmware's supervisor does per tick):
// a cascade such as flying -> hover-hold -> landing takes one step per switch, and the setpoint of
// a step always belongs to the mode the step ends in.
//
// Without a usable estimate (stale, frozen or diverged) the commander acts on its own dead
// reckoning from the last good estimate (safety/vehicle_model.h) and sends kAttitude setpoints,
// so the vehicle's onboard attitude loop keeps it level (the firmware's own level-out, §5.5);
// after mocap_stale_hold_s it lands.
//
// Units: SI, world frame z up (core/types.h). Real-time contract: step() is noexcept, bounded
// (one supervisor table walk, at most 2 kMaxHorizon Euler steps for a new plan's fence check)
// and allocation-free; configure() is set-up. Not thread-safe: one owner thread.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "control/progress_watch.h"
#include "control/task.h"
#include "core/arena.h"
#include "core/setpoint.h"
#include "core/status.h"
#include "core/time.h"
#include "core/types.h"
#include "models/quad_params.h"
#include "safety/geofence.h"
#include "safety/hover_controller.h"
#include "safety/motion_reference.h"
#include "safety/supervisor.h"
#include "safety/vehicle_model.h"

namespace pi2rh {

struct CommanderConfig {
  // The deadline the shell's on-time verdict uses (rt::PlanBudget{deadline, period + deadline}):
  // inside the 20 ms cycle and twice the lockstep's 5 ms compute latency. step() takes the
  // verdict; the value lives here so both shells read it from the same config.
  double plan_deadline_ms = 10.0;
  int handback_plans = 3;  // consecutive on-time accepted plans before kFlying again
  // The airborne start's hover-hold lasts at least this long: the thrust gain is learned there
  // (ThrustGainEstimator weighs hover data fully and fast tilted flight little, so 1 s of the
  // optimizer's flight left it 5 % off, and three of four real-time flights blinded 1 s in hit the
  // floor; with 0.5 s of hover first, 8 of 8 lockstep and 3 of 3 real-time flights landed).
  // 0 here: lockstep trials start flying at once, as the paper's do; `pi2rh fly` holds
  // kFlyStartHoldS unless a safety file sets it.
  double start_hold_s = 0.0;
  double mocap_stale_hold_s = 0.5;  // hold without a usable estimate, then land
  double hold_timeout_s = 5.0;      // hover-hold without recovery, then land: PX4 COM_FAIL_ACT_T
                                    // default (realtime.md §3.3)
  double armed_timeout_s = 30.0;    // firmware PREFLIGHT_TIMEOUT_MS (crazyflie-protocol.md §5.5)
  double link_timeout_ms = 100.0;   // no ack for this long: link lost (reported)
  double takeoff_height_m = 1.0;    // world z of the take-off hold
  double touchdown_tolerance_m = 0.03;  // above the resting height (floor + vehicle radius)
  double touchdown_confirm_s = 0.2;     // at rest on the floor this long: touchdown
  double blind_touchdown_wait_s = 1.0;  // blind landing: motors off this long after the reference
                                        // reached the floor
  // Trapped: no progress of trap_progress_m towards the active waypoint for trap_time_s
  // (control/progress_watch.h), reported once (kTrapped) until progress or a new waypoint; 0: off.
  // 15 s is several legs' worth of hovering (a paper lap's legs take 1.5-3 s).
  double trap_time_s = 15.0;
  double trap_progress_m = 0.1;
  bool fallback_backend = true;  // on an optimizer error, ask the shell for its fallback backend
  double thrust_gain_time_constant_s = 2.0;
  // Motor lag the thrust gain estimate models: CrazyS rotor time constants
  // (crazyflie-protocol.md §11), as the truth simulator has them.
  double motor_tau_up_s = 0.0125;
  double motor_tau_down_s = 0.025;
  double onboard_attitude_gain_per_s = 6.0;  // the vehicle's angle-mode attitude kp (§5.4)
  // Blind flight tilts less: the vertical thrust depends on a tilt the station cannot see, so an
  // onboard attitude that overshoots a steep setpoint sinks the vehicle; too little tilt and a
  // blind hold at 4 m/s cannot stop before a wall 1 m away. 0.5 rad (5.4 m/s^2 of braking) landed
  // 14 of 20 lockstep flights blinded for 3 s at 5 or 9 s, against 11 at 0.3 and 13 at 0.7 rad.
  double blind_max_tilt_rad = 0.5;
  GeofenceConfig fence;
  HoverGains hover;
  ReferenceConfig reference;
  // Empty when every value is in its range (reasons in commander.cc and the parts' validate()).
  std::string validate() const;
};

struct CommanderInput {
  TimeNs now_ns = 0;
  State estimate;  // the newest estimate, at estimate_ns
  // When the estimate is for (-1: now_ns) and which one it is (0: a new one every step). A shell
  // whose estimates come slower than its steps passes their seq: the commander takes a new one
  // (advanced from estimate_ns to now_ns on its dead reckoning) and dead-reckons between them,
  // instead of acting on an old state as if it were now.
  TimeNs estimate_ns = -1;
  std::uint64_t estimate_seq = 0;
  bool estimate_valid = false;            // MocapEstimator::valid(now): enough frames, not stale
  bool mocap_frozen = false;              // MocapEstimator::frozen(): repeated identical frames
  bool estimator_diverged = false;        // MocapEstimator::diverged(): innovation checks failed
  const Stamped<Plan>* plan = nullptr;    // the newest plan (read during this call only)
  bool plan_on_time = false;              // the shell's deadline verdict for *plan at now_ns
  Status optimizer_status = Status::kOk;  // of the newest plan() call
  TimeNs link_last_ack_ns = 0;            // newest acknowledged packet; 0: none yet
  bool has_goal = false;                  // the active waypoint, for the trapped report
  Goal goal;
  std::uint32_t land_requests = 0;  // land requests so far (SIGINT/SIGTERM): 1 lands, 2 stops
  bool stop_request = false;        // motors off now, latched (e-stop)
  bool arm_request = false;
  bool takeoff_request = false;
};

enum class EventKind : std::uint8_t {
  kTransition = 0,  // a mode switch: from, to, cause
  kLinkLost,        // no ack for link_timeout_ms (reported; the commander keeps sending)
  kLinkRestored,
  kTrapped,            // no progress towards the goal for trap_time_s
  kFallbackRequested,  // the shell should switch to its fallback backend
};
const char* to_string(EventKind k);

struct CommanderEvent {
  TimeNs t_ns = 0;
  EventKind kind = EventKind::kTransition;
  Mode from = Mode::kIdle;
  Mode to = Mode::kIdle;
  Cause cause = Cause::kNone;
};

inline constexpr int kMaxCommanderEvents = 8;

struct CommanderOutput {
  Setpoint setpoint;  // send this: limits and the motors gate applied
  Mode mode = Mode::kIdle;
  bool motors_allowed = false;
  bool blind = false;             // acting on dead reckoning, setpoint in kAttitude
  bool request_fallback = false;  // switch to the fallback backend now (set once per reset())
  bool link_lost = false;
  bool trapped = false;
  double thrust_gain = 1.0;      // the learned gain in use
  State acted_on;                // the state this step acted on (the estimate, or dead reckoning)
  HoverReference reference;      // the hover controller's reference (takeoff, hold, landing)
  double hold_target_m[3] = {};  // where that reference ends
  int n_events = 0;
  std::array<CommanderEvent, kMaxCommanderEvents> events{};
};

struct CommanderStats {
  std::uint64_t steps = 0;
  std::uint64_t steps_in_mode[kNumModes] = {};
  std::uint64_t switches_by_cause[kNumCauses] = {};  // transitions, by their cause
  std::uint64_t hover_engagements = 0;  // transitions into kHoverHold (the start excluded)
  std::uint64_t plans_seen = 0;
  std::uint64_t plans_late = 0;      // new plans that were not on time
  std::uint64_t plans_rejected = 0;  // new plans that failed the geofence or finiteness check
  std::uint64_t blind_steps = 0;
  std::uint64_t link_losses = 0;
  std::uint64_t trapped_reports = 0;
  std::uint64_t fallback_requests = 0;
  std::uint64_t limited_commands = 0;    // commands the limits changed
  std::uint64_t nonfinite_commands = 0;  // replaced by a level hover
};

class Commander {
 public:
  enum class Start : int { kOnGround = 0, kAirborne };

  Status configure(const CommanderConfig& config, const QuadParams& params, const Arena& arena);
  // kOnGround: kIdle. kAirborne: kHoverHold at *initial (at rest), reported as the first step's
  // event with cause kStart; the dead reckoner starts there. Clears counters and timers.
  void reset(TimeNs now_ns, Start start, const State* initial) noexcept;
  void step(const CommanderInput& in, CommanderOutput* out) noexcept;

  Mode mode() const noexcept { return mode_; }
  const CommanderStats& stats() const noexcept { return stats_; }
  const CommanderConfig& config() const noexcept { return cfg_; }
  const Geofence& fence() const noexcept { return fence_; }
  double touchdown_z() const noexcept { return touchdown_z_; }

 private:
  void emit(CommanderOutput* out, const CommanderEvent& e) noexcept;
  void enter(Mode to, Cause cause, TimeNs now, CommanderOutput* out) noexcept;
  void start_reference(ReferenceKind kind) noexcept;
  Conditions conditions(const CommanderInput& in, bool est_ok) noexcept;
  void track_plan(const CommanderInput& in, bool est_ok) noexcept;
  Setpoint command(const CommanderInput& in, bool blind) noexcept;
  Setpoint limit(const Setpoint& sp) noexcept;

  CommanderConfig cfg_;
  QuadParams params_;
  Geofence fence_;
  HoverController hover_;
  HoverController blind_hover_;  // hover_ with the blind tilt and acceleration limits
  ReferenceConfig blind_reference_;
  MotionReference ref_;
  DeadReckoner reckoner_;
  ThrustGainEstimator gain_;
  ProgressWatch progress_;
  bool trapped_ = false;  // reported; cleared by progress or a new goal
  bool configured_ = false;
  double touchdown_z_ = 0.0;

  Mode mode_ = Mode::kIdle;
  TimeNs reset_ns_ = 0;
  TimeNs last_now_ = 0;
  bool first_step_ = true;
  bool pending_start_ = false;
  bool started_flying_ = false;  // kFlying reached since reset()
  TimeNs mode_since_ns_ = 0;
  TimeNs last_ok_ns_ = 0;
  bool had_estimate_ = false;
  State prev_estimate_;
  TimeNs prev_estimate_ns_ = 0;
  std::uint64_t last_estimate_seq_ = 0;
  bool was_blind_ = true;
  bool blind_ = true;  // this step acts on dead reckoning
  Setpoint last_sp_;
  bool seen_plan_ = false;
  TimeNs last_plan_ns_ = 0;
  bool newest_accepted_ = false;
  int consecutive_ = 0;
  bool link_lost_ = false;
  bool fallback_requested_ = false;
  TimeNs touch_since_ns_ = -1;
  CommanderStats stats_;
};

}  // namespace pi2rh
