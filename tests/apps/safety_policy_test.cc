// The safety commander as the real-time pipeline's command policy (apps/safety_policy.h), on
// hand-built inputs: each phase's rule, the hand-back to the plan, the same-cycle hover on a late
// plan, the blind (attitude) hold on a stale estimate, the stop request, and notify-setpoint-stop
// once down in the stopping phase. The commander's own rules are tested in tests/safety; these
// check the mapping between the two layers. Also the attitude setpoint's wire form.
#include "apps/safety_policy.h"

#include <cmath>

#include <doctest/doctest.h>

#include "apps/crtp_encoder.h"
#include "drivers/crtp.h"

using namespace pi2rh;
using namespace pi2rh::flight;

namespace {

constexpr TimeNs kMs = kNsPerMs;
constexpr TimeNs kLink = 2 * kMs;

Task arena_task() {
  Task t;
  t.arena.x_min_m = t.arena.y_min_m = -2.5f;
  t.arena.x_max_m = t.arena.y_max_m = 2.5f;
  t.arena.z_max_m = 2.5f;
  t.n_waypoints = 2;
  const float w[2][3] = {{-1.f, 0.f, 1.f}, {1.f, 0.f, 1.f}};
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) t.waypoints_m[i][j] = w[i][j];
  return t;
}

// A hover plan starting at t0 whose roll rate grows by 0.001 rad/s a step (distinct commands per
// step, a path that stays at the hover point, well inside the fence).
Stamped<Plan> plan_at(TimeNs t0, const QuadParams& qp) {
  Stamped<Plan> p;
  p.measured_ns = t0;
  p.produced_ns = t0;
  p.value.t0_ns = t0;
  p.value.dt_ns = 20 * kMs;
  p.value.steps = 50;
  for (int i = 0; i < 50; ++i) {
    p.value.u[i][kCmdP] = 0.001f * static_cast<float>(i);
    p.value.u[i][kThrust] = static_cast<float>(qp.hover_thrust_n());
  }
  return p;
}

// A new estimate of the vehicle at rest at (0, 0, 1), its newest frame having arrived age ago;
// the commander's copy is for the effect instant of the step at now.
EstimateMsg estimate_at(TimeNs now, TimeNs age) {
  static std::uint64_t seq = 0;
  EstimateMsg e;
  e.seq = ++seq;
  e.valid = true;
  e.predicted[kPz] = e.at_tick[kPz] = e.cmd_predicted[kPz] = 1.0;
  e.cmd_target_ns = now + kLink;
  e.chain.frame_arrival_ns = now - age;
  return e;
}

PolicyInput input(TimeNs now, Phase phase, const EstimateMsg* e, const Stamped<Plan>* p,
                  rt::PlanTimeliness t = rt::PlanTimeliness::kOnTime) {
  PolicyInput in;
  in.now_ns = now;
  in.effect_ns = now + kLink;
  in.phase = phase;
  in.estimate = e;
  in.plan = p;
  in.timeliness = p ? t : rt::PlanTimeliness::kNoPlan;
  in.link_last_ack_ns = now - kMs;
  in.waypoint = 1;
  return in;
}

bool zero_thrust(const CommandDecision& d) {
  if (d.kind != CommandKind::kSetpoint || d.source != CommandSource::kZeroThrust) return false;
  for (int c = 0; c < kControlDim; ++c)
    if (d.u[c] != 0.f) return false;
  return true;
}

struct Rig {
  QuadParams qp;
  SafetyCommandPolicy policy;
  Rig() {
    SafetyPolicyConfig c;  // handback_plans 3, stale_ms 50, stop_after_ms 100
    std::string why;
    REQUIRE(policy.configure(c, qp, arena_task(), &why) == Status::kOk);
  }
};

}  // namespace

TEST_CASE("safety policy: arming and flying without an estimate send zero thrust, nothing starts") {
  Rig r;
  const TimeNs t = 1000 * kMs;
  CHECK(zero_thrust(r.policy.step(input(t, Phase::kArming, nullptr, nullptr))));
  CHECK(!r.policy.started());
  CHECK(zero_thrust(r.policy.step(input(t + 10 * kMs, Phase::kFlying, nullptr, nullptr))));
  const EstimateMsg stale = estimate_at(t + 20 * kMs, 60 * kMs);  // older than stale_ms
  CHECK(zero_thrust(r.policy.step(input(t + 20 * kMs, Phase::kFlying, &stale, nullptr))));
  CHECK(!r.policy.started());
  CHECK(r.policy.down());
}

TEST_CASE(
    "safety policy: starts in hover-hold, hands back to the plan, hovers in the cycle a plan "
    "is late") {
  Rig r;
  TimeNs t = 1000 * kMs;
  std::vector<Stamped<Plan>> plans;
  plans.reserve(16);
  int flying_step = -1;
  for (int i = 0; i < 8 && flying_step < 0; ++i, t += 20 * kMs) {
    const EstimateMsg e = estimate_at(t, 8 * kMs);
    plans.push_back(plan_at(t - 19 * kMs, r.qp));  // now is 19 ms in, the effect 21 ms
    const CommandDecision d = r.policy.step(input(t, Phase::kFlying, &e, &plans.back()));
    CHECK(r.policy.started());
    CHECK(d.kind == CommandKind::kSetpoint);
    if (d.source == CommandSource::kPlan) {
      flying_step = i;
      // The plan's command for when this one takes effect, step (t + link - t0) / dt = 1 (not
      // step 0, which holds at now).
      CHECK(d.used == PlanUsed::kNewest);
      CHECK(d.u[kCmdP] == 0.001f);
      CHECK(d.u[kThrust] == plans.back().value.u[0][kThrust]);
      CHECK(r.policy.mode() == Mode::kFlying);
    } else {
      CHECK(d.source == CommandSource::kOther);  // the hover controller
      CHECK(r.policy.mode() == Mode::kHoverHold);
      // At rest at the hold point: about the hover thrust.
      CHECK(std::abs(d.u[kThrust] - r.qp.hover_thrust_n()) < 0.1 * r.qp.hover_thrust_n());
    }
  }
  // The start step's plan and the next two: three consecutive on-time plans (handback_plans).
  CHECK(flying_step == 2);
  CommanderEvent ev;
  REQUIRE(r.policy.pop_event(&ev));
  CHECK(ev.cause == Cause::kStart);
  REQUIRE(r.policy.pop_event(&ev));
  CHECK((ev.to == Mode::kFlying && ev.cause == Cause::kRecovered));

  // A later step of the same plan: its command for the later instant (two steps further).
  {
    const EstimateMsg e = estimate_at(t + 20 * kMs, 8 * kMs);
    const CommandDecision d = r.policy.step(input(t + 20 * kMs, Phase::kFlying, &e, &plans.back()));
    CHECK(d.source == CommandSource::kPlan);
    CHECK(d.u[kCmdP] == plans.back().value.at(t + 20 * kMs + kLink)[kCmdP]);
    CHECK(d.u[kCmdP] == 0.003f);  // (t + 22 ms) - (t - 39 ms) = 61 ms: step 3
  }
  // The newest plan is not on time: hover in this same step.
  t += 40 * kMs;
  const EstimateMsg e = estimate_at(t, 8 * kMs);
  const CommandDecision d =
      r.policy.step(input(t, Phase::kFlying, &e, &plans.back(), rt::PlanTimeliness::kLate));
  CHECK(d.source == CommandSource::kOther);
  CHECK(r.policy.mode() == Mode::kHoverHold);
  REQUIRE(r.policy.pop_event(&ev));
  CHECK((ev.from == Mode::kFlying && ev.to == Mode::kHoverHold && ev.cause == Cause::kDeadline));
}

TEST_CASE(
    "safety policy: a stale estimate flies the blind attitude hold; a stop request cuts the "
    "motors; down in the stopping phase, notify-setpoint-stop after stop_after_ms") {
  Rig r;
  TimeNs t = 1000 * kMs;
  const EstimateMsg fresh = estimate_at(t, 8 * kMs);
  const Stamped<Plan> p = plan_at(t, r.qp);
  (void)r.policy.step(input(t, Phase::kFlying, &fresh, &p));
  REQUIRE(r.policy.started());
  // The frames stop: 60 ms after the last one the estimate is stale.
  t += 60 * kMs;
  const EstimateMsg old = estimate_at(t, 60 * kMs);
  CommandDecision d = r.policy.step(input(t, Phase::kFlying, &old, &p));
  CHECK(d.kind == CommandKind::kAttitude);
  CHECK(d.source == CommandSource::kOther);
  CHECK(std::abs(d.u[kCmdP]) < 0.5f);  // roll and pitch angles within the blind tilt limit
  // The second signal's stop request: motors off now.
  t += 10 * kMs;
  PolicyInput in = input(t, Phase::kStopping, &old, &p);
  in.stop_request = true;
  d = r.policy.step(in);
  CHECK(zero_thrust(d));
  CHECK(r.policy.mode() == Mode::kStopped);
  CHECK(r.policy.down());
  // Zero thrust for stop_after_ms (100 ms) from the first such cycle, then notify-setpoint-stop.
  for (int i = 1; i <= 12; ++i) {
    in.now_ns = t + i * 10 * kMs;
    in.effect_ns = in.now_ns + kLink;
    d = r.policy.step(in);
    if (i < 10) {
      CHECK(zero_thrust(d));
    } else {
      CHECK(d.kind == CommandKind::kStop);
    }
  }
}

TEST_CASE("safety policy: stopping before the flight started sends zero thrust, then the stop") {
  Rig r;
  const TimeNs t = 1000 * kMs;
  CHECK(zero_thrust(r.policy.step(input(t, Phase::kStopping, nullptr, nullptr))));
  CHECK(zero_thrust(r.policy.step(input(t + 90 * kMs, Phase::kStopping, nullptr, nullptr))));
  CHECK(r.policy.step(input(t + 100 * kMs, Phase::kStopping, nullptr, nullptr)).kind ==
        CommandKind::kStop);
  CHECK(!r.policy.started());
}

TEST_CASE("safety policy config: ranges") {
  SafetyPolicyConfig c;
  CHECK(c.validate().empty());
  c.stale_ms = 5.0;
  CHECK(c.validate().find("stale_ms") != std::string::npos);
  c = SafetyPolicyConfig{};
  c.commander.handback_plans = 0;
  CHECK(!c.validate().empty());
}

TEST_CASE(
    "the attitude setpoint on the wire: type 11 with rate 0, angles in degrees; RPYT refuses") {
  Control u;
  u[kCmdP] = 0.1f;     // roll, rad
  u[kCmdQ] = -0.2f;    // pitch, rad (sent negated, as the rate form)
  u[kCmdR] = 0.3f;     // yaw rate, rad/s
  u[kThrust] = 0.25f;  // N
  crtp::ThrustScale scale;
  CrtpPacket pkt;
  REQUIRE(crtp::encode_attitude_setpoint(u, crtp::RateSetpointFormat::kManual, scale, pkt) ==
          Status::kOk);
  crtp::ManualFields f;
  REQUIRE(crtp::unpack_manual(pkt, f));
  CHECK(f.rate == 0);
  CHECK(f.roll == doctest::Approx(0.1 * 180.0 / M_PI).epsilon(1e-6));
  CHECK(f.pitch == doctest::Approx(0.2 * 180.0 / M_PI).epsilon(1e-6));
  CHECK(f.yaw_rate == doctest::Approx(0.3 * 180.0 / M_PI).epsilon(1e-6));
  // The rate form of the same control differs only in the flag.
  CrtpPacket rate;
  REQUIRE(crtp::encode_rate_setpoint(u, crtp::RateSetpointFormat::kManual, scale, rate) ==
          Status::kOk);
  crtp::ManualFields fr;
  REQUIRE(crtp::unpack_manual(rate, fr));
  CHECK(fr.rate == 1);
  CHECK(fr.thrust == f.thrust);
  CHECK(crtp::encode_attitude_setpoint(u, crtp::RateSetpointFormat::kRpyt, scale, pkt) ==
        Status::kInvalidArgument);
  u[kCmdP] = NAN;
  CHECK(crtp::encode_attitude_setpoint(u, crtp::RateSetpointFormat::kManual, scale, pkt) ==
        Status::kNonFinite);
  // The encoder: an attitude command on RPYT goes out as level rates with its yaw rate and thrust.
  CrtpCommandEncoder rpyt(crtp::RateSetpointFormat::kRpyt, scale);
  CommandMsg m;
  m.kind = CommandKind::kAttitude;
  m.u[kCmdP] = 0.1f;
  m.u[kCmdQ] = 0.1f;
  m.u[kCmdR] = 0.3f;
  m.u[kThrust] = 0.25f;
  REQUIRE(rpyt.encode(m, &pkt));
  crtp::RpytFields rf;
  REQUIRE(crtp::unpack_rpyt(pkt, rf));
  CHECK(rf.roll == 0.f);
  CHECK(rf.pitch == 0.f);
  CHECK(rf.yaw == doctest::Approx(-0.3 * 180.0 / M_PI).epsilon(1e-6));  // RPYT inverts yaw (§5.1)
}
