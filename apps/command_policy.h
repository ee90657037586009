// The one place where the command that goes to the vehicle is decided. The commander thread
// (apps/pipeline.h) gathers a PolicyInput each cycle and calls CommandPolicy::step(); what
// step() returns is what the radio writes. The safety commander (safety/commander.h, which the
// lockstep shell already runs) is to replace InterimCommandPolicy by implementing CommandPolicy:
// nothing else in the pipeline changes. PolicyInput is this layer's input, not the commander's
// CommanderInput.
//
// InterimCommandPolicy, until `pi2rh fly` runs the commander (issue 6: "hold the last command
// briefly, then zero thrust"):
//   kArming    zero thrust, rates 0: the firmware opens its thrust lock on a zero-thrust setpoint
//              (crazyflie-protocol.md §5.5).
//   kFlying    with the newest plan on time (rt::PlanDeadline): the plan's command for effect_ns,
//              the instant a command written now takes effect (now + link latency). While
//              effect_ns is before the newest plan's t0 and the previous plan covers it, the
//              previous plan's command (the new plan was made for a state at t0 and starts there).
//              No plan on time: the last plan command is held for hold_ms from the first cycle
//              without one, then zero thrust until a plan is on time again.
//   kStopping  zero thrust for stop_after_ms from the first stopping cycle, then
//   notify-setpoint-stop
//              (kStop) on every later cycle.
// Pure: state is explicit, time comes in the input. step() is noexcept, O(1), allocation-free.
#pragma once

#include <string>

#include "apps/flight_types.h"

namespace pi2rh::flight {

struct PolicyInput {
  TimeNs now_ns = 0;     // the commander's wake-up
  TimeNs effect_ns = 0;  // when a command written now takes effect on the vehicle
  Phase phase = Phase::kArming;
  const Stamped<Plan>* plan = nullptr;                          // newest plan (nullptr: none yet)
  const Stamped<Plan>* previous = nullptr;                      // the one before it (nullptr: none)
  rt::PlanTimeliness timeliness = rt::PlanTimeliness::kNoPlan;  // of the newest, at now_ns
  // What a supervising policy also reads (apps/safety_policy.h; the interim policy does not):
  const EstimateMsg* estimate = nullptr;  // the newest published (nullptr: none yet)
  Status optimizer_status = Status::kOk;  // of the newest plan() call
  TimeNs link_last_ack_ns = 0;            // newest acknowledged packet; 0: none yet
  int waypoint = -1;                      // the task's active waypoint; -1: task done
  std::uint32_t land_requests = 0;        // Pipeline::request_land() calls so far
  bool stop_request = false;              // Pipeline::request_stop(): motors off now
};

enum class PlanUsed : std::uint8_t { kNone = 0, kNewest, kPrevious };

struct CommandDecision {
  CommandKind kind = CommandKind::kSetpoint;
  CommandSource source = CommandSource::kZeroThrust;
  Control u;  // rad/s, N; all zero for kStop
  PlanUsed used = PlanUsed::kNone;
  bool request_fallback = false;  // plan with the fallback optimizer from now on (Parts::fallback)
  std::int8_t supervisor_mode = -1;  // logged with the command (CommandMsg)
  float reference_m[3] = {kNaNf, kNaNf, kNaNf};
  // The supervisor's view (CommandMsg): the position and velocity it acted on, its thrust gain.
  bool blind = false;
  float acted_on[6] = {kNaNf, kNaNf, kNaNf, kNaNf, kNaNf, kNaNf};
  float thrust_gain = kNaNf;
};

class CommandPolicy {
 public:
  virtual ~CommandPolicy() = default;
  virtual void reset() noexcept = 0;
  virtual CommandDecision step(const PolicyInput& in) noexcept = 0;
};

struct InterimPolicyConfig {
  double hold_ms = 100.0;        // last plan command held this long when no plan is on time
  double stop_after_ms = 100.0;  // zero thrust this long before notify-setpoint-stop
  std::string validate() const;
};

class InterimCommandPolicy final : public CommandPolicy {
 public:
  explicit InterimCommandPolicy(const InterimPolicyConfig& cfg);
  void reset() noexcept override;
  CommandDecision step(const PolicyInput& in) noexcept override;

 private:
  TimeNs hold_ns_;
  TimeNs stop_after_ns_;
  bool have_last_ = false;
  Control last_plan_u_;
  bool holding_ = false;
  TimeNs hold_since_ns_ = 0;
  bool stopping_ = false;
  TimeNs stopping_since_ns_ = 0;
};

// The plan's command for t when t lies within [t0, t0 + steps dt); false otherwise.
bool plan_covers(const Stamped<Plan>& p, TimeNs t) noexcept;

}  // namespace pi2rh::flight
