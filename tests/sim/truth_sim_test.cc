#include "sim/truth_sim.h"

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

#include <doctest/doctest.h>

#include "models/analytic_model.h"
#include "tests/common/alloc_counter.h"
#include "tests/core/arena_sweep.h"

namespace pi2rh {
namespace {

// doctest::Approx adds 1 to the scale of its tolerance, which makes it absolute for small values;
// this comparison is purely relative.
doctest::Approx rel(double v, double eps) { return doctest::Approx(v).epsilon(eps).scale(0.0); }

const QuadParams kParams;
const double kG = kParams.gravity_m_s2;
const double kM = kParams.mass_kg;
const double kHover = kM * kG;

// Same bits in every element (NaN-safe, unlike ==).
bool bit_identical(const State& a, const State& b) {
  for (int i = 0; i < kStateDim; ++i) {
    if (std::bit_cast<std::uint64_t>(a[i]) != std::bit_cast<std::uint64_t>(b[i])) return false;
  }
  return true;
}

// Controls are float: expectations use the value the simulator actually receives.
double f32(double v) { return static_cast<double>(static_cast<float>(v)); }

TruthSim make(const TruthSimConfig& c, const State& x0, std::uint64_t seed = 1,
              const Arena& a = {}) {
  TruthSim s;
  REQUIRE(s.configure(c, kParams, a) == Status::kOk);
  s.reset(seed, x0);
  return s;
}

State at_height(double z) {
  State x;
  x[kPz] = z;
  return x;
}

Control cmd(double p, double q, double r, double f) {
  Control u;
  u[kCmdP] = static_cast<float>(p);
  u[kCmdQ] = static_cast<float>(q);
  u[kCmdR] = static_cast<float>(r);
  u[kThrust] = static_cast<float>(f);
  return u;
}

// An arena nothing reaches.
Arena open_sky() {
  Arena a;
  a.x_min_m = a.y_min_m = -1e6f;
  a.x_max_m = a.y_max_m = a.z_max_m = 1e6f;
  a.floor_z_m = -1e6f;
  return a;
}

TEST_CASE("ideal() follows the analytic model") {
  State x0;
  x0[kPz] = 1.0;
  x0[kVx] = 0.3;
  x0[kVy] = -0.2;
  x0[kRoll] = 0.1;
  x0[kPitch] = -0.05;
  x0[kYaw] = 0.3;
  x0[kRateP] = 0.2;
  x0[kRateQ] = -0.1;
  x0[kRateR] = 0.05;
  TruthSim sim = make(TruthSimConfig::ideal(), x0, 1, open_sky());

  // Reference: the float analytic model's derivative, RK4 at 1 ms.
  AnalyticModel model;
  float y[kStateDim];
  for (int i = 0; i < kStateDim; ++i) y[i] = static_cast<float>(x0[i]);
  for (int k = 0; k < 50; ++k) {
    const Control u = cmd(1.5 * std::sin(0.7 * k), -1.2 * std::cos(0.45 * k),
                          0.8 * std::sin(0.3 * k + 1.0), kHover * (1.0 + 0.2 * std::sin(0.5 * k)));
    sim.step(u, 0.02);
    for (int s = 0; s < 20; ++s) {
      const float h = 0.001f;
      float k1[kStateDim], k2[kStateDim], k3[kStateDim], k4[kStateDim], t[kStateDim];
      model.derivative(y, u.v, k1);
      for (int i = 0; i < kStateDim; ++i) t[i] = y[i] + 0.5f * h * k1[i];
      model.derivative(t, u.v, k2);
      for (int i = 0; i < kStateDim; ++i) t[i] = y[i] + 0.5f * h * k2[i];
      model.derivative(t, u.v, k3);
      for (int i = 0; i < kStateDim; ++i) t[i] = y[i] + h * k3[i];
      model.derivative(t, u.v, k4);
      for (int i = 0; i < kStateDim; ++i)
        y[i] += h / 6.0f * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
  }
  CHECK(sim.time_s() == rel(1.0, 1e-12));
  // The reference runs in float (and float sin/cos polynomials): ~1e-6 of rounding over 1000 steps.
  const State& x = sim.state();
  for (int i = kPx; i <= kPz; ++i) CHECK(std::abs(x[i] - y[i]) < 1e-4);
  for (int i = kVx; i <= kVz; ++i) CHECK(std::abs(x[i] - y[i]) < 1e-4);
  for (int i = kRoll; i <= kRateR; ++i) CHECK(std::abs(x[i] - y[i]) < 1e-4);
  // The command sequence is not trivial: the vehicle moved and turned.
  CHECK(std::abs(x[kPx] - x0[kPx]) + std::abs(x[kPy] - x0[kPy]) > 0.1);
  CHECK(std::abs(x[kYaw] - x0[kYaw]) > 0.05);
  CHECK(sim.thrust_gain() == 1.0);
}

TEST_CASE("hover with the right thrust stays put") {
  // The float thrust command is m g rounded to float: a residual |a| = |f32(m g) / m - g| < 1e-6
  // m/s^2, i.e. < 1.25e-5 m over 5 s. Everything else stays exactly zero.
  auto check_hover = [&](const TruthSim& sim) {
    CHECK(std::abs(f32(kHover) / kM - kG) < 1e-6);
    CHECK(std::abs(sim.state()[kPz] - 1.0) < 1.25e-5);
    CHECK(std::abs(sim.state()[kVz]) < 5e-6);
    for (int i = 0; i < kStateDim; ++i) {
      if (i != kPz && i != kVz) CHECK(sim.state()[i] == 0.0);
    }
  };
  SUBCASE("ideal") {
    TruthSim sim = make(TruthSimConfig::ideal(), at_height(1.0));
    for (int k = 0; k < 250; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
    check_hover(sim);
  }
  SUBCASE("deterministic effects that vanish at hover: motor lag, drag, limits, bandwidth") {
    TruthSimConfig c;
    c.thrust_gain.sigma = 0.0;
    c.battery_sag.rate_per_s = 0.0;
    c.rate_loop.gyro_noise_rad_s = 0.0;
    c.rate_loop.gyro_bias_sigma_rad_s = 0.0;
    c.rate_loop.disturbance_rad_s = 0.0;
    c.drag.linear_n_s_m[2] = 0.0;  // the residual sink above would meet vertical drag
    c.drag.quadratic_n_s2_m2[2] = 0.0;
    TruthSim sim = make(c, at_height(1.0));
    for (int k = 0; k < 250; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
    check_hover(sim);
  }
}

// First time (1 ms resolution) at which f() crosses `level` going in direction `up`.
template <typename F>
double crossing_time(TruthSim& sim, const Control& u, double level, bool up, F f) {
  for (int k = 0; k < 2000; ++k) {
    sim.step(u, 0.001);
    if (up ? f() >= level : f() <= level) return sim.time_s();
  }
  return -1.0;
}

TEST_CASE("motor lag delays the thrust response by about tau") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.motor_lag = TruthMotorLag{};
  const double df = 0.1;
  TruthSim sim = make(c, at_height(1.0));
  CHECK(sim.actual_thrust_n() == rel(kHover, 1e-9));
  const double t_up =
      crossing_time(sim, cmd(0, 0, 0, kHover + df), kHover + (1 - std::exp(-1.0)) * df, true,
                    [&] { return sim.actual_thrust_n(); });
  CHECK(t_up == rel(c.motor_lag.tau_up_s, 0.08));  // 1 ms resolution on 12.5 ms

  // Velocity lags the lag-free response by df/m * tau once t >> tau.
  TruthSim lag = make(c, at_height(1.0));
  TruthSim none = make(TruthSimConfig::ideal(), at_height(1.0));
  for (int k = 0; k < 15; ++k) {
    lag.step(cmd(0, 0, 0, kHover + df), 0.02);
    none.step(cmd(0, 0, 0, kHover + df), 0.02);
  }
  const double expected =
      df / kM * c.motor_lag.tau_up_s * (1.0 - std::exp(-0.3 / c.motor_lag.tau_up_s));
  CHECK(none.state()[kVz] - lag.state()[kVz] == rel(expected, 1e-6));

  // Down steps use tau_down.
  TruthSim down = make(c, at_height(1.0));
  const double t_down =
      crossing_time(down, cmd(0, 0, 0, kHover - df), kHover - (1 - std::exp(-1.0)) * df, false,
                    [&] { return down.actual_thrust_n(); });
  CHECK(t_down == rel(c.motor_lag.tau_down_s, 0.05));
}

// The draws' statistics: tests/sim/truth_sim_noise_test.cc.
TEST_CASE("thrust gain: drawn per flight from the seed, scales the thrust") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.thrust_gain = TruthThrustGain{};
  c.thrust_gain.sigma = 0.1;
  TruthSim sim = make(c, at_height(1.0), 7);
  const double g0 = sim.thrust_gain_draw();
  CHECK(g0 != 1.0);
  const double f = 0.35;
  sim.step(cmd(0, 0, 0, f), 0.1);
  CHECK(sim.state()[kVz] / 0.1 == rel(g0 * f32(f) / kM - kG, 1e-9));
}

TEST_CASE("battery sag lowers the thrust over time") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.battery_sag = TruthBatterySag{};
  c.battery_sag.rate_per_s = 0.01;
  c.battery_sag.floor = 0.5;
  TruthSim sim = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 100; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
  CHECK(sim.thrust_gain() == rel(0.98, 1e-12));
  // a_z = (1 - rate t) F / m - g  =>  v_z(T) = (F/m - g) T - rate F/m T^2 / 2 (RK4 exact here).
  const double fm = f32(kHover) / kM;
  CHECK(sim.state()[kVz] == rel((fm - kG) * 2.0 - 0.01 * fm * 2.0 * 2.0 / 2.0, 1e-9));
  CHECK(sim.actual_thrust_n() == rel(0.98 * f32(kHover), 1e-12));

  c.battery_sag.rate_per_s = 0.05;
  c.battery_sag.floor = 0.85;
  TruthSim floored = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 200; ++k) floored.step(cmd(0, 0, 0, kHover), 0.02);  // 1 - 0.05 t < 0.85
  CHECK(floored.thrust_gain() == rel(0.85, 1e-9));

  c.battery_sag.shape = SagShape::kExponential;
  c.battery_sag.floor = 0.8;
  c.battery_sag.rate_per_s = 0.04;  // time constant (1 - floor) / rate = 5 s
  TruthSim expo = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 250; ++k) expo.step(cmd(0, 0, 0, kHover), 0.02);
  CHECK(expo.thrust_gain() == rel(0.8 + 0.2 * std::exp(-1.0), 1e-9));
}

TEST_CASE("drag acts in the body frame against the velocity") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.drag = TruthDrag{};
  const TruthDrag& d = c.drag;

  SUBCASE("a moving level vehicle slows down, drag antiparallel to velocity") {
    State x0 = at_height(1.0);
    x0[kVx] = 2.0;
    x0[kVy] = -1.0;
    TruthSim sim = make(c, x0, 1, open_sky());
    double prev_speed = std::hypot(2.0, -1.0);
    for (int k = 0; k < 50; ++k) {
      const State before = sim.state();
      sim.step(cmd(0, 0, 0, kHover), 0.02);
      const double dvx = sim.state()[kVx] - before[kVx], dvy = sim.state()[kVy] - before[kVy];
      const double speed = std::hypot(sim.state()[kVx], sim.state()[kVy]);
      CHECK(speed < prev_speed);
      CHECK(dvx * before[kVx] + dvy * before[kVy] < 0.0);
      // x and y coefficients are equal: no sideways component (cross product ~ 0).
      CHECK(std::abs(dvx * before[kVy] - dvy * before[kVx]) < 1e-12);
      prev_speed = speed;
    }
    CHECK(prev_speed < 0.8 * std::hypot(2.0, -1.0));
  }

  SUBCASE("initial deceleration matches f_b = -(k1 + k2 |v_b|) .* v_b, rotated to the world") {
    State x0 = at_height(1.0);
    x0[kPitch] = 0.3;
    x0[kYaw] = 0.5;
    x0[kVx] = 2.0;
    x0[kVz] = 1.0;
    TruthSim sim = make(c, x0, 1, open_sky());
    const double h = 1e-5;
    sim.step(cmd(0, 0, 0, 0.0), h);  // thrust 0: only gravity and drag
    // R = Rz(psi) Ry(theta) for phi = 0.
    const double ct = std::cos(0.3), st = std::sin(0.3), cp = std::cos(0.5), sp = std::sin(0.5);
    const double r[3][3] = {{cp * ct, -sp, cp * st}, {sp * ct, cp, sp * st}, {-st, 0.0, ct}};
    double vb[3], fb[3], fw[3];
    for (int i = 0; i < 3; ++i) vb[i] = r[0][i] * x0[kVx] + r[1][i] * x0[kVy] + r[2][i] * x0[kVz];
    const double speed = std::hypot(vb[0], vb[1], vb[2]);
    for (int i = 0; i < 3; ++i)
      fb[i] = -(d.linear_n_s_m[i] + d.quadratic_n_s2_m2[i] * speed) * vb[i];
    for (int i = 0; i < 3; ++i) fw[i] = r[i][0] * fb[0] + r[i][1] * fb[1] + r[i][2] * fb[2];
    const double ax = (sim.state()[kVx] - x0[kVx]) / h;
    const double ay = (sim.state()[kVy] - x0[kVy]) / h;
    const double az = (sim.state()[kVz] - x0[kVz]) / h;
    // Over 10 us the velocity (hence drag) changes by ~1e-5 relative.
    CHECK(ax == rel(fw[0] / kM, 1e-4));
    CHECK(ay == rel(fw[1] / kM, 1e-4));
    CHECK(az == rel(fw[2] / kM - kG, 1e-4));
    // World-frame drag would give ay = 0 here (vy = 0); body-frame drag with unequal x/z
    // coefficients does not.
    CHECK(std::abs(ay) > 0.005);
  }
}

TEST_CASE("rate loop bandwidth sets the rate rise time") {
  auto rise = [](const TruthSimConfig& c) {
    TruthSim sim = make(c, at_height(1.0));
    return crossing_time(sim, cmd(1.0, 0, 0, kHover), 1.0 - std::exp(-1.0), true,
                         [&] { return sim.state()[kRateP]; });
  };
  TruthSimConfig c = TruthSimConfig::ideal();
  CHECK(rise(c) == rel(1.0 / kParams.rate_gain_per_s, 0.03));
  c.rate_loop.bandwidth_per_s = TruthRateLoop{}.bandwidth_per_s;
  CHECK(rise(c) == rel(1.0 / c.rate_loop.bandwidth_per_s, 0.02));
}

TEST_CASE("rate saturation caps the rates") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.rate_loop.max_rate_rp_rad_s = TruthRateLoop{}.max_rate_rp_rad_s;
  c.rate_loop.max_rate_yaw_rad_s = TruthRateLoop{}.max_rate_yaw_rad_s;
  TruthSim sim = make(c, at_height(1.5));
  double max_p = 0, max_r = 0;
  for (int k = 0; k < 300; ++k) {
    sim.step(cmd(10.0, 0.0, -10.0, kHover), 0.001);
    max_p = std::max(max_p, std::abs(sim.state()[kRateP]));
    max_r = std::max(max_r, std::abs(sim.state()[kRateR]));
  }
  CHECK(max_p <= c.rate_loop.max_rate_rp_rad_s);
  CHECK(max_p > 0.99 * c.rate_loop.max_rate_rp_rad_s);
  CHECK(max_r <= c.rate_loop.max_rate_yaw_rad_s);
  CHECK(max_r > 0.99 * c.rate_loop.max_rate_yaw_rad_s);
}

TEST_CASE("angular acceleration limit") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.rate_loop.max_accel_rp_rad_s2 = TruthRateLoop{}.max_accel_rp_rad_s2;
  c.rate_loop.max_accel_yaw_rad_s2 = TruthRateLoop{}.max_accel_yaw_rad_s2;
  TruthSim sim = make(c, at_height(1.5));
  // Unlimited: 25 * 20 = 500 > 380 rad/s^2 (roll) and 25 * 3 = 75 > 45 (yaw) throughout 10 ms.
  sim.step(cmd(20.0, 0.0, 3.0, kHover), 0.01);
  CHECK(sim.state()[kRateP] == rel(c.rate_loop.max_accel_rp_rad_s2 * 0.01, 1e-9));
  CHECK(sim.state()[kRateR] == rel(c.rate_loop.max_accel_yaw_rad_s2 * 0.01, 1e-9));
}

TEST_CASE("thrust limit, true mass and wind") {
  SUBCASE("thrust is clamped to [0, max_thrust_n]") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.thrust_limit = TruthThrustLimit{};
    TruthSim sim = make(c, at_height(1.0));
    sim.step(cmd(0, 0, 0, 1.0), 0.1);
    CHECK(sim.state()[kVz] / 0.1 == rel(c.thrust_limit.max_thrust_n / kM - kG, 1e-9));
    TruthSim neg = make(c, at_height(1.0));
    neg.step(cmd(0, 0, 0, -0.2), 0.1);
    CHECK(neg.state()[kVz] / 0.1 == rel(-kG, 1e-9));
  }
  SUBCASE("a heavier true vehicle sinks under the model's hover thrust") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.mass.mass_kg = 0.032;
    TruthSim sim = make(c, at_height(1.0));
    CHECK(sim.true_mass_kg() == c.mass.mass_kg);
    sim.step(cmd(0, 0, 0, kHover), 0.1);
    CHECK(sim.state()[kVz] / 0.1 == rel(f32(kHover) / c.mass.mass_kg - kG, 1e-9));
  }
  SUBCASE("mean wind pushes (gust statistics: truth_sim_noise_test.cc)") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.wind.mean_force_n[0] = 0.01;
    c.wind.gust_sigma_n = 0.0;
    TruthSim steady = make(c, at_height(1.0), 1, open_sky());
    steady.step(cmd(0, 0, 0, kHover), 0.1);
    CHECK(steady.state()[kVx] / 0.1 == rel(0.01 / kM, 1e-9));
  }
}

TEST_CASE("noise: same seed bit-identical, different seeds differ") {
  auto run = [](const TruthSimConfig& c, std::uint64_t seed) {
    TruthSim sim = make(c, at_height(1.0), seed);
    for (int k = 0; k < 100; ++k)
      sim.step(cmd(0.5 * std::sin(0.1 * k), 0.3, -0.2, kHover * 1.02), 0.02);
    return sim.state();
  };
  const TruthSimConfig realistic;
  const State a = run(realistic, 1), b = run(realistic, 1), c = run(realistic, 2);
  CHECK(bit_identical(a, b));
  CHECK(!bit_identical(a, c));

  TruthSimConfig gyro_only = TruthSimConfig::ideal();
  gyro_only.rate_loop.gyro_noise_rad_s = TruthRateLoop{}.gyro_noise_rad_s;
  const State g1 = run(gyro_only, 1), g2 = run(gyro_only, 2);
  CHECK(std::abs(g1[kRoll] - g2[kRoll]) > 1e-6);

  const State i1 = run(TruthSimConfig::ideal(), 1), i2 = run(TruthSimConfig::ideal(), 2);
  CHECK(bit_identical(i1, i2));
}

TEST_CASE("contacts are reported with their kind, time and place, and the vehicle stops") {
  SUBCASE("floor") {
    TruthSim sim = make(TruthSimConfig::ideal(), at_height(0.5));
    for (int k = 0; k < 50; ++k) sim.step(cmd(0, 0, 0, 0.0), 0.02);
    const ContactEvent& e = sim.contact_event();
    CHECK(e.kind == Contact::kFloor);
    // Free fall from 0.5 m to the 0.05 m vehicle radius: t = sqrt(2 * 0.45 / g); 1 ms substeps.
    CHECK(std::abs(e.time_s - std::sqrt(2.0 * 0.45 / kG)) <= 0.0011);
    CHECK(e.position_m[2] < 0.05);
    CHECK(e.position_m[2] > 0.04);
    CHECK(sim.state()[kPz] == e.position_m[2]);
    CHECK(sim.state()[kVz] == 0.0);
  }
  SUBCASE("pole") {
    Arena a;
    a.n_obstacles = 1;
    a.obs_x_m[0] = 1.0f;
    a.obs_y_m[0] = 0.0f;
    a.obs_radius_m[0] = 0.1f;
    State x0 = at_height(1.0);
    x0[kVx] = 1.0;
    TruthSim sim = make(TruthSimConfig::ideal(), x0, 1, a);
    for (int k = 0; k < 60; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
    CHECK(sim.contact() == Contact::kObstacle);
    // Surface of pole + vehicle radius at x = 0.85, reached at 0.85 s.
    CHECK(sim.contact_event().time_s == rel(0.85, 0.002));
    CHECK(sim.contact_event().position_m[0] == rel(0.85, 0.002));
    const State stopped = sim.state();
    const double t = sim.time_s();
    for (int k = 0; k < 10; ++k) sim.step(cmd(1, 1, 1, 0.4), 0.02);
    CHECK(bit_identical(stopped, sim.state()));
    CHECK(sim.time_s() == rel(t + 0.2, 1e-9));
    CHECK(sim.contact_event().time_s == rel(0.85, 0.002));  // sticky
  }
  SUBCASE("wall and ceiling") {
    State x0 = at_height(1.0);
    x0[kPy] = 2.4;
    x0[kVy] = 1.0;
    TruthSim wall = make(TruthSimConfig::ideal(), x0);
    for (int k = 0; k < 10; ++k) wall.step(cmd(0, 0, 0, kHover), 0.02);
    CHECK(wall.contact() == Contact::kLeftArena);
    CHECK(wall.contact_event().position_m[1] == rel(2.5, 0.001));

    TruthSim up = make(TruthSimConfig::ideal(), at_height(2.4));
    for (int k = 0; k < 50; ++k) up.step(cmd(0, 0, 0, 0.45), 0.02);
    CHECK(up.contact() == Contact::kLeftArena);
  }
  SUBCASE("an initial state in contact is reported at time 0") {
    TruthSim sim = make(TruthSimConfig::ideal(), at_height(0.0));
    CHECK(sim.contact() == Contact::kFloor);
    CHECK(sim.contact_event().time_s == 0.0);
  }
  SUBCASE("no contact in open flight") {
    TruthSim sim = make(TruthSimConfig::ideal(), at_height(1.0));
    for (int k = 0; k < 50; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
    CHECK(sim.contact() == Contact::kNone);
  }
}

// A command with a NaN or infinite entry is what a broken controller sends. The vehicle keeps the
// last valid command (as the firmware keeps its last setpoint when no new one arrives,
// crazyflie-protocol.md §5.5) and the simulator counts it; no NaN reaches the state.
TEST_CASE("a non-finite command holds the last valid command, and is counted") {
  const double nan = std::nan(""), inf = std::numeric_limits<double>::infinity();
  const Control good = cmd(0.4, -0.3, 0.2, kHover * 1.05);
  const Control bad[] = {
      cmd(nan, -0.3, 0.2, kHover), cmd(0.4, inf, 0.2, kHover), cmd(0.4, -0.3, -inf, kHover),
      cmd(0, 0, 0, inf),           cmd(0, 0, 0, nan),          cmd(nan, nan, nan, nan)};
  // The realistic vehicle: noise, disturbance and lag all running, so the draws must line up too.
  TruthSim held = make(TruthSimConfig{}, at_height(1.0), 5, open_sky());
  TruthSim clean = make(TruthSimConfig{}, at_height(1.0), 5, open_sky());
  held.step(good, 0.1);
  clean.step(good, 0.1);
  for (const Control& u : bad) {
    held.step(u, 0.02);
    clean.step(good, 0.02);
  }
  CHECK(bit_identical(held.state(), clean.state()));
  for (int i = 0; i < kStateDim; ++i) CHECK(std::isfinite(held.state()[i]));
  CHECK(held.nonfinite_commands() == 6);
  CHECK(clean.nonfinite_commands() == 0);

  // Before any valid command the held one is what reset() assumes: zero rates and the true mass's
  // hover thrust. The ideal vehicle then hovers (to double rounding: m g / m - g ~ 1e-15).
  TruthSim fresh = make(TruthSimConfig::ideal(), at_height(1.0), 5, open_sky());
  for (int k = 0; k < 50; ++k) fresh.step(cmd(nan, nan, nan, nan), 0.02);
  CHECK(std::abs(fresh.state()[kPz] - 1.0) < 1e-12);
  for (int i = kVx; i <= kRateR; ++i) CHECK(std::abs(fresh.state()[i]) < 1e-12);
  CHECK(fresh.nonfinite_commands() == 50);
  fresh.reset(5, at_height(1.0));
  CHECK(fresh.nonfinite_commands() == 0);
}

TEST_CASE("contact agrees with core/arena.h on sweeps through poles, floor, ceiling and walls") {
  // The simulator reports a contact of the initial state at reset(); at every sweep point that is
  // the hand-derived kind (tests/core/arena_sweep.h), and the rollouts' float crash indicator
  // (arena_hit, used by the cost) agrees away from the boundaries.
  const Arena a = test::sweep_arena();
  TruthSim sim;
  REQUIRE(sim.configure(TruthSimConfig::ideal(), kParams, a) == Status::kOk);
  int seen[4] = {};
  for (const test::SweepLine& l : test::sweep_lines()) {
    CAPTURE(l.name);
    for (double s = l.s_min; s <= l.s_max + 1e-12; s += 0.002) {
      double margin;
      const Contact want = test::sweep_expected(l, s, &margin);
      State x;
      for (int i = 0; i < 3; ++i) x[kPx + i] = l.p0[i] + s * l.dir[i];
      sim.reset(1, x);
      CAPTURE(s);
      if (margin > 1e-9) {  // exactly at an interval end the answer depends on rounding
        CHECK(sim.contact() == want);
        ++seen[static_cast<int>(sim.contact())];
      }
      CHECK(sim.contact() == arena_contact<double>(a, x[kPx], x[kPy], x[kPz]));
      if (margin > 1e-5) {  // float positions round at ~1e-7 m
        CHECK(arena_hit<float>(a, static_cast<float>(x[kPx]), static_cast<float>(x[kPy]),
                               static_cast<float>(x[kPz])) == (sim.contact() != Contact::kNone));
      }
    }
  }
  for (int k = 0; k < 4; ++k) CHECK(seen[k] > 50);
}

TEST_CASE("config validation and lifecycle") {
  CHECK(TruthSimConfig{}.validate().empty());
  CHECK(TruthSimConfig::ideal().validate().empty());
  TruthSimConfig c;
  c.max_substep_s = 0.005;
  CHECK(c.validate().find("max_substep_s") != std::string::npos);
  TruthSim sim;
  CHECK(sim.configure(c, kParams, Arena{}) == Status::kInvalidArgument);
  sim.step(cmd(0, 0, 0, 1.0), 0.02);  // not configured: no effect
  CHECK(sim.time_s() == 0.0);
}

// One representative out-of-range value per key (the ranges and their reasons are in
// TruthSimConfig::validate()); each must be rejected with a message naming the key.
TEST_CASE("every config value is range-checked, and the message names the key") {
  struct Bad {
    const char* key;
    void (*set)(TruthSimConfig&);
  };
  const Bad bad[] = {
      {"max_substep_s", [](TruthSimConfig& c) { c.max_substep_s = 1e-9; }},
      {"max_substep_s", [](TruthSimConfig& c) { c.max_substep_s = std::nan(""); }},
      {"motor_lag.tau_up_s", [](TruthSimConfig& c) { c.motor_lag.tau_up_s = 5.0; }},
      {"motor_lag.tau_down_s", [](TruthSimConfig& c) { c.motor_lag.tau_down_s = 1e-5; }},
      {"thrust_gain.sigma", [](TruthSimConfig& c) { c.thrust_gain.sigma = 2.0; }},
      {"thrust_gain.sigma", [](TruthSimConfig& c) { c.thrust_gain.sigma = -0.1; }},
      {"thrust_gain.min_gain", [](TruthSimConfig& c) { c.thrust_gain.min_gain = 0.01; }},
      {"thrust_gain.max_gain", [](TruthSimConfig& c) { c.thrust_gain.max_gain = 50.0; }},
      {"battery_sag.rate_per_s", [](TruthSimConfig& c) { c.battery_sag.rate_per_s = 0.5; }},
      {"battery_sag.floor", [](TruthSimConfig& c) { c.battery_sag.floor = 0.1; }},
      {"battery_sag.shape",
       [](TruthSimConfig& c) { c.battery_sag.shape = static_cast<SagShape>(7); }},
      {"drag.linear_n_s_m", [](TruthSimConfig& c) { c.drag.linear_n_s_m[1] = 5.0; }},
      {"drag.quadratic_n_s2_m2", [](TruthSimConfig& c) { c.drag.quadratic_n_s2_m2[2] = 3.0; }},
      {"rate_loop.bandwidth_per_s", [](TruthSimConfig& c) { c.rate_loop.bandwidth_per_s = 1e5; }},
      {"rate_loop.max_rate_rp_rad_s",
       [](TruthSimConfig& c) { c.rate_loop.max_rate_rp_rad_s = 500.0; }},
      {"rate_loop.max_rate_yaw_rad_s",
       [](TruthSimConfig& c) { c.rate_loop.max_rate_yaw_rad_s = 0.001; }},
      {"rate_loop.max_accel_rp_rad_s2",
       [](TruthSimConfig& c) { c.rate_loop.max_accel_rp_rad_s2 = 1e7; }},
      {"rate_loop.max_accel_yaw_rad_s2",
       [](TruthSimConfig& c) { c.rate_loop.max_accel_yaw_rad_s2 = 0.01; }},
      {"rate_loop.gyro_noise_rad_s",
       [](TruthSimConfig& c) { c.rate_loop.gyro_noise_rad_s = 30.0; }},
      {"rate_loop.gyro_bias_sigma_rad_s",
       [](TruthSimConfig& c) { c.rate_loop.gyro_bias_sigma_rad_s = 10.0; }},
      {"rate_loop.disturbance_rad_s",
       [](TruthSimConfig& c) { c.rate_loop.disturbance_rad_s = 40.0; }},
      {"rate_loop.disturbance_time_constant_s",
       [](TruthSimConfig& c) { c.rate_loop.disturbance_time_constant_s = 1e-6; }},
      {"thrust_limit.max_thrust_n", [](TruthSimConfig& c) { c.thrust_limit.max_thrust_n = 100.0; }},
      {"thrust_limit.max_thrust_n", [](TruthSimConfig& c) { c.thrust_limit.max_thrust_n = 0.01; }},
      {"wind.mean_force_n", [](TruthSimConfig& c) { c.wind.mean_force_n[0] = 3.0; }},
      {"wind.gust_sigma_n", [](TruthSimConfig& c) { c.wind.gust_sigma_n = 2.0; }},
      {"wind.gust_time_constant_s", [](TruthSimConfig& c) { c.wind.gust_time_constant_s = 1e-6; }},
      {"mass.mass_kg", [](TruthSimConfig& c) { c.mass.mass_kg = 2.0; }},
      {"mass.mass_kg", [](TruthSimConfig& c) { c.mass.mass_kg = 0.001; }},
  };
  for (const Bad& b : bad) {
    const std::string key = b.key;
    CAPTURE(key);
    for (const TruthSimConfig& base : {TruthSimConfig{}, TruthSimConfig::ideal()}) {
      TruthSimConfig c = base;
      b.set(c);
      const std::string why = c.validate();
      CAPTURE(why);
      CHECK(why.find(b.key) != std::string::npos);
      TruthSim sim;
      CHECK(sim.configure(c, kParams, Arena{}) == Status::kInvalidArgument);
    }
  }
}

TEST_CASE("range edges are accepted") {
  TruthSimConfig c;
  c.max_substep_s = 0.002;
  c.motor_lag.tau_up_s = 0.002;
  c.motor_lag.tau_down_s = 0.2;
  c.thrust_gain.sigma = 0.3;
  c.battery_sag.rate_per_s = 0.05;
  c.battery_sag.floor = 0.5;
  c.drag.linear_n_s_m[0] = 0.1;
  c.drag.quadratic_n_s2_m2[0] = 0.05;
  c.rate_loop.bandwidth_per_s = 200.0;
  c.rate_loop.max_rate_rp_rad_s = 20.0;
  c.rate_loop.max_accel_rp_rad_s2 = 4000.0;
  c.rate_loop.gyro_noise_rad_s = 1.0;
  c.rate_loop.disturbance_time_constant_s = 10.0;
  c.thrust_limit.max_thrust_n = 2.0;
  c.wind.mean_force_n[2] = -0.2;
  c.wind.gust_sigma_n = 0.1;
  c.mass.mass_kg = 0.058;
  CHECK(c.validate() == "");
}

// The sim-config loader applies `ideal: true` and then the file's values; each value must act on
// its own, with no separate switch to forget (issue 8: such keys were silently ignored).
TEST_CASE("a value set on top of ideal() takes effect") {
  const TruthSimConfig ideal = TruthSimConfig::ideal();
  auto one_step = [](const TruthSimConfig& c, const Control& u, double dt, std::uint64_t seed = 7,
                     const State& x0 = at_height(1.0)) {
    TruthSim sim = make(c, x0, seed, open_sky());
    sim.step(u, dt);
    return sim;
  };
  SUBCASE("thrust_gain.sigma") {
    TruthSimConfig c = ideal;
    c.thrust_gain.sigma = 0.1;
    CHECK(make(c, at_height(1.0), 7).thrust_gain_draw() != 1.0);
  }
  SUBCASE("battery_sag.rate_per_s") {
    TruthSimConfig c = ideal;
    c.battery_sag.rate_per_s = 0.01;
    CHECK(one_step(c, cmd(0, 0, 0, kHover), 1.0).thrust_gain() == rel(0.99, 1e-12));
  }
  SUBCASE("motor_lag") {
    TruthSimConfig c = ideal;
    c.motor_lag.tau_up_s = 0.0125;
    c.motor_lag.tau_down_s = 0.025;
    // 1 ms into a 0.1 N step: 1 - exp(-1 / 12.5) = 7.7 % of it.
    CHECK(one_step(c, cmd(0, 0, 0, kHover + 0.1), 0.001).actual_thrust_n() < kHover + 0.01);
  }
  SUBCASE("drag") {
    TruthSimConfig c = ideal;
    c.drag.linear_n_s_m[0] = 0.01;
    State x0 = at_height(1.0);
    x0[kVx] = 1.0;
    CHECK(one_step(c, cmd(0, 0, 0, kHover), 0.1, 7, x0).state()[kVx] < 1.0 - 0.01);
  }
  SUBCASE("rate_loop.bandwidth_per_s") {
    TruthSimConfig c = ideal;
    c.rate_loop.bandwidth_per_s = 15.0;
    // p(10 ms) = 1 - exp(-k 0.01): 0.139 at 15 /s, 0.221 at the model's 25 /s.
    CHECK(one_step(c, cmd(1, 0, 0, kHover), 0.01).state()[kRateP] ==
          rel(1.0 - std::exp(-0.15), 1e-6));
  }
  SUBCASE("rate_loop.max_rate_rp_rad_s and max_rate_yaw_rad_s") {
    TruthSimConfig c = ideal;
    c.rate_loop.max_rate_rp_rad_s = 2.0;
    c.rate_loop.max_rate_yaw_rad_s = 1.0;
    const TruthSim sim = one_step(c, cmd(10, 0, -10, kHover), 1.0);
    CHECK(sim.state()[kRateP] == rel(2.0, 1e-6));
    CHECK(sim.state()[kRateR] == rel(-1.0, 1e-6));
  }
  SUBCASE("rate_loop.max_accel_rp_rad_s2") {
    TruthSimConfig c = ideal;
    c.rate_loop.max_accel_rp_rad_s2 = 100.0;
    CHECK(one_step(c, cmd(20, 0, 0, kHover), 0.01).state()[kRateP] == rel(1.0, 1e-9));
  }
  SUBCASE("rate_loop.gyro_noise_rad_s, gyro_bias_sigma_rad_s, disturbance_rad_s") {
    TruthSimConfig c = ideal;
    c.rate_loop.gyro_noise_rad_s = 0.05;
    CHECK(one_step(c, cmd(0, 0, 0, kHover), 0.1).state()[kRateP] != 0.0);
    c = ideal;
    c.rate_loop.gyro_bias_sigma_rad_s = 0.02;
    CHECK(make(c, at_height(1.0), 7).gyro_bias_rad_s()[0] != 0.0);
    c = ideal;
    c.rate_loop.disturbance_rad_s = 0.25;
    CHECK(make(c, at_height(1.0), 7).rate_disturbance_rad_s()[0] != 0.0);
  }
  SUBCASE("thrust_limit.max_thrust_n") {
    TruthSimConfig c = ideal;
    c.thrust_limit.max_thrust_n = 0.4;
    CHECK(one_step(c, cmd(0, 0, 0, 1.0), 0.1).state()[kVz] / 0.1 == rel(0.4 / kM - kG, 1e-9));
  }
  SUBCASE("wind.mean_force_n and gust_sigma_n") {
    TruthSimConfig c = ideal;
    c.wind.mean_force_n[0] = 0.01;
    CHECK(one_step(c, cmd(0, 0, 0, kHover), 0.1).state()[kVx] / 0.1 == rel(0.01 / kM, 1e-9));
    c = ideal;
    c.wind.gust_sigma_n = 0.005;
    CHECK(one_step(c, cmd(0, 0, 0, kHover), 0.1).wind_force_n()[1] != 0.0);
  }
  SUBCASE("mass.mass_kg") {
    TruthSimConfig c = ideal;
    c.mass.mass_kg = 0.032;
    CHECK(make(c, at_height(1.0)).true_mass_kg() == 0.032);
  }
}

TEST_CASE("step() does not allocate") {
  TruthSimConfig c;
  c.wind.gust_sigma_n = 0.005;
  TruthSim sim = make(c, at_height(1.0));
  void* probe = ::operator new(16);  // the counter works
  ::operator delete(probe);
  REQUIRE(test::allocations() > 0);
  const long before = test::allocations();
  for (int k = 0; k < 500; ++k) sim.step(cmd(0.2, -0.1, 0.1, kHover), 0.02);
  CHECK(test::allocations() == before);
}

}  // namespace
}  // namespace pi2rh
