#include "sim/truth_sim.h"

#include <bit>
#include <cmath>
#include <cstdint>

#include <doctest/doctest.h>

#include "models/analytic_model.h"
#include "tests/common/alloc_counter.h"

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
    c.thrust_gain.enabled = false;
    c.battery_sag.enabled = false;
    c.rate_loop.gyro_noise_enabled = false;
    c.rate_loop.disturbance_enabled = false;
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
  c.motor_lag.enabled = true;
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

TEST_CASE("thrust gain: drawn per flight from the seed, scales the thrust") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.thrust_gain.enabled = true;
  c.thrust_gain.sigma = 0.1;
  double sum = 0, sum2 = 0;
  const int n = 400;
  for (int s = 0; s < n; ++s) {
    const double g0 = make(c, at_height(1.0), static_cast<std::uint64_t>(s)).thrust_gain_draw();
    sum += g0;
    sum2 += g0 * g0;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  CHECK(std::abs(mean - 1.0) < 3 * 0.1 / std::sqrt(n));  // 3 standard errors
  CHECK(sd == rel(0.1, 0.12));  // ~4 standard errors of a sample std (n = 400)

  TruthSim sim = make(c, at_height(1.0), 7);
  const double g0 = sim.thrust_gain_draw();
  CHECK(g0 != 1.0);
  const double f = 0.35;
  sim.step(cmd(0, 0, 0, f), 0.1);
  CHECK(sim.state()[kVz] / 0.1 == rel(g0 * f32(f) / kM - kG, 1e-9));
}

TEST_CASE("battery sag lowers the thrust over time") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.battery_sag.enabled = true;
  c.battery_sag.rate_per_s = 0.01;
  c.battery_sag.floor = 0.5;
  TruthSim sim = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 100; ++k) sim.step(cmd(0, 0, 0, kHover), 0.02);
  CHECK(sim.thrust_gain() == rel(0.98, 1e-12));
  // a_z = (1 - rate t) F / m - g  =>  v_z(T) = (F/m - g) T - rate F/m T^2 / 2 (RK4 exact here).
  const double fm = f32(kHover) / kM;
  CHECK(sim.state()[kVz] == rel((fm - kG) * 2.0 - 0.01 * fm * 2.0 * 2.0 / 2.0, 1e-9));
  CHECK(sim.actual_thrust_n() == rel(0.98 * f32(kHover), 1e-12));

  c.battery_sag.rate_per_s = 0.1;
  c.battery_sag.floor = 0.85;
  TruthSim floored = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 150; ++k) floored.step(cmd(0, 0, 0, kHover), 0.02);
  CHECK(floored.thrust_gain() == rel(0.85, 1e-9));

  c.battery_sag.shape = SagShape::kExponential;
  c.battery_sag.floor = 0.8;
  c.battery_sag.time_constant_s = 5.0;
  TruthSim expo = make(c, at_height(2.0), 1, open_sky());
  for (int k = 0; k < 250; ++k) expo.step(cmd(0, 0, 0, kHover), 0.02);
  CHECK(expo.thrust_gain() == rel(0.8 + 0.2 * std::exp(-1.0), 1e-9));
}

TEST_CASE("drag acts in the body frame against the velocity") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.drag.enabled = true;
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
  c.rate_loop.bandwidth_enabled = true;
  CHECK(rise(c) == rel(1.0 / c.rate_loop.bandwidth_per_s, 0.02));
}

TEST_CASE("rate saturation caps the rates") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.rate_loop.saturation_enabled = true;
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
  c.rate_loop.accel_limit_enabled = true;
  TruthSim sim = make(c, at_height(1.5));
  // Unlimited: 25 * 20 = 500 > 380 rad/s^2 (roll) and 25 * 3 = 75 > 45 (yaw) throughout 10 ms.
  sim.step(cmd(20.0, 0.0, 3.0, kHover), 0.01);
  CHECK(sim.state()[kRateP] == rel(c.rate_loop.max_accel_rp_rad_s2 * 0.01, 1e-9));
  CHECK(sim.state()[kRateR] == rel(c.rate_loop.max_accel_yaw_rad_s2 * 0.01, 1e-9));
}

TEST_CASE("thrust limit, true mass and wind") {
  SUBCASE("thrust is clamped to [0, max_thrust_n]") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.thrust_limit.enabled = true;
    TruthSim sim = make(c, at_height(1.0));
    sim.step(cmd(0, 0, 0, 1.0), 0.1);
    CHECK(sim.state()[kVz] / 0.1 == rel(c.thrust_limit.max_thrust_n / kM - kG, 1e-9));
    TruthSim neg = make(c, at_height(1.0));
    neg.step(cmd(0, 0, 0, -0.2), 0.1);
    CHECK(neg.state()[kVz] / 0.1 == rel(-kG, 1e-9));
  }
  SUBCASE("a heavier true vehicle sinks under the model's hover thrust") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.mass.enabled = true;
    TruthSim sim = make(c, at_height(1.0));
    CHECK(sim.true_mass_kg() == c.mass.mass_kg);
    sim.step(cmd(0, 0, 0, kHover), 0.1);
    CHECK(sim.state()[kVz] / 0.1 == rel(f32(kHover) / c.mass.mass_kg - kG, 1e-9));
  }
  SUBCASE("mean wind pushes; gusts have the configured spread") {
    TruthSimConfig c = TruthSimConfig::ideal();
    c.wind.enabled = true;
    c.wind.mean_force_n[0] = 0.01;
    c.wind.gust_sigma_n = 0.0;
    TruthSim steady = make(c, at_height(1.0), 1, open_sky());
    steady.step(cmd(0, 0, 0, kHover), 0.1);
    CHECK(steady.state()[kVx] / 0.1 == rel(0.01 / kM, 1e-9));

    c.wind.mean_force_n[0] = 0.0;
    c.wind.gust_sigma_n = 0.005;
    TruthSim gusty = make(c, at_height(1.0), 3, open_sky());
    double s2 = 0.0;
    const int n = 20000;  // 200 s at 10 ms: ~200 correlation times of 0.5 s
    for (int k = 0; k < n; ++k) {
      gusty.step(cmd(0, 0, 0, kHover), 0.01);
      s2 += gusty.wind_force_n()[1] * gusty.wind_force_n()[1];
    }
    // ~200 independent samples: the std estimate is within ~15 % (3 standard errors).
    CHECK(std::sqrt(s2 / n) == rel(0.005, 0.15));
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
  gyro_only.rate_loop.gyro_noise_enabled = true;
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
  c = TruthSimConfig{};
  c.motor_lag.tau_up_s = 0.0;
  CHECK(!c.validate().empty());
  c = TruthSimConfig{};
  c.battery_sag.floor = 1.5;
  CHECK(!c.validate().empty());
  c = TruthSimConfig{};
  c.drag.linear_n_s_m[2] = -1.0;
  CHECK(!c.validate().empty());
  c = TruthSimConfig{};
  c.rate_loop.disturbance_time_constant_s = 0.0;
  CHECK(!c.validate().empty());
  c = TruthSimConfig{};
  c.thrust_gain.min_gain = 1.1;
  CHECK(!c.validate().empty());
}

TEST_CASE("step() does not allocate") {
  TruthSimConfig c;
  c.wind.enabled = true;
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
