// The commander step (safety/commander.h), part 2: mocap faults (stale, frozen, diverged, back
// again), touchdown, link loss, the trapped report, and a ground start flown on the analytic
// model. The bench steps every 2 ms.
#include <cmath>

#include <doctest/doctest.h>

#include "models/rigid_body.h"
#include "safety/commander.h"
#include "tests/safety/commander_bench.h"

namespace pi2rh {
namespace {

using test::Bench;
using test::kStep;

TEST_CASE("estimates slower than the steps: taken at their instant, dead-reckoned in between") {
  // Flying level at the weight, the estimate says: at rest at x = 0 at 10 ms before now, moving
  // at 1 m/s along x. A new seq is advanced to now on the dead reckoning (+1 cm), the same seq
  // again is not taken again (the state moves on by 2 mm a step); the hold that a late plan starts
  // begins where the commander's state is, so its reference shows it.
  Bench b;
  REQUIRE(b.fly());
  State x;
  x[kPz] = 1.0;
  x[kVx] = 1.0;
  b.in.estimate = x;
  b.in.estimate_seq = 7;
  b.in.estimate_ns = b.t - 10 * kNsPerMs;
  b.in.plan_on_time = false;  // hover-hold in this step: the reference starts at the state
  b.step();
  REQUIRE(b.out.mode == Mode::kHoverHold);
  // Level at the weight: x = 0.010 m after 10 ms at 1 m/s (less 0.3/s + 0.069/m of drag: 3 um).
  CHECK(b.out.reference.p[0] == doctest::Approx(0.010).epsilon(0.01));
  CHECK(b.out.reference.v[0] == doctest::Approx(1.0).epsilon(0.01));
  // The next step, same seq: the reference moved on from its own start; a fresh reset to the
  // estimate (x = 0 at its instant, now 12 ms old) would also read 0.012, so give the second
  // estimate a different position and the same seq: it must be ignored.
  b.in.estimate[kPx] = 5.0;
  b.in.estimate_ns = b.t;
  b.step();
  CHECK(b.out.reference.p[0] < 0.1);  // not the ignored estimate's 5 m
  // A new seq with that position is taken.
  b.in.estimate_seq = 8;
  b.in.estimate[kPx] = 0.5;
  b.in.estimate[kVx] = 0.0;
  b.step();
  b.in.plan_on_time = true;
  CHECK(b.out.mode == Mode::kHoverHold);
  // The hold's reference does not jump to a new estimate (it is anchored where it began); the
  // state it compares against does, which the hover controller's command shows: far behind the
  // reference (0.5 m ahead of it), it tilts back hard.
  CHECK(b.out.setpoint.u[kCmdQ] < -1.0f);
}

TEST_CASE("the thrust gain is learned only from 0.2 s after the start") {
  // Estimates that climb at 5 m/s^2 more than any hover thrust explains (the vertical velocity up
  // 0.01 m/s a 2 ms step): learned from, they would raise the gain at once. For the first 0.2 s
  // (the estimator's settling, safety/commander.cc kGainSettleS) the gain stays exactly 1; after
  // it, it rises.
  Bench b;
  b.in.estimate_seq = 1;
  double vz = 0.0;
  auto estimate_step = [&]() {
    b.in.estimate[kVz] = vz;
    b.in.estimate_ns = b.t;
    ++b.in.estimate_seq;
    b.step();
    vz += 0.01;
  };
  while (b.t + kStep < s_to_ns(0.2)) estimate_step();
  CHECK(b.out.thrust_gain == 1.0);
  for (int k = 0; k < 10; ++k) estimate_step();
  CHECK(b.out.thrust_gain > 1.01);
}

TEST_CASE("a stale estimate: a blind hold in attitude mode, then a landing after the hold time") {
  Bench b;
  REQUIRE(b.fly());
  const TimeNs last_ok = b.t - kStep;
  b.in.estimate_valid = false;
  b.step();
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kMocapStale);
  CHECK(b.out.blind);
  // Blind: an angle-mode setpoint, level (the hold started at rest; the plan's 0.01 rad/s of roll
  // rate over the one dead-reckoned step leaves ~1e-6 rad), at the weight.
  CHECK(b.out.setpoint.mode == SetpointMode::kAttitude);
  CHECK(std::abs(b.out.setpoint.u[kCmdP]) < 1e-5);
  CHECK(std::abs(b.out.setpoint.u[kCmdQ]) < 1e-5);
  CHECK(b.out.setpoint.u[kThrust] ==
        doctest::Approx(b.params.mass_kg * b.params.gravity_m_s2).epsilon(1e-5));
  // Plans keep coming (made from older estimates): no hand-back while blind.
  for (int k = 0; k < 10; ++k) {
    b.new_plan();
    b.run_for(20 * kNsPerMs);
  }
  CHECK(b.out.mode == Mode::kHoverHold);
  // Landing at the first step more than mocap_stale_hold_s (0.5 s) after the last good estimate.
  while (b.out.mode == Mode::kHoverHold && b.t < 2 * kNsPerS) b.step();
  CHECK(b.out.mode == Mode::kLanding);
  CHECK(b.last_switch()->cause == Cause::kMocapLost);
  CHECK(b.last_switch()->t_ns == last_ok + 500 * kNsPerMs + kStep);
  CHECK(b.out.setpoint.mode == SetpointMode::kAttitude);
}

TEST_CASE("frozen mocap is treated as stale, a diverged estimator lands at once") {
  {
    Bench b;
    REQUIRE(b.fly());
    b.in.mocap_frozen = true;
    b.step();
    CHECK(b.out.mode == Mode::kHoverHold);
    CHECK(b.last_switch()->cause == Cause::kMocapStale);
    CHECK(b.out.blind);
  }
  {
    Bench b;
    REQUIRE(b.fly());
    b.in.estimator_diverged = true;
    b.step();
    CHECK(b.out.mode == Mode::kLanding);
    CHECK(b.last_switch()->cause == Cause::kEstimatorDiverged);
    CHECK(b.out.blind);  // a diverged estimate is not flown on
    CHECK(b.out.setpoint.mode == SetpointMode::kAttitude);
  }
}

TEST_CASE("the estimate back within the hold time: the hold restarts from it and hands back") {
  Bench b;
  REQUIRE(b.fly());
  b.in.estimate_valid = false;
  b.run_for(200 * kNsPerMs);
  CHECK(b.out.mode == Mode::kHoverHold);
  // The vehicle turns out to be 0.3 m away from where dead reckoning put it: the hold target
  // restarts from the estimate (at rest: the target is the estimate) instead of pulling it back.
  b.in.estimate_valid = true;
  b.in.estimate[kPx] += 0.3;
  b.step();
  CHECK(!b.out.blind);
  CHECK(b.out.setpoint.mode == SetpointMode::kRate);
  CHECK(b.out.hold_target_m[0] == doctest::Approx(b.in.estimate[kPx]).epsilon(1e-9));
  CHECK(b.out.mode == Mode::kHoverHold);
  CHECK(b.fly());
  CHECK(b.last_switch()->cause == Cause::kRecovered);
}

TEST_CASE("touchdown: at rest at the resting height for the confirm time, then motors off") {
  Bench b;
  REQUIRE(b.fly());
  b.in.land_requests = 1;
  b.step();
  REQUIRE(b.out.mode == Mode::kLanding);
  // The vehicle on the floor: tracked point at floor + radius (0.05 m), still.
  b.in.estimate[kPz] = b.c.touchdown_z();
  const TimeNs t_down = b.t;
  while (b.out.mode == Mode::kLanding && b.t < t_down + kNsPerS) b.step();
  CHECK(b.out.mode == Mode::kLanded);
  CHECK(b.last_switch()->cause == Cause::kTouchdown);
  // The condition first holds at t_down; touchdown when touchdown_confirm_s (0.2 s) has passed.
  CHECK(b.last_switch()->t_ns == t_down + 200 * kNsPerMs);
  CHECK(b.out.setpoint.mode == SetpointMode::kStop);
  CHECK(!b.out.motors_allowed);
  // Still moving down fast at that height is not touchdown.
  Bench m;
  REQUIRE(m.fly());
  m.in.land_requests = 1;
  m.in.estimate[kPz] = m.c.touchdown_z();
  m.in.estimate[kVz] = -0.3;
  m.run_for(kNsPerS);
  CHECK(m.out.mode == Mode::kLanding);
}

TEST_CASE("a blind landing stops the motors blind_touchdown_wait_s after its reference is down") {
  Bench b;
  REQUIRE(b.fly());
  b.in.estimator_diverged = true;  // lands at once, blind
  TimeNs t_floor = -1;
  while (b.out.mode != Mode::kLanded && b.t < 20 * kNsPerS) {
    b.step();
    if (t_floor < 0 && b.out.reference.p[2] <= b.c.touchdown_z()) t_floor = b.t - kStep;
  }
  REQUIRE(t_floor > 0);
  CHECK(b.out.mode == Mode::kLanded);
  // The conditions of a step see the reference of the step before (the reference steps after the
  // switch), so the wait starts one step after the output showed it down.
  CHECK(b.last_switch()->t_ns == t_floor + kStep + kNsPerS);
}

TEST_CASE("link loss is reported after the link timeout, and nothing else changes") {
  Bench b;
  REQUIRE(b.fly());
  // Acks every step so far.
  for (int k = 0; k < 20; ++k) {
    if (k % 10 == 0) b.new_plan();
    b.in.link_last_ack_ns = b.t;
    b.step();
  }
  CHECK(b.count(EventKind::kLinkLost) == 0);
  const TimeNs last_ack = b.in.link_last_ack_ns;
  for (int k = 0; k < 100; ++k) {
    if (k % 10 == 0) b.new_plan();
    b.step();
  }
  REQUIRE(b.count(EventKind::kLinkLost) == 1);
  for (const CommanderEvent& e : b.events) {
    if (e.kind == EventKind::kLinkLost) CHECK(e.t_ns == last_ack + 100 * kNsPerMs + kStep);
  }
  CHECK(b.out.link_lost);
  CHECK(b.out.mode == Mode::kFlying);  // the vehicle's own watchdogs are what acts
  b.in.link_last_ack_ns = b.t;
  b.step();
  CHECK(b.count(EventKind::kLinkRestored) == 1);
  CHECK(!b.out.link_lost);
  CHECK(b.c.stats().link_losses == 1);
}

TEST_CASE("no progress towards the goal for the timeout is reported as trapped, once") {
  CommanderConfig cfg;
  cfg.trap_time_s = 1.0;
  cfg.trap_progress_m = 0.2;
  Bench b(cfg);
  REQUIRE(b.fly());
  b.in.has_goal = true;
  b.in.goal.position_m[0] = 1.0f;  // 1 m ahead; the estimate does not move
  const TimeNs t0 = b.t;
  for (int k = 0; k < 1000; ++k) {
    if (k % 10 == 0) b.new_plan();
    b.step();
  }
  REQUIRE(b.count(EventKind::kTrapped) == 1);
  // The watch starts at the first step with the goal (t0) and fires at the first step a full
  // trap_time_s later without progress (control/progress_watch.h).
  for (const CommanderEvent& e : b.events) {
    if (e.kind == EventKind::kTrapped) CHECK(e.t_ns == t0 + kNsPerS);
  }
  CHECK(b.out.trapped);
  // 0.25 m of progress (more than trap_progress_m) clears it; a new stall reports again.
  b.in.estimate[kPx] = 0.25;
  b.step();
  CHECK(!b.out.trapped);
  b.run_for(1100 * kNsPerMs);
  CHECK(b.count(EventKind::kTrapped) == 2);
  CHECK(b.c.stats().trapped_reports == 2);
}

TEST_CASE("trap_time_s 0 turns the trapped report off") {
  CommanderConfig cfg;
  cfg.trap_time_s = 0.0;
  Bench b(cfg);
  REQUIRE(b.fly());
  b.in.has_goal = true;
  b.in.goal.position_m[0] = 1.0f;
  for (int k = 0; k < 1500; ++k) {  // 3 s at the bench's 2 ms step, the estimate still
    if (k % 10 == 0) b.new_plan();
    b.step();
  }
  CHECK(b.count(EventKind::kTrapped) == 0);
  CHECK(!b.out.trapped);
}

// The analytic model flown by the commander's own setpoints, for the ground start.
struct Vehicle {
  State x;
  void step(const Setpoint& sp, double dt) {
    const QuadParams p;
    double rates[3] = {0, 0, 0};
    double thrust = 0.0;
    if (sp.mode == SetpointMode::kRate) {
      for (int i = 0; i < 3; ++i) rates[i] = sp.u[kCmdP + i];
      thrust = sp.u[kThrust];
    }
    double dx[kStateDim];
    rigid_body_derivative<double>(x.v, rates, thrust, p.mass_kg, p.gravity_m_s2, p.rate_gain_per_s,
                                  nullptr, dx);
    for (int i = 0; i < kStateDim; ++i) x[i] += dt * dx[i];
    if (x[kPz] < 0.05) {  // resting on the floor
      x[kPz] = 0.05;
      if (x[kVz] < 0) x[kVz] = 0;
    }
  }
};

TEST_CASE("a ground start: arm, take off to the height, hold, then fly the optimizer") {
  CommanderConfig cfg;
  cfg.takeoff_height_m = 1.0;
  Bench b(cfg, false, 0.05);
  b.step();
  CHECK(b.out.mode == Mode::kIdle);
  CHECK(b.out.setpoint.mode == SetpointMode::kStop);
  b.in.arm_request = true;
  b.step();
  CHECK(b.out.mode == Mode::kArmed);
  CHECK(b.out.setpoint.mode == SetpointMode::kRate);  // the thrust unlock: zero thrust
  CHECK(b.out.setpoint.u[kThrust] == 0.0f);
  b.in.takeoff_request = true;
  Vehicle v;
  v.x = b.in.estimate;
  for (int k = 0; k < 5000 && b.out.mode != Mode::kHoverHold; ++k) {
    b.step();
    v.step(b.out.setpoint, 0.002);
    b.in.estimate = v.x;
  }
  REQUIRE(b.out.mode == Mode::kHoverHold);
  CHECK(b.last_switch()->cause == Cause::kTakeoffDone);
  CHECK(std::abs(v.x[kPz] - 1.0) < 0.1);  // the take-off condition's 10 cm
  // At the take-off height: inside the fence (floor margin 0.2 m), so plans hand back.
  CHECK(b.fly());
}

TEST_CASE("armed without take-off for the preflight timeout goes back to idle") {
  CommanderConfig cfg;
  cfg.armed_timeout_s = 1.0;
  Bench b(cfg, false, 0.05);
  b.in.arm_request = true;
  b.step();
  REQUIRE(b.out.mode == Mode::kArmed);
  const TimeNs t_arm = b.t - kStep;
  b.in.arm_request = false;
  while (b.out.mode == Mode::kArmed && b.t < 3 * kNsPerS) b.step();
  CHECK(b.out.mode == Mode::kIdle);
  CHECK(b.last_switch()->cause == Cause::kArmedTimeout);
  CHECK(b.last_switch()->t_ns == t_arm + kNsPerS + kStep);
  // Arming needs a usable estimate.
  b.in.estimate_valid = false;
  b.in.arm_request = true;
  b.run_for(100 * kNsPerMs);
  CHECK(b.out.mode == Mode::kIdle);
}

}  // namespace
}  // namespace pi2rh
