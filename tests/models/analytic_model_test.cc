#include "models/analytic_model.h"

#include <cmath>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

float hover_x_thrust(const AnalyticModel& m) { return m.p.hover_thrust_n(); }

TEST_CASE("hover is an equilibrium") {
  AnalyticModel m;
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  const float u[kControlDim] = {0, 0, 0, hover_x_thrust(m)};
  for (int i = 0; i < 50; ++i) m.step(x, u, 0.02f, nullptr);
  CHECK(x[kPz] == doctest::Approx(1.0f).epsilon(1e-6));
  for (int i = 0; i < kStateDim; ++i) {
    if (i == kPz) continue;
    CHECK(std::abs(x[i]) < 1e-6f);
  }
}

TEST_CASE("free fall with zero thrust follows explicit Euler under gravity") {
  AnalyticModel m;
  float x[kStateDim] = {};
  x[kPz] = 10.0f;
  const float u[kControlDim] = {0, 0, 0, 0};
  const int n = 50;
  const float dt = 0.02f;
  for (int i = 0; i < n; ++i) m.step(x, u, dt, nullptr);
  // Explicit Euler: v_n = -g n dt, z_n = z0 - g dt^2 n(n-1)/2.
  const float g = m.p.gravity_m_s2;
  CHECK(x[kVz] == doctest::Approx(-g * n * dt).epsilon(1e-5));
  CHECK(x[kPz] == doctest::Approx(10.0f - g * dt * dt * n * (n - 1) / 2.0f).epsilon(1e-5));
  CHECK(x[kPx] == 0.0f);
}

TEST_CASE("known attitude and thrust give the known acceleration") {
  AnalyticModel m;
  float x[kStateDim] = {};
  const float phi = 0.2f, theta = -0.3f, psi = 0.7f, f = 0.35f;
  x[kRoll] = phi;
  x[kPitch] = theta;
  x[kYaw] = psi;
  const float u[kControlDim] = {0, 0, 0, f};
  float xdot[kStateDim];
  m.derivative(x, u, xdot);
  const float a = f / m.p.mass_kg;
  // R e3 for Z-Y-X: (c_psi s_th c_phi + s_psi s_phi, s_psi s_th c_phi - c_psi s_phi, c_th c_phi).
  const float ax =
      a * (std::cos(psi) * std::sin(theta) * std::cos(phi) + std::sin(psi) * std::sin(phi));
  const float ay =
      a * (std::sin(psi) * std::sin(theta) * std::cos(phi) - std::cos(psi) * std::sin(phi));
  const float az = a * std::cos(theta) * std::cos(phi) - m.p.gravity_m_s2;
  CHECK(xdot[kVx] == doctest::Approx(ax).epsilon(1e-5));
  CHECK(xdot[kVy] == doctest::Approx(ay).epsilon(1e-5));
  CHECK(xdot[kVz] == doctest::Approx(az).epsilon(1e-5));
  // Pure pitch: positive theta tilts thrust toward +x (nose down, forward flight).
  float x2[kStateDim] = {};
  x2[kPitch] = 0.1f;
  m.derivative(x2, u, xdot);
  CHECK(xdot[kVx] > 0.0f);
  CHECK(std::abs(xdot[kVy]) < 1e-7f);
}

TEST_CASE("rates follow the commanded rate with gain 25") {
  AnalyticModel m;
  float x[kStateDim] = {};
  const float u[kControlDim] = {1.0f, -2.0f, 0.5f, m.p.hover_thrust_n()};
  float xdot[kStateDim];
  m.derivative(x, u, xdot);
  CHECK(xdot[kRateP] == doctest::Approx(25.0f));
  CHECK(xdot[kRateQ] == doctest::Approx(-50.0f));
  CHECK(xdot[kRateR] == doctest::Approx(12.5f));
  // With zero attitude the Euler rates equal the body rates.
  x[kRateP] = 0.3f;
  x[kRateQ] = -0.2f;
  x[kRateR] = 0.1f;
  m.derivative(x, u, xdot);
  CHECK(xdot[kRoll] == doctest::Approx(0.3f));
  CHECK(xdot[kPitch] == doctest::Approx(-0.2f));
  CHECK(xdot[kYaw] == doctest::Approx(0.1f));
}

TEST_CASE("clamp_control respects the limits") {
  QuadParams p;
  float u[kControlDim] = {100.f, -100.f, 50.f, 10.f};
  clamp_control(p, u);
  CHECK(u[kCmdP] == p.max_rate_rp_rad_s);
  CHECK(u[kCmdQ] == -p.max_rate_rp_rad_s);
  CHECK(u[kCmdR] == p.max_rate_yaw_rad_s);
  CHECK(u[kThrust] == doctest::Approx(p.max_thrust_n()));
}

}  // namespace
}  // namespace pi2rh
