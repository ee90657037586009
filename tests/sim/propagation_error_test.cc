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

TEST_CASE("analytic model on the realistic default truth: errors of the paper's order") {
  const PropagationErrorTable t = analytic_vs_truth_example(TruthSimConfig{}, kParams, 4, 1);
  REQUIRE(t.columns.size() == 2);
  const PropagationError& real = t.columns[0];
  const PropagationError& ideal = t.columns[1];
  MESSAGE("\n" << format_table1(t));
  CHECK(real.windows > 1000);
  // Williams et al. 2014 Table 1, analytic: .38/.63/.52 m, 1.01/1.71/1.25 m/s. "Of that order":
  // within a factor 4 either way, and far above the integration floor of the ideal truth.
  static constexpr double kPaper[6] = {0.38, 0.63, 0.52, 1.01, 1.71, 1.25};
  for (int a = 0; a < 3; ++a) {
    CHECK(real.position_m[a] > kPaper[a] / 4);
    CHECK(real.position_m[a] < kPaper[a] * 4);
    CHECK(real.velocity_m_s[a] > kPaper[3 + a] / 4);
    CHECK(real.velocity_m_s[a] < kPaper[3 + a] * 4);
    CHECK(real.position_m[a] > 10 * ideal.position_m[a]);
    CHECK(real.velocity_m_s[a] > 10 * ideal.velocity_m_s[a]);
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
