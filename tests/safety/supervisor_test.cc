// The supervisor's decision table (safety/supervisor.h), Crazyflie style: one case per
// transition, written out by hand from the issue and the header's mode descriptions (not read off
// the table), plus the priority and blocking rules and properties checked over every combination
// of condition bits.
#include "safety/supervisor.h"

#include <set>
#include <string>
#include <vector>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

constexpr Conditions kOk = kCondEstimateOk;
constexpr Conditions kUsable = kCondPlanUsable;
constexpr Conditions kHealthy = kOk | kUsable;  // flying normally

struct Case {
  const char* name;
  Mode from;
  Conditions c;
  Mode to;
  Cause cause;
};

// Every transition the design calls for; each must be one row of the table.
const std::vector<Case>& cases() {
  static const std::vector<Case> k = {
      {"idle: stop request latches stopped", Mode::kIdle, kCondStopRequest, Mode::kStopped,
       Cause::kStopRequest},
      {"idle: arm with a good estimate", Mode::kIdle, kCondArmRequest | kOk, Mode::kArmed,
       Cause::kArmRequest},
      {"armed: stop request", Mode::kArmed, kCondStopRequest | kOk, Mode::kStopped,
       Cause::kStopRequest},
      {"armed: a land request disarms", Mode::kArmed, kCondLandRequest | kOk, Mode::kIdle,
       Cause::kLandRequest},
      {"armed: preflight timeout disarms", Mode::kArmed, kCondArmedTimeout | kOk, Mode::kIdle,
       Cause::kArmedTimeout},
      {"armed: take off with a good estimate", Mode::kArmed, kCondTakeoffRequest | kOk,
       Mode::kTakeoff, Cause::kTakeoffRequest},
      {"takeoff: stop request", Mode::kTakeoff, kCondStopRequest | kOk, Mode::kStopped,
       Cause::kStopRequest},
      {"takeoff: land request", Mode::kTakeoff, kCondLandRequest | kOk, Mode::kLanding,
       Cause::kLandRequest},
      {"takeoff: estimator divergence lands", Mode::kTakeoff, kCondDiverged, Mode::kLanding,
       Cause::kEstimatorDiverged},
      {"takeoff: mocap lost too long lands", Mode::kTakeoff, kCondEstimateLost, Mode::kLanding,
       Cause::kMocapLost},
      {"takeoff: mocap stale holds", Mode::kTakeoff, 0, Mode::kHoverHold, Cause::kMocapStale},
      {"takeoff: height reached holds", Mode::kTakeoff, kCondTakeoffDone | kOk, Mode::kHoverHold,
       Cause::kTakeoffDone},
      {"flying: stop request", Mode::kFlying, kCondStopRequest | kHealthy, Mode::kStopped,
       Cause::kStopRequest},
      {"flying: land request", Mode::kFlying, kCondLandRequest | kHealthy, Mode::kLanding,
       Cause::kLandRequest},
      {"flying: estimator divergence lands", Mode::kFlying, kCondDiverged | kUsable, Mode::kLanding,
       Cause::kEstimatorDiverged},
      {"flying: mocap lost too long lands", Mode::kFlying, kCondEstimateLost | kUsable,
       Mode::kLanding, Cause::kMocapLost},
      {"flying: far outside the fence lands", Mode::kFlying,
       kCondFarOutside | kCondOutsideFence | kHealthy, Mode::kLanding, Cause::kGeofenceFar},
      {"flying: mocap stale holds", Mode::kFlying, kUsable, Mode::kHoverHold, Cause::kMocapStale},
      {"flying: outside the fence holds", Mode::kFlying, kCondOutsideFence | kHealthy,
       Mode::kHoverHold, Cause::kGeofenceState},
      {"flying: optimizer error holds", Mode::kFlying, kCondOptimizerError | kOk, Mode::kHoverHold,
       Cause::kOptimizerError},
      {"flying: plan leaving the fence holds", Mode::kFlying, kCondPlanRejected | kOk,
       Mode::kHoverHold, Cause::kGeofencePlan},
      {"flying: deadline miss holds", Mode::kFlying, kOk, Mode::kHoverHold, Cause::kDeadline},
      {"hold: stop request", Mode::kHoverHold, kCondStopRequest | kOk, Mode::kStopped,
       Cause::kStopRequest},
      {"hold: land request", Mode::kHoverHold, kCondLandRequest | kOk, Mode::kLanding,
       Cause::kLandRequest},
      {"hold: estimator divergence lands", Mode::kHoverHold, kCondDiverged, Mode::kLanding,
       Cause::kEstimatorDiverged},
      {"hold: mocap lost too long lands", Mode::kHoverHold, kCondEstimateLost, Mode::kLanding,
       Cause::kMocapLost},
      {"hold: far outside lands", Mode::kHoverHold, kCondFarOutside | kCondOutsideFence | kOk,
       Mode::kLanding, Cause::kGeofenceFar},
      {"hold: hold timeout lands", Mode::kHoverHold, kCondHoldTimeout | kOk, Mode::kLanding,
       Cause::kHoldTimeout},
      {"hold: N good plans hand back", Mode::kHoverHold, kCondRecovered | kHealthy, Mode::kFlying,
       Cause::kRecovered},
      {"landing: stop request", Mode::kLanding, kCondStopRequest | kOk, Mode::kStopped,
       Cause::kStopRequest},
      {"landing: touchdown", Mode::kLanding, kCondTouchdown | kOk, Mode::kLanded,
       Cause::kTouchdown},
      {"landed: stop request latches stopped", Mode::kLanded, kCondStopRequest, Mode::kStopped,
       Cause::kStopRequest},
  };
  return k;
}

TEST_CASE("every designed transition is taken, and every table row is one of them") {
  std::set<int> rows;
  for (const Case& k : cases()) {
    CAPTURE(k.name);
    const SupervisorDecision d = supervisor_next(k.from, k.c);
    CHECK(d.mode == k.to);
    CHECK(d.cause == k.cause);
    REQUIRE(d.row >= 0);
    rows.insert(d.row);
    // The row itself says the same.
    const Transition& t = transitions()[static_cast<size_t>(d.row)];
    CHECK(t.from == k.from);
    CHECK(t.to == k.to);
  }
  // No row is untested and no two cases land on one row: the table is exactly the design.
  CHECK(rows.size() == cases().size());
  CHECK(rows.size() == transitions().size());
}

TEST_CASE("healthy conditions keep each mode where it is") {
  CHECK(supervisor_next(Mode::kFlying, kHealthy).row == -1);
  CHECK(supervisor_next(Mode::kFlying, kHealthy).cause == Cause::kNone);
  CHECK(supervisor_next(Mode::kHoverHold, kHealthy).mode == Mode::kHoverHold);  // not yet N plans
  CHECK(supervisor_next(Mode::kIdle, kOk).mode == Mode::kIdle);
  CHECK(supervisor_next(Mode::kArmed, kOk).mode == Mode::kArmed);
  CHECK(supervisor_next(Mode::kTakeoff, kOk).mode == Mode::kTakeoff);
  CHECK(supervisor_next(Mode::kLanding, kOk).mode == Mode::kLanding);
  CHECK(supervisor_next(Mode::kLanded, kHealthy).mode == Mode::kLanded);
  CHECK(supervisor_next(Mode::kStopped, kHealthy | kCondArmRequest).mode == Mode::kStopped);
}

TEST_CASE("priorities: the more severe action wins") {
  const Conditions all_bad = kCondStopRequest | kCondLandRequest | kCondDiverged |
                             kCondEstimateLost | kCondFarOutside | kCondOutsideFence |
                             kCondOptimizerError | kCondPlanRejected | kCondHoldTimeout;
  for (Mode m : {Mode::kTakeoff, Mode::kFlying, Mode::kHoverHold, Mode::kLanding}) {
    CHECK(supervisor_next(m, all_bad).mode == Mode::kStopped);
  }
  // Without the stop request, an operator's land request names the landing.
  CHECK(supervisor_next(Mode::kFlying, all_bad & ~kCondStopRequest).cause == Cause::kLandRequest);
  // A diverged estimator is worse than a stale one (land now, not hold first).
  CHECK(supervisor_next(Mode::kFlying, kCondDiverged).cause == Cause::kEstimatorDiverged);
  // A stale estimate is reported as such even when the plan is late too.
  CHECK(supervisor_next(Mode::kFlying, 0).cause == Cause::kMocapStale);
  // Outside the fence explains a hold better than the plan that went with it.
  CHECK(supervisor_next(Mode::kFlying, kOk | kCondOutsideFence | kCondPlanRejected).cause ==
        Cause::kGeofenceState);
  // An optimizer error outranks the deadline miss it also causes.
  CHECK(supervisor_next(Mode::kFlying, kOk | kCondOptimizerError).cause == Cause::kOptimizerError);
  // A rejected plan is not reported as a late one.
  CHECK(supervisor_next(Mode::kFlying, kOk | kCondPlanRejected).cause == Cause::kGeofencePlan);
}

TEST_CASE("blockers") {
  // Arming needs a good estimate and no pending land request.
  CHECK(supervisor_next(Mode::kIdle, kCondArmRequest).mode == Mode::kIdle);
  CHECK(supervisor_next(Mode::kIdle, kCondArmRequest | kOk | kCondLandRequest).mode == Mode::kIdle);
  // Take-off needs a good estimate.
  CHECK(supervisor_next(Mode::kArmed, kCondTakeoffRequest).mode == Mode::kArmed);
  // The hand-back needs every part: N plans, a usable newest plan, a good estimate, inside the
  // fence and no optimizer error.
  const Conditions back = kCondRecovered | kHealthy;
  CHECK(supervisor_next(Mode::kHoverHold, back & ~kCondRecovered).mode == Mode::kHoverHold);
  CHECK(supervisor_next(Mode::kHoverHold, back & ~kCondPlanUsable).mode == Mode::kHoverHold);
  CHECK(supervisor_next(Mode::kHoverHold, back & ~kCondEstimateOk).mode == Mode::kHoverHold);
  CHECK(supervisor_next(Mode::kHoverHold, back | kCondOutsideFence).mode == Mode::kHoverHold);
  CHECK(supervisor_next(Mode::kHoverHold, back | kCondOptimizerError).mode == Mode::kHoverHold);
  // A landing is never undone by good news.
  CHECK(supervisor_next(Mode::kLanding, back).mode == Mode::kLanding);
  // Touchdown is only a landing's business.
  CHECK(supervisor_next(Mode::kFlying, kHealthy | kCondTouchdown).mode == Mode::kFlying);
}

// Properties over all 2^17 combinations of the condition bits, from every mode.
TEST_CASE("properties over every combination of conditions") {
  constexpr Conditions kAll = (1u << 17) - 1;
  long checked = 0;
  for (int mi = 0; mi < kNumModes; ++mi) {
    const Mode m = static_cast<Mode>(mi);
    for (Conditions c = 0; c <= kAll; ++c) {
      const SupervisorDecision d = supervisor_next(m, c);
      ++checked;
      // A stop request stops the motors from every mode, and kStopped is never left.
      if ((c & kCondStopRequest) != 0 || m == Mode::kStopped) {
        if (d.mode != Mode::kStopped) FAIL_CHECK("stop request not honoured");
        continue;
      }
      // Nothing else reaches kStopped.
      if (d.mode == Mode::kStopped) FAIL_CHECK("stopped without a stop request");
      // The optimizer only ever flies again from a hold, with everything in order.
      if (d.mode == Mode::kFlying && m != Mode::kFlying) {
        const bool ok = m == Mode::kHoverHold && (c & kCondRecovered) && (c & kCondEstimateOk) &&
                        (c & kCondPlanUsable) && !(c & kCondOutsideFence) &&
                        !(c & kCondOptimizerError) && !(c & kCondLandRequest);
        if (!ok) FAIL_CHECK("kFlying entered without a recovery");
      }
      // Flying without a usable plan or estimate is never kept.
      if (m == Mode::kFlying && d.mode == Mode::kFlying &&
          (!(c & kCondPlanUsable) || !(c & kCondEstimateOk))) {
        FAIL_CHECK("kFlying kept without a usable plan and estimate");
      }
      // A landing ends only in kLanded (or kStopped, above).
      if (m == Mode::kLanding && d.mode != Mode::kLanding && d.mode != Mode::kLanded)
        FAIL_CHECK("landing left for something else");
      // Motors are never switched on from a motors-off mode except by arming from idle.
      if (!motors_allowed(m) && motors_allowed(d.mode) &&
          !(m == Mode::kIdle && d.mode == Mode::kArmed)) {
        FAIL_CHECK("motors switched on without arming");
      }
      // An operator's land request is obeyed by every airborne mode.
      if ((c & kCondLandRequest) != 0 && airborne(m) && m != Mode::kLanding &&
          d.mode != Mode::kLanding) {
        FAIL_CHECK("land request ignored");
      }
      // Every change names its cause.
      if (d.mode != m && d.cause == Cause::kNone) FAIL_CHECK("a switch without a cause");
    }
  }
  CHECK(checked == 8L * (1L << 17));
}

TEST_CASE("names") {
  CHECK(std::string(to_string(Mode::kHoverHold)) == "hover_hold");
  CHECK(std::string(to_string(Cause::kDeadline)) == "deadline");
  std::set<std::string> names;
  for (int i = 0; i < kNumCauses; ++i) names.insert(to_string(static_cast<Cause>(i)));
  CHECK(names.size() == static_cast<size_t>(kNumCauses));  // no duplicates, none missing
  CHECK(names.count("?") == 0);
  CHECK(motors_allowed(Mode::kArmed));
  CHECK(!motors_allowed(Mode::kLanded));
  CHECK(!motors_allowed(Mode::kStopped));
  CHECK(!motors_allowed(Mode::kIdle));
}

}  // namespace
}  // namespace pi2rh
