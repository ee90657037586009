// The hover controller and its references tuned on the truth simulator's Crazyflie: the commander
// holds the realistic vehicle (sim/truth_sim.h defaults, behind the simulated firmware) from
// flight-like states, seeing the true state as its estimate. The 0.1 m bound is the issue's
// requirement for a hold; the seeds are the first five.
#include <algorithm>
#include <cmath>

#include <doctest/doctest.h>

#include "safety/commander.h"
#include "sim/sim_firmware.h"
#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

struct HoldResult {
  double max_dev_m = 0.0;  // |truth - reference| over the hold
  double final_from_target = 0.0;
  double final_speed = 0.0;
  Contact contact = Contact::kNone;
};

// The vehicle at 1 m moving at v0 along x with the tilt that accelerates it at a0 (the
// optimizer's typical state), then the commander holds for `seconds` without plans.
HoldResult hold(std::uint64_t seed, double v0, double a0, double seconds) {
  const QuadParams qp;
  Arena big;  // room to brake in
  big.x_min_m = big.y_min_m = -20.0f;
  big.x_max_m = big.y_max_m = 20.0f;
  big.z_max_m = 5.0f;
  TruthSim truth;
  REQUIRE(truth.configure(TruthSimConfig{}, qp, big) == Status::kOk);
  State x0;
  x0[kPx] = -10.0;
  x0[kPz] = 1.0;
  x0[kVx] = v0;
  x0[kPitch] = std::atan(a0 / qp.gravity_m_s2);
  truth.reset(seed, x0);
  SimFirmware fw;
  REQUIRE(fw.configure(SimFirmwareConfig{}) == Status::kOk);
  Setpoint sp0;
  sp0.mode = SetpointMode::kRate;
  sp0.u[kThrust] =
      static_cast<float>(truth.true_mass_kg() * qp.gravity_m_s2 / std::cos(x0[kPitch]));
  fw.reset(seed, 0, sp0);
  Commander c;
  REQUIRE(c.configure(CommanderConfig{}, qp, big) == Status::kOk);
  c.reset(0, Commander::Start::kAirborne, &x0);
  HoldResult r;
  CommanderOutput out;
  const TimeNs dt = 2 * kNsPerMs;
  for (TimeNs t = 0; t < s_to_ns(seconds); t += dt) {
    CommanderInput in;
    in.now_ns = t;
    in.estimate = truth.state();
    in.estimate_valid = true;
    c.step(in, &out);
    REQUIRE(out.mode == Mode::kHoverHold);
    double d2 = 0.0;
    for (int i = 0; i < 3; ++i) d2 += std::pow(truth.state()[kPx + i] - out.reference.p[i], 2);
    r.max_dev_m = std::max(r.max_dev_m, std::sqrt(d2));
    fw.on_setpoint(t, out.setpoint);
    truth.step(fw.rate_command(t, truth.state()), 0.002);
    if (truth.contact() != Contact::kNone) break;
  }
  double d2 = 0.0, v2 = 0.0;
  for (int i = 0; i < 3; ++i) {
    d2 += std::pow(truth.state()[kPx + i] - out.hold_target_m[i], 2);
    v2 += std::pow(truth.state()[kVx + i], 2);
  }
  r.final_from_target = std::sqrt(d2);
  r.final_speed = std::sqrt(v2);
  r.contact = truth.contact();
  return r;
}

TEST_CASE("a hold from rest stays within 0.1 m of its point") {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    CAPTURE(seed);
    const HoldResult r = hold(seed, 0.0, 0.0, 5.0);
    CHECK(r.contact == Contact::kNone);
    CHECK(r.max_dev_m < 0.1);
    CHECK(r.final_from_target < 0.1);
  }
}

TEST_CASE("a hold engaged at 2 and 4 m/s while accelerating tracks its braking reference") {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    for (double v0 : {2.0, 4.0}) {
      CAPTURE(seed);
      CAPTURE(v0);
      // 4 m/s^2 forward, as when a stall catches the optimizer mid-manoeuvre.
      const HoldResult r = hold(seed, v0, 4.0, 5.0);
      CHECK(r.contact == Contact::kNone);
      CHECK(r.max_dev_m < 0.1);
      CHECK(r.final_from_target < 0.1);
      CHECK(r.final_speed < 0.3);  // at rest, up to the rate disturbance's wobble
    }
  }
}

}  // namespace
}  // namespace pi2rh
