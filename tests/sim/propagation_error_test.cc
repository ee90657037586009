#include "sim/propagation_error.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <doctest/doctest.h>

#include "models/analytic_model.h"
#include "sim/excitation_flight.h"

namespace pi2rh {
namespace {

// doctest::Approx adds 1 to the scale of its tolerance, which makes it absolute for small values;
// this comparison is purely relative.
doctest::Approx rel(double v, double eps) { return doctest::Approx(v).epsilon(eps).scale(0.0); }

const QuadParams kParams;

// Constant-velocity flight along x: x(t) = v t, sampled at 50 Hz.
FlightLog straight_line(int n, double v) {
  FlightLog f;
  for (int i = 0; i < n; ++i) {
    const double t = 0.02 * i;
    State x;
    x[kPx] = v * t;
    x[kVx] = v;
    f.t_s.push_back(t);
    f.x.push_back(x);
    f.u.push_back(Control{});
  }
  return f;
}

TEST_CASE("the metric on a synthetic flight: exact model 0, biased model its known error") {
  const std::vector<FlightLog> flights = {straight_line(201, 1.5)};
  const ModelStepper exact = [](float* x, const float*, float dt) { x[kPx] += dt * x[kVx]; };
  const PropagationError e0 = propagation_error(flights, exact);
  CHECK(e0.windows == 31);  // starts 0, 5, ..., 150: (201 - 50 - 1) / 5 + 1
  CHECK(e0.position_m[0] < 1e-5);
  CHECK(e0.velocity_m_s[0] < 1e-6);

  // A model that adds a = 0.5 m/s^2 along y. Explicit Euler: v = a T, p = a dt^2 n(n-1)/2.
  const ModelStepper biased = [](float* x, const float*, float dt) {
    x[kPx] += dt * x[kVx];
    x[kPy] += dt * x[kVy];
    x[kVy] += dt * 0.5f;
  };
  const PropagationError e1 = propagation_error(flights, biased);
  CHECK(e1.velocity_m_s[1] == rel(0.5, 1e-5));
  CHECK(e1.position_m[1] == rel(0.5 * 0.02 * 0.02 * 50 * 49 / 2, 1e-5));
  CHECK(e1.position_m[2] == 0.0);

  PropagationErrorConfig every;
  every.stride = 1;
  CHECK(propagation_error(flights, exact, every).windows == 151);
}

TEST_CASE("windows with irregular timing are skipped; bad input throws") {
  FlightLog f = straight_line(101, 1.0);
  f.t_s[60] += 0.005;  // breaks windows that span samples 59..61
  const ModelStepper exact = [](float* x, const float*, float dt) { x[kPx] += dt * x[kVx]; };
  PropagationErrorConfig c;
  c.stride = 1;
  // 51 windows (starts 0..50); those starting at 10..50 span the interval 59-60 or 60-61.
  CHECK(propagation_error({f}, exact, c).windows == 10);
  f.u.pop_back();
  CHECK_THROWS_AS(propagation_error({f}, exact, c), std::invalid_argument);
  c.horizon_steps = 0;
  CHECK_THROWS_AS(propagation_error({straight_line(10, 1.0)}, exact, c), std::invalid_argument);
}

TEST_CASE("analytic model on ideal-truth flights: only integration error") {
  ExcitationFlightConfig fc;
  fc.duration_s = 20.0;
  const FlightLog log = fly_excitation(TruthSimConfig::ideal(), kParams, Arena{}, fc, 3);
  REQUIRE(log.t_s.size() == 1001);  // no contact
  const std::vector<FlightLog> flights = {log};

  // The same equations, RK4 at 1 ms in float: checks that windows, controls and truth line up.
  AnalyticModel m;
  const ModelStepper fine = [m](float* x, const float* u, float dt) {
    const float h = dt / 20.0f;
    for (int s = 0; s < 20; ++s) {
      float k1[kStateDim], k2[kStateDim], k3[kStateDim], k4[kStateDim], t[kStateDim];
      m.derivative(x, u, k1);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + 0.5f * h * k1[i];
      m.derivative(t, u, k2);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + 0.5f * h * k2[i];
      m.derivative(t, u, k3);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + h * k3[i];
      m.derivative(t, u, k4);
      for (int i = 0; i < kStateDim; ++i)
        x[i] += h / 6.0f * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
  };
  const PropagationError e_fine = propagation_error(flights, fine);
  CHECK(e_fine.windows == 191);
  for (int a = 0; a < 3; ++a) {
    CHECK(e_fine.position_m[a] < 1e-4);  // float rounding over 1000 steps
    CHECK(e_fine.velocity_m_s[a] < 1e-4);
  }

  // The paper's explicit Euler at 0.02 s: Euler on the 25 /s rate pole (k dt = 0.5) misplaces the
  // attitude by O(k dt) of each rate change, and O(dt) position drift; observed ~0.01, bound 3x.
  const PropagationError e = propagation_error(flights, analytic_stepper(kParams));
  for (int a = 0; a < 3; ++a) {
    CHECK(e.position_m[a] < 0.03);
    CHECK(e.velocity_m_s[a] < 0.04);
  }
  CHECK(e.position_m[0] > 10 * e_fine.position_m[0]);  // the Euler error is real, not zero
}

// A constant model error has a closed-form Table 1. A tilted vehicle with zero rates under a
// constant thrust keeps its attitude, so truth and model each have a constant acceleration,
// a_t = (g0 F / m_t) b_z - g e3 and a_m = (F / m) b_z - g e3 (b_z: body z in the world). From the
// same start (p0, v0), the truth reaches p0 + v0 T + a_t T^2 / 2, v0 + a_t T; the model's explicit
// Euler with n = 50 steps of dt reaches p0 + v0 T + a_m dt^2 n (n - 1) / 2, v0 + a_m T. Every
// window has the same error, so the table must show exactly that.
TEST_CASE("a constant model error (true mass, thrust gain) gives the closed-form Table 1") {
  const double roll = 0.2, pitch = -0.15, yaw = 0.4, f = 0.30;
  TruthSimConfig c = TruthSimConfig::ideal();
  double true_mass = kParams.mass_kg;
  SUBCASE("true mass 32 g, model 29 g") {
    c.mass.mass_kg = 0.032;
    true_mass = 0.032;
  }
  SUBCASE("thrust gain drawn from sigma 0.1") { c.thrust_gain.sigma = 0.1; }
  Arena open;
  open.x_min_m = open.y_min_m = -1e3f;
  open.x_max_m = open.y_max_m = open.z_max_m = 1e3f;
  open.floor_z_m = -1e3f;
  TruthSim sim;
  REQUIRE(sim.configure(c, kParams, open) == Status::kOk);
  State x0;
  x0[kPz] = 1.0;
  x0[kVx] = 0.4;
  x0[kVy] = -0.3;
  x0[kVz] = 0.2;
  x0[kRoll] = roll;
  x0[kPitch] = pitch;
  x0[kYaw] = yaw;
  sim.reset(4, x0);
  const double g0 = sim.thrust_gain_draw();
  Control u;
  u[kThrust] = static_cast<float>(f);
  FlightLog log;
  for (int i = 0; i <= 100; ++i) {  // 2 s at 50 Hz
    log.t_s.push_back(0.02 * i);
    log.x.push_back(sim.state());
    log.u.push_back(u);
    sim.step(u, 0.02);
  }
  const PropagationError e = propagation_error({log}, analytic_stepper(kParams));
  CHECK(e.windows == 11);  // starts 0, 5, ..., 50

  const double sf = std::sin(roll), cf = std::cos(roll), st = std::sin(pitch), ct = std::cos(pitch),
               ss = std::sin(yaw), cs = std::cos(yaw);
  const double bz[3] = {cs * st * cf + ss * sf, ss * st * cf - cs * sf, ct * cf};
  const double fa = static_cast<float>(f), g = kParams.gravity_m_s2, m = kParams.mass_kg;
  const double euler = 0.02 * 0.02 * 50 * 49 / 2.0, t = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double at = g0 * fa / true_mass * bz[a] - (a == 2 ? g : 0.0);
    const double am = fa / m * bz[a] - (a == 2 ? g : 0.0);
    CAPTURE(a);
    // The float model state stays below 8 m and 8 m/s: each Euler step rounds by at most half an
    // ulp (2.4e-7), 50 steps by at most 1.2e-5.
    CHECK(std::abs(e.position_m[a] - std::abs(am * euler - at * t * t / 2)) < 1.2e-5);
    CHECK(std::abs(e.velocity_m_s[a] - std::abs(am - at) * t) < 1.2e-5);
    CHECK(std::abs(am - at) > 0.02);  // a real model error on every axis
  }
  if (true_mass == kParams.mass_kg) CHECK(std::abs(g0 - 1.0) > 0.02);  // this seed's draw
}

// With only a thrust gain g0 wrong, model and truth share the attitude, so the model's error over
// a window follows from the truth alone: v_m - v_t = (1/g0 - 1) (v_t(T) - v0 + g T e3) and
// p_m - p_t = (1/g0 - 1) (p_t(T) - p0 - v0 T + g T^2 / 2 e3). A model integrated finely (RK4 at
// 1 ms, so no Euler error) must show exactly the mean |.| of that over the windows.
TEST_CASE(
    "thrust-gain error on an excitation flight: the table matches the error derived from "
    "the truth") {
  TruthSimConfig c = TruthSimConfig::ideal();
  c.thrust_gain.sigma = TruthThrustGain{}.sigma;
  ExcitationFlightConfig fc;
  fc.duration_s = 20.0;
  const FlightLog log = fly_excitation(c, kParams, Arena{}, fc, 2);
  REQUIRE(log.t_s.size() == 1001);  // no contact
  TruthSim probe;
  REQUIRE(probe.configure(c, kParams, Arena{}) == Status::kOk);
  probe.reset(2, State{});
  const double g0 = probe.thrust_gain_draw();
  REQUIRE(std::abs(g0 - 1.0) > 0.02);

  AnalyticModel model;
  const ModelStepper fine = [model](float* x, const float* u, float dt) {
    const float h = dt / 20.0f;
    for (int s = 0; s < 20; ++s) {
      float k1[kStateDim], k2[kStateDim], k3[kStateDim], k4[kStateDim], t[kStateDim];
      model.derivative(x, u, k1);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + 0.5f * h * k1[i];
      model.derivative(t, u, k2);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + 0.5f * h * k2[i];
      model.derivative(t, u, k3);
      for (int i = 0; i < kStateDim; ++i) t[i] = x[i] + h * k3[i];
      model.derivative(t, u, k4);
      for (int i = 0; i < kStateDim; ++i)
        x[i] += h / 6.0f * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
  };
  const PropagationError e = propagation_error({log}, fine);

  double want_p[3] = {}, want_v[3] = {};
  long windows = 0;
  const double g = kParams.gravity_m_s2, big_t = 1.0, k = 1.0 / g0 - 1.0;
  for (std::size_t i0 = 0; i0 + 50 < log.x.size(); i0 += 5, ++windows) {
    const State& a = log.x[i0];
    const State& b = log.x[i0 + 50];
    for (int ax = 0; ax < 3; ++ax) {
      const double up = ax == 2 ? 1.0 : 0.0;
      want_v[ax] += std::abs(k * (b[kVx + ax] - a[kVx + ax] + g * big_t * up));
      want_p[ax] += std::abs(
          k * (b[kPx + ax] - a[kPx + ax] - a[kVx + ax] * big_t + 0.5 * g * big_t * big_t * up));
    }
  }
  CHECK(e.windows == windows);
  for (int ax = 0; ax < 3; ++ax) {
    CAPTURE(ax);
    // Float rounding of 1000 RK4 substeps: ~6e-8 relative per substep on states below ~2.5,
    // growing as a random walk to ~5e-6; RK4's own error at 1 ms is ~1e-10.
    CHECK(std::abs(e.velocity_m_s[ax] - want_v[ax] / windows) < 1e-5);
    CHECK(std::abs(e.position_m[ax] - want_p[ax] / windows) < 1e-5);
  }
  CHECK(want_v[2] / windows > 0.1);  // the vertical error is large: ~|1/g0 - 1| g
}

// The realistic default truth, as the README's Table 1 reports it. Its size is not compared with
// the paper's (a different vehicle); asserted are the window count of four complete 40 s flights
// and that the effects add error over the integration floor of the ideal truth.
TEST_CASE("analytic model on the realistic default truth: Table 1") {
  const PropagationErrorTable t = analytic_vs_truth_example(TruthSimConfig{}, kParams, 4, 1);
  REQUIRE(t.columns.size() == 2);
  const PropagationError& real = t.columns[0];
  const PropagationError& ideal = t.columns[1];
  MESSAGE("\n" << format_table1(t));
  // 2001 samples per flight: window starts 0, 5, ..., 1950.
  CHECK(real.windows == 4 * 391);
  CHECK(ideal.windows == 4 * 391);
  for (int a = 0; a < 3; ++a) {
    CHECK(real.position_m[a] > ideal.position_m[a]);
    CHECK(real.velocity_m_s[a] > ideal.velocity_m_s[a]);
  }
}

TEST_CASE("a model that knows the thrust gain removes the vertical error it causes") {
  // Thrust gain is an effect a learned acceleration model on (phi, theta, psi, F) can capture: with
  // only it on, the analytic model given the true gain is back at the integration floor.
  TruthSimConfig c = TruthSimConfig::ideal();
  c.thrust_gain = TruthThrustGain{};
  ExcitationFlightConfig fc;
  fc.duration_s = 20.0;
  TruthSim probe;
  REQUIRE(probe.configure(c, kParams, Arena{}) == Status::kOk);
  probe.reset(2, State{});
  const double g0 = probe.thrust_gain_draw();
  REQUIRE(std::abs(g0 - 1.0) > 0.02);  // this seed has a real gain error
  const std::vector<FlightLog> flights = {fly_excitation(c, kParams, Arena{}, fc, 2)};
  QuadParams corrected = kParams;
  corrected.mass_kg = static_cast<float>(kParams.mass_kg / g0);  // a = g0 F / m
  const PropagationError plain = propagation_error(flights, analytic_stepper(kParams));
  const PropagationError aware = propagation_error(flights, analytic_stepper(corrected));
  CHECK(plain.velocity_m_s[2] > 0.2);
  CHECK(aware.velocity_m_s[2] < 0.1 * plain.velocity_m_s[2]);
}

TEST_CASE("Table 1 formatting") {
  PropagationErrorTable t;
  t.names = {"mine"};
  PropagationError e;
  e.position_m[1] = 0.123;
  e.windows = 7;
  t.columns = {e};
  std::ostringstream os;
  print_table1(os, t);
  const std::string s = os.str();
  CHECK(s.find("paper analytic") != std::string::npos);
  CHECK(s.find("mine") != std::string::npos);
  CHECK(s.find("0.123") != std::string::npos);
  CHECK(s.find("1.71") != std::string::npos);
  CHECK(s.find("0.36") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
