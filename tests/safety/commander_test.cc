// The commander step (safety/commander.h), part 1: the start, the deadline and the hand-back,
// the geofence, optimizer errors, limits and the motors gate. Every expected time is derived from
// the config in the comment beside it; the bench steps every 2 ms.
#include "safety/commander.h"

#include <cmath>

#include <doctest/doctest.h>

#include "tests/common/alloc_counter.h"
#include "tests/safety/commander_bench.h"

namespace pi2rh {
namespace {

using test::Bench;
using test::kPlanRollRate;
using test::kStep;

TEST_CASE("an airborne start holds where it is, reported with cause start") {
  Bench b;
  b.step();
  REQUIRE(b.events.size() == 1);
  CHECK(b.events[0].kind == EventKind::kTransition);
  CHECK(b.events[0].from == Mode::kIdle);
  CHECK(b.events[0].to == Mode::kHoverHold);
  CHECK(b.events[0].cause == Cause::kStart);
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.out.motors_allowed);
  // At rest on the reference with a usable estimate: rate mode, zero rates, the weight.
  CHECK(b.out.setpoint.mode == SetpointMode::kRate);
  CHECK(b.out.setpoint.u[kCmdP] == 0.0f);
  CHECK(b.out.setpoint.u[kThrust] ==
        doctest::Approx(b.params.mass_kg * b.params.gravity_m_s2).epsilon(1e-6));
  CHECK(b.c.stats().hover_engagements == 0);  // the start is not an engagement
}

TEST_CASE("the optimizer flies after handback_plans consecutive on-time plans") {
  Bench b;
  // Plans at 0, 20 and 40 ms: the third arrives in the step at 40 ms, which flies it.
  for (int k = 0; k <= 20; ++k) {
    if (k % 10 == 0) b.new_plan();
    b.step();
    CHECK(b.out.mode == (k < 20 ? Mode::kHoverHold : Mode::kFlying));
  }
  const CommanderEvent* e = b.last_switch();
  REQUIRE(e != nullptr);
  CHECK(e->cause == Cause::kRecovered);
  CHECK(e->t_ns == 40 * kNsPerMs);
  CHECK(b.out.setpoint.u[kCmdP] == kPlanRollRate);  // the plan's command, in that same step
}

TEST_CASE("start_hold_s: the start hold lasts that long, later holds hand back as before") {
  CommanderConfig cfg;
  cfg.start_hold_s = 0.1;
  Bench b(cfg);
  // Plans every 20 ms from 0: three are on time by 40 ms, but the start hold lasts until
  // 100 ms, so the step at 100 ms (a plan's own step: 100 = 5 x 20) is the first that flies.
  for (int k = 0; k <= 50; ++k) {
    if (k % 10 == 0) b.new_plan();
    b.step();
    CHECK(b.out.mode == (k < 50 ? Mode::kHoverHold : Mode::kFlying));
  }
  const CommanderEvent* e = b.last_switch();
  REQUIRE(e != nullptr);
  CHECK(e->cause == Cause::kRecovered);
  CHECK(e->t_ns == 100 * kNsPerMs);
  // A hold later in the flight (a plan not on time at 120 ms) hands back after three on-time
  // plans with no start-hold delay: plans at 140, 160, 180 ms, flying at 180 ms.
  b.run_for(9 * kStep);  // 102 .. 118 ms
  b.in.plan_on_time = false;
  b.step();  // 120 ms
  REQUIRE(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->t_ns == 120 * kNsPerMs);
  b.run_for(9 * kStep);  // 122 .. 138 ms
  REQUIRE(b.fly());
  CHECK(b.last_switch()->t_ns == 180 * kNsPerMs);
}

TEST_CASE("a late plan restarts the hand-back count") {
  CommanderConfig cfg;
  cfg.handback_plans = 3;
  Bench b(cfg);
  b.new_plan();
  b.step();
  b.run_for(18 * kNsPerMs);
  b.new_plan();
  b.in.plan_on_time = false;  // born late
  b.step();
  b.run_for(18 * kNsPerMs);
  // Three more on-time plans are needed: at 40, 60, 80 ms.
  for (int k = 0; k < 3; ++k) {
    CHECK(b.out.mode == Mode::kHoverHold);
    b.new_plan();
    b.step();
    if (k < 2) b.run_for(18 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kFlying);
  CHECK(b.last_switch()->t_ns == 80 * kNsPerMs);
  CHECK(b.c.stats().plans_late == 1);
}

TEST_CASE("a missed deadline gets the hover command in the same step") {
  Bench b;
  REQUIRE(b.fly());
  b.run_for(10 * kNsPerMs);
  CHECK(b.out.setpoint.u[kCmdP] == kPlanRollRate);
  // The shell finds the newest plan no longer on time at this step.
  b.in.plan_on_time = false;
  const TimeNs t_miss = b.t;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  const CommanderEvent* e = b.last_switch();
  REQUIRE(e != nullptr);
  CHECK(e->t_ns == t_miss);
  CHECK(e->from == Mode::kFlying);
  CHECK(e->cause == Cause::kDeadline);
  // The plan's command did not reach the setpoint: the hover controller's did (at rest on its
  // reference: zero rates).
  CHECK(b.out.setpoint.mode == SetpointMode::kRate);
  CHECK(b.out.setpoint.u[kCmdP] == 0.0f);
  CHECK(b.c.stats().hover_engagements == 1);
  CHECK(b.c.stats().switches_by_cause[static_cast<int>(Cause::kDeadline)] == 1);
  // It flies again after three new on-time plans, not before.
  for (int k = 0; k < 3; ++k) {
    CHECK(b.out.mode == Mode::kHoverHold);
    b.new_plan();
    b.step();
    if (k < 2) b.run_for(18 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kFlying);
}

TEST_CASE("geofence: a plan whose predicted path leaves the fence is never flown") {
  CommanderConfig cfg;
  cfg.fence.check_horizon_s = 1.0;  // the whole 1 s plan
  Bench b(cfg);
  REQUIRE(b.fly());
  // 2 rad/s of pitch rate for a second: the predicted path tilts over and leaves the 4 m box.
  b.new_plan();
  for (int i = 0; i < 50; ++i) b.plan.value.u[i][kCmdQ] = 2.0f;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kGeofencePlan);
  CHECK(b.out.setpoint.u[kCmdQ] == 0.0f);
  CHECK(b.c.stats().plans_rejected == 1);
  // More such plans, all on time: no hand-back.
  for (int k = 0; k < 10; ++k) {
    b.new_plan();
    for (int i = 0; i < 50; ++i) b.plan.value.u[i][kCmdQ] = 2.0f;
    b.run_for(20 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.c.stats().plans_rejected == 11);
}

TEST_CASE("geofence: only the next check_horizon_s of a plan is checked") {
  // The plan above, pitching at 2 rad/s from level hover at z = 1, sinks by
  // g (t^2 / 2 - (1 - cos 2t) / 4) (instant rates; the rate lag only delays it): through the
  // 0.2 m fence floor at about 0.86 s, after the default 0.7 s horizon. It is flown.
  Bench b;
  REQUIRE(b.cfg.fence.check_horizon_s == 0.7);
  REQUIRE(b.fly());
  b.new_plan();
  for (int i = 0; i < 50; ++i) b.plan.value.u[i][kCmdQ] = 2.0f;
  b.step();
  CHECK(b.out.mode == Mode::kFlying);
  CHECK(b.c.stats().plans_rejected == 0);
  // At 4 rad/s it is through the floor by 0.7 s (0.245 g - (1 - cos 2.8) / 16 g = 1.2 m of sink):
  // refused.
  b.new_plan();
  for (int i = 0; i < 50; ++i) b.plan.value.u[i][kCmdQ] = 4.0f;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kGeofencePlan);
  CHECK(b.c.stats().plans_rejected == 1);
}

TEST_CASE("a plan with a NaN anywhere is refused before any of it is flown") {
  Bench b;
  REQUIRE(b.fly());
  b.new_plan();
  b.plan.value.u[30][kThrust] = std::nanf("");  // 0.6 s ahead
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kGeofencePlan);
  for (int c = 0; c < kControlDim; ++c) CHECK(std::isfinite(b.out.setpoint.u[c]));
  CHECK(b.out.setpoint.u[kCmdP] == 0.0f);  // the hover command, not the plan's
  CHECK(b.c.stats().plans_rejected == 1);
}

TEST_CASE("geofence: outside holds at the nearest point inside; far outside lands") {
  // The default fence: x, y in [-2, 2], z in [0.2, 2]; far beyond 0.3 m.
  Bench b;
  REQUIRE(b.fly());
  b.in.estimate[kPx] = 2.2;  // 0.2 m out, at rest
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kGeofenceState);
  // A hold from rest stops where it is, then moves into the box: the projection onto the box
  // shrunk by the 0.15 m hold inset.
  CHECK(b.out.hold_target_m[0] == doctest::Approx(1.85));
  CHECK(b.out.hold_target_m[1] == doctest::Approx(0.0));
  CHECK(b.out.hold_target_m[2] == doctest::Approx(1.0));
  // Still outside: good plans do not hand back.
  for (int k = 0; k < 5; ++k) {
    b.new_plan();
    b.in.estimate[kPx] = 2.2;  // (the plan check refuses a path that starts outside)
    b.run_for(20 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kHoverHold);
  // Further out than 0.3 m: land.
  b.in.estimate[kPx] = 2.31;
  b.step();
  CHECK(b.out.mode == Mode::kLanding);
  CHECK(b.last_switch()->cause == Cause::kGeofenceFar);
}

TEST_CASE("an optimizer error holds in the same step and asks for the fallback once") {
  Bench b;
  REQUIRE(b.fly());
  b.in.optimizer_status = Status::kDeviceError;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kOptimizerError);
  CHECK(b.out.request_fallback);
  CHECK(b.count(EventKind::kFallbackRequested) == 1);
  b.step();
  CHECK(!b.out.request_fallback);
  // The fallback's plans, on time and without error: three of them hand back.
  b.in.optimizer_status = Status::kOk;
  for (int k = 0; k < 3; ++k) {
    CHECK(b.out.mode == Mode::kHoverHold);
    b.new_plan();
    b.step();
    if (k < 2) b.run_for(18 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kFlying);
  // A second error: hold again, but no second request (the shell has switched already).
  b.in.optimizer_status = Status::kNonFinite;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(!b.out.request_fallback);
  CHECK(b.c.stats().fallback_requests == 1);
}

TEST_CASE("without a fallback backend an optimizer error holds, then the hold timeout lands") {
  CommanderConfig cfg;
  cfg.fallback_backend = false;
  cfg.hold_timeout_s = 1.0;
  Bench b(cfg);
  REQUIRE(b.fly());
  b.in.optimizer_status = Status::kDeviceError;
  const TimeNs t_hold = b.t;
  b.step();
  CHECK(!b.out.request_fallback);
  CHECK(b.out.mode == Mode::kHoverHold);
  // Landing at the first step more than 1 s after the hold began.
  while (b.out.mode == Mode::kHoverHold && b.t < t_hold + 2 * kNsPerS) b.step();
  CHECK(b.out.mode == Mode::kLanding);
  CHECK(b.last_switch()->cause == Cause::kHoldTimeout);
  CHECK(b.last_switch()->t_ns == t_hold + kNsPerS + kStep);
}

TEST_CASE("land request lands; a second stops the motors; the gate sends kStop") {
  Bench b;
  REQUIRE(b.fly());
  b.in.land_requests = 1;
  b.step();
  CHECK(b.out.mode == Mode::kLanding);
  CHECK(b.last_switch()->cause == Cause::kLandRequest);
  CHECK(b.out.setpoint.mode == SetpointMode::kRate);
  CHECK(b.out.setpoint.u[kThrust] > 0.0f);
  b.run_for(100 * kNsPerMs);
  b.in.land_requests = 2;
  b.step();
  CHECK(b.out.mode == Mode::kStopped);
  CHECK(b.last_switch()->cause == Cause::kStopRequest);
  CHECK(!b.out.motors_allowed);
  CHECK(b.out.setpoint.mode == SetpointMode::kStop);
  for (int c = 0; c < kControlDim; ++c) CHECK(b.out.setpoint.u[c] == 0.0f);
  // Latched: nothing brings the motors back.
  b.in.land_requests = 0;
  b.new_plan();
  b.run_for(200 * kNsPerMs);
  CHECK(b.out.mode == Mode::kStopped);
  CHECK(b.out.setpoint.mode == SetpointMode::kStop);
}

TEST_CASE("limits: rates and thrust clamped to the vehicle's") {
  Bench b;
  REQUIRE(b.fly());
  // A plan whose first step asks for 7 rad/s of roll rate and 1 N (limits 6 rad/s, 0.48 N) and
  // then undoes the roll; short enough that its path stays inside the fence.
  b.new_plan(0.0f);
  b.plan.value.u[0][kCmdP] = 7.0f;
  b.plan.value.u[0][kThrust] = 1.0f;
  b.plan.value.u[1][kCmdP] = -7.0f;
  b.step();
  REQUIRE(b.out.mode == Mode::kFlying);
  CHECK(b.out.setpoint.u[kCmdP] == doctest::Approx(b.params.max_rate_rp_rad_s));
  CHECK(b.out.setpoint.u[kThrust] == doctest::Approx(b.params.max_thrust_n()));
  CHECK(b.c.stats().limited_commands >= 1);
}

TEST_CASE("step() does not allocate") {
  Bench b;
  REQUIRE(b.fly());
  const long before = test::allocations();
  for (int k = 0; k < 200; ++k) {
    if (k % 10 == 0) b.new_plan();
    if (k == 50) b.in.estimate_valid = false;  // blind hold
    if (k == 100) b.in.land_requests = 1;      // landing
    b.step();
  }
  CHECK(test::allocations() == before);
  CHECK(b.out.mode == Mode::kLanding);
}

TEST_CASE("config validation names the key") {
  CommanderConfig c;
  CHECK(c.validate().empty());
  c.handback_plans = 0;
  CHECK(c.validate().find("handback_plans") != std::string::npos);
  c = CommanderConfig{};
  c.link_timeout_ms = 600.0;  // after the firmware's 500 ms level-out
  CHECK(c.validate().find("link_timeout_ms") != std::string::npos);
  c = CommanderConfig{};
  c.fence.margin_m = -0.1;
  CHECK(c.validate().find("fence_margin_m") != std::string::npos);
  c = CommanderConfig{};
  c.hover.max_tilt_rad = 2.0;
  CHECK(c.validate().find("max_tilt_rad") != std::string::npos);
  Commander cmd;
  c.fence.margin_m = 2.0;
  c.fence.floor_margin_m = 1.0;  // z: [1.0, 0.5] in the default arena: no box
  CHECK(cmd.configure(c, QuadParams{}, Arena{}) == Status::kInvalidArgument);
}

}  // namespace
}  // namespace pi2rh
