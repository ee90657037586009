// The truth simulator's fault pulse (TruthGust) and the impact velocity of a contact.
#include <cmath>

#include <doctest/doctest.h>

#include "sim/truth_sim.h"

namespace pi2rh {
namespace {

const QuadParams kParams;

Arena open_sky() {
  Arena a;
  a.x_min_m = a.y_min_m = -1e6f;
  a.x_max_m = a.y_max_m = a.z_max_m = 1e6f;
  a.floor_z_m = -1e6f;
  return a;
}

Control hover() {
  Control u;
  u[kThrust] = kParams.hover_thrust_n();
  return u;
}

TEST_CASE("a gust is a force pulse: dv = F T / m during it, nothing before or after") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.gust.start_s = 0.1;
  c.gust.duration_s = 0.2;
  c.gust.force_n[1] = 0.058;  // 2 m/s^2 on 29 g
  TruthSim s;
  REQUIRE(s.configure(c, kParams, open_sky()) == Status::kOk);
  State x0;
  x0[kPz] = 1.0;
  s.reset(1, x0);
  for (int k = 0; k < 50; ++k) s.step(hover(), 0.002);  // to 0.1 s
  CHECK(std::abs(s.state()[kVy]) < 1e-9);
  for (int k = 0; k < 100; ++k) s.step(hover(), 0.002);  // the pulse: 0.1 .. 0.3 s
  // Level at hover thrust, only the pulse accelerates: 0.058 / 0.029 x 0.2 = 0.4 m/s, and
  // 2 x 0.2^2 / 2 = 0.04 m. Up to the float hover thrust's rounding (1e-8 m/s^2).
  CHECK(s.state()[kVy] == doctest::Approx(0.058 / kParams.mass_kg * 0.2).epsilon(1e-6));
  CHECK(s.state()[kPy] == doctest::Approx(0.5 * 0.058 / kParams.mass_kg * 0.04).epsilon(1e-6));
  const double vy = s.state()[kVy];
  for (int k = 0; k < 100; ++k) s.step(hover(), 0.002);
  CHECK(s.state()[kVy] == doctest::Approx(vy).epsilon(1e-9));
  CHECK(std::abs(s.state()[kVx]) < 1e-9);
}

TEST_CASE("a gust is validated") {
  TruthSimConfig c;
  c.gust.force_n[0] = 0.6;
  CHECK(c.validate().find("gust.force_n") != std::string::npos);
  c = TruthSimConfig{};
  c.gust.duration_s = -1.0;
  CHECK(c.validate().find("gust.duration_s") != std::string::npos);
  CHECK(TruthSimConfig::ideal().gust.duration_s == 0.0);
}

TEST_CASE("a contact records the velocity it happened at") {
  TruthSimConfig c = TruthSimConfig::ideal();
  Arena a;  // floor at 0, vehicle radius 0.05
  TruthSim s;
  REQUIRE(s.configure(c, kParams, a) == Status::kOk);
  State x0;
  x0[kPz] = 0.5;
  x0[kVx] = 0.3;
  s.reset(1, x0);
  Control off;  // no thrust: free fall from 0.5 m to the 0.05 m contact height
  for (int k = 0; k < 500 && s.contact() == Contact::kNone; ++k) s.step(off, 0.002);
  REQUIRE(s.contact() == Contact::kFloor);
  // v = -sqrt(2 g 0.45) at the contact height, overshot by at most one 1 ms substep of g.
  const double v = -std::sqrt(2.0 * kParams.gravity_m_s2 * 0.45);
  CHECK(s.contact_event().impact_velocity_m_s[2] ==
        doctest::Approx(v).epsilon(kParams.gravity_m_s2 * 1e-3 / std::abs(v)));
  CHECK(s.contact_event().impact_velocity_m_s[0] == doctest::Approx(0.3));
  CHECK(s.state()[kVz] == 0.0);  // the vehicle itself stopped
}

}  // namespace
}  // namespace pi2rh
