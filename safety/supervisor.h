// The safety supervisor's decision table: a pure function of (mode, condition bits), after the
// Crazyflie firmware's supervisor (realtime.md §3.4: supervisorStateUpdate walks the state's
// ordered transition list, "the first one to appear in the list will win") with PX4's failsafe
// ladder (§3.3: hold, then land; the more severe action wins, so the severe rows come first).
//
// Modes:
//   kIdle      on the ground, motors off; arm (with a good estimate) -> kArmed
//   kArmed     motors allowed, zero thrust (the firmware's thrust unlock, §5.1); take-off ->
//   kTakeoff kTakeoff   the hover controller climbs to the take-off height -> kHoverHold kFlying
//   the optimizer's plan is in command kHoverHold the hover controller holds a point (deadline
//   miss, geofence, mocap loss, error) kLanding   the hover controller descends to touchdown ->
//   kLanded kLanded    motors off after touchdown (a flight ends here; reset() starts a new one)
//   kStopped   motors off on a stop request; latched, like the firmware's Locked state (§5.5)
// Motors are allowed in kArmed, kTakeoff, kFlying, kHoverHold and kLanding only.
//
// Conditions are computed by the commander (safety/commander.h) from its inputs and timers and
// passed in as bits; nothing here reads a clock. Every row of kTransitions has a unit test
// (tests/safety/supervisor_test.cc).
#pragma once

#include <cstdint>
#include <span>

namespace pi2rh {

enum class Mode : std::uint8_t {
  kIdle = 0,
  kArmed,
  kTakeoff,
  kFlying,
  kHoverHold,
  kLanding,
  kLanded,
  kStopped,
};
inline constexpr int kNumModes = 8;

// Why a transition happened (every switch is logged with one).
enum class Cause : std::uint8_t {
  kNone = 0,
  kStart,              // reset(): the flight starts in this mode
  kArmRequest,         // the operator armed
  kTakeoffRequest,     // the operator asked for take-off
  kTakeoffDone,        // the take-off height is reached
  kRecovered,          // N consecutive on-time, accepted plans: the optimizer flies again
  kDeadline,           // the plan for this cycle has not arrived in time
  kGeofencePlan,       // the newest plan's predicted path leaves the fence
  kGeofenceState,      // the vehicle is outside the fence
  kGeofenceFar,        // ... by more than far_outside_m
  kMocapStale,         // no usable estimate (dropout, frozen or delayed mocap)
  kMocapLost,          // no usable estimate for longer than the stale hold time
  kEstimatorDiverged,  // the estimator's innovation checks failed
  kOptimizerError,     // plan() returned an error status
  kHoldTimeout,        // hover-hold without recovery for hold_timeout_s
  kLandRequest,        // the operator asked to land (first SIGINT/SIGTERM)
  kStopRequest,        // the operator asked to stop the motors (second signal, e-stop)
  kTouchdown,          // the vehicle is on the floor
  kArmedTimeout,       // armed without take-off for too long
};
inline constexpr int kNumCauses = 19;

// Condition bits, one per fact the table can test.
enum Condition : std::uint32_t {
  kCondEstimateOk = 1u << 0,      // a usable state estimate now
  kCondEstimateLost = 1u << 1,    // no usable estimate for longer than the stale hold time
  kCondDiverged = 1u << 2,        // the estimator reports divergence
  kCondPlanUsable = 1u << 3,      // the newest plan is on time and accepted
  kCondPlanRejected = 1u << 4,    // the newest plan failed the geofence (or finiteness) check
  kCondRecovered = 1u << 5,       // N consecutive on-time accepted plans
  kCondOptimizerError = 1u << 6,  // the last plan() call failed
  kCondOutsideFence = 1u << 7,
  kCondFarOutside = 1u << 8,
  kCondHoldTimeout = 1u << 9,
  kCondLandRequest = 1u << 10,
  kCondStopRequest = 1u << 11,
  kCondArmRequest = 1u << 12,
  kCondTakeoffRequest = 1u << 13,
  kCondTakeoffDone = 1u << 14,
  kCondTouchdown = 1u << 15,
  kCondArmedTimeout = 1u << 16,
};
using Conditions = std::uint32_t;

// One row: in mode `from`, when every bit of all_of is set and no bit of none_of is, go to `to`
// for `cause`.
struct Transition {
  Mode from;
  Conditions all_of;
  Conditions none_of;
  Mode to;
  Cause cause;
};

// The table, in priority order within each mode (defined in supervisor.cc).
std::span<const Transition> transitions() noexcept;

struct SupervisorDecision {
  Mode mode;    // the next mode (== the current one when no row matched)
  Cause cause;  // kNone when no row matched
  int row;      // index into transitions(), -1 when none matched
};

// The first row of `mode` whose conditions hold. Pure, O(rows), noexcept.
SupervisorDecision supervisor_next(Mode mode, Conditions c) noexcept;

// The one "motors allowed" gate the commander applies right before a setpoint goes out.
constexpr bool motors_allowed(Mode m) {
  return m == Mode::kArmed || m == Mode::kTakeoff || m == Mode::kFlying || m == Mode::kHoverHold ||
         m == Mode::kLanding;
}

constexpr bool airborne(Mode m) {
  return m == Mode::kTakeoff || m == Mode::kFlying || m == Mode::kHoverHold || m == Mode::kLanding;
}

const char* to_string(Mode m);
const char* to_string(Cause c);

}  // namespace pi2rh
