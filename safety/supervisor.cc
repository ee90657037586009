#include "safety/supervisor.h"

#include <array>

namespace pi2rh {
namespace {

using M = Mode;
using C = Cause;

// Within a mode the rows are in order of severity (PX4: the more severe action wins, realtime.md
// §3.3): stop, then the causes that land, then those that hold, then the ones that fly again.
constexpr Conditions kStop = kCondStopRequest;
constexpr Conditions kLand = kCondLandRequest;

constexpr std::array<Transition, 32> kTable{{
    // kIdle
    {M::kIdle, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kIdle, kCondArmRequest | kCondEstimateOk, kLand, M::kArmed, C::kArmRequest},
    // kArmed: the firmware's PreFlChecksPassed/ReadyToFly analogue; it falls back to idle after
    // PREFLIGHT_TIMEOUT without a take-off (crazyflie-protocol.md §5.5).
    {M::kArmed, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kArmed, kLand, 0, M::kIdle, C::kLandRequest},
    {M::kArmed, kCondArmedTimeout, 0, M::kIdle, C::kArmedTimeout},
    {M::kArmed, kCondTakeoffRequest | kCondEstimateOk, 0, M::kTakeoff, C::kTakeoffRequest},
    // kTakeoff
    {M::kTakeoff, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kTakeoff, kLand, 0, M::kLanding, C::kLandRequest},
    {M::kTakeoff, kCondDiverged, 0, M::kLanding, C::kEstimatorDiverged},
    {M::kTakeoff, kCondEstimateLost, 0, M::kLanding, C::kMocapLost},
    {M::kTakeoff, 0, kCondEstimateOk, M::kHoverHold, C::kMocapStale},
    {M::kTakeoff, kCondTakeoffDone, 0, M::kHoverHold, C::kTakeoffDone},
    // kFlying
    {M::kFlying, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kFlying, kLand, 0, M::kLanding, C::kLandRequest},
    {M::kFlying, kCondDiverged, 0, M::kLanding, C::kEstimatorDiverged},
    {M::kFlying, kCondEstimateLost, 0, M::kLanding, C::kMocapLost},
    {M::kFlying, kCondFarOutside, 0, M::kLanding, C::kGeofenceFar},
    {M::kFlying, 0, kCondEstimateOk, M::kHoverHold, C::kMocapStale},
    {M::kFlying, kCondOutsideFence, 0, M::kHoverHold, C::kGeofenceState},
    {M::kFlying, kCondOptimizerError, 0, M::kHoverHold, C::kOptimizerError},
    {M::kFlying, kCondPlanRejected, 0, M::kHoverHold, C::kGeofencePlan},
    {M::kFlying, 0, kCondPlanUsable, M::kHoverHold, C::kDeadline},
    // kHoverHold: hold, then land (PX4's Hold for COM_FAIL_ACT_T, then the failsafe action).
    {M::kHoverHold, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kHoverHold, kLand, 0, M::kLanding, C::kLandRequest},
    {M::kHoverHold, kCondDiverged, 0, M::kLanding, C::kEstimatorDiverged},
    {M::kHoverHold, kCondEstimateLost, 0, M::kLanding, C::kMocapLost},
    {M::kHoverHold, kCondFarOutside, 0, M::kLanding, C::kGeofenceFar},
    {M::kHoverHold, kCondHoldTimeout, 0, M::kLanding, C::kHoldTimeout},
    {M::kHoverHold, kCondRecovered | kCondEstimateOk | kCondPlanUsable,
     kCondOutsideFence | kCondOptimizerError, M::kFlying, C::kRecovered},
    // kLanding: only a stop request or touchdown ends a landing (no automatic recovery).
    {M::kLanding, kStop, 0, M::kStopped, C::kStopRequest},
    {M::kLanding, kCondTouchdown, 0, M::kLanded, C::kTouchdown},
    // kLanded: the motors are already off; a stop request still latches kStopped.
    {M::kLanded, kStop, 0, M::kStopped, C::kStopRequest},
}};

}  // namespace

std::span<const Transition> transitions() noexcept { return kTable; }

SupervisorDecision supervisor_next(Mode mode, Conditions c) noexcept {
  for (int i = 0; i < static_cast<int>(kTable.size()); ++i) {
    const Transition& t = kTable[static_cast<std::size_t>(i)];
    if (t.from != mode) continue;
    if ((c & t.all_of) == t.all_of && (c & t.none_of) == 0) return {t.to, t.cause, i};
  }
  return {mode, Cause::kNone, -1};
}

const char* to_string(Mode m) {
  switch (m) {
    case Mode::kIdle: return "idle";
    case Mode::kArmed: return "armed";
    case Mode::kTakeoff: return "takeoff";
    case Mode::kFlying: return "flying";
    case Mode::kHoverHold: return "hover_hold";
    case Mode::kLanding: return "landing";
    case Mode::kLanded: return "landed";
    case Mode::kStopped: return "stopped";
  }
  return "?";
}

const char* to_string(Cause c) {
  switch (c) {
    case Cause::kNone: return "none";
    case Cause::kStart: return "start";
    case Cause::kArmRequest: return "arm_request";
    case Cause::kTakeoffRequest: return "takeoff_request";
    case Cause::kTakeoffDone: return "takeoff_done";
    case Cause::kRecovered: return "recovered";
    case Cause::kDeadline: return "deadline";
    case Cause::kGeofencePlan: return "geofence_plan";
    case Cause::kGeofenceState: return "geofence_state";
    case Cause::kGeofenceFar: return "geofence_far";
    case Cause::kMocapStale: return "mocap_stale";
    case Cause::kMocapLost: return "mocap_lost";
    case Cause::kEstimatorDiverged: return "estimator_diverged";
    case Cause::kOptimizerError: return "optimizer_error";
    case Cause::kHoldTimeout: return "hold_timeout";
    case Cause::kLandRequest: return "land_request";
    case Cause::kStopRequest: return "stop_request";
    case Cause::kTouchdown: return "touchdown";
    case Cause::kArmedTimeout: return "armed_timeout";
  }
  return "?";
}

}  // namespace pi2rh
