// The commander's vehicle model (safety/vehicle_model.h): dead reckoning against closed forms,
// and the thrust gain estimate against a vehicle simulated here with the truth simulator's motor
// lag rule (asymmetric first-order, sim/truth_sim.h).
#include "safety/vehicle_model.h"

#include <cmath>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

const QuadParams kP;

Setpoint attitude(double roll, double pitch, double yaw_rate, double thrust) {
  Setpoint s;
  s.mode = SetpointMode::kAttitude;
  s.u[kCmdP] = static_cast<float>(roll);
  s.u[kCmdQ] = static_cast<float>(pitch);
  s.u[kCmdR] = static_cast<float>(yaw_rate);
  s.u[kThrust] = static_cast<float>(thrust);
  return s;
}

TEST_CASE("dead reckoning: level at the weight coasts; the attitude loop through the rate loop") {
  DeadReckoner d;
  d.configure(kP, 6.0);
  State x;
  x[kPz] = 1.0;
  x[kVx] = 1.0;
  d.reset(x);
  const Setpoint level = attitude(0, 0, 0, static_cast<double>(kP.hover_thrust_n()));
  for (int k = 0; k < 500; ++k) d.step(0.002, level, 1.0);
  CHECK(d.state()[kPx] == doctest::Approx(1.0).epsilon(1e-6));
  CHECK(d.state()[kPz] == doctest::Approx(1.0).epsilon(1e-6));
  // A 0.1 rad roll setpoint, level otherwise: p_cmd = 6 (0.1 - roll), p' = 25 (p_cmd - p),
  // roll' = p: s^2 + 25 s + 150 = (s + 10)(s + 15), so from rest
  // roll = 0.1 (1 - 3 exp(-10 t) + 2 exp(-15 t)). The explicit steps are first order in dt:
  // 1.9e-4 relative at 0.1 ms steps (a first-order attitude at 6 /s, the earlier model, is
  // 0.8 % off).
  d.reset(x);
  const Setpoint roll = attitude(0.1, 0, 0, static_cast<double>(kP.hover_thrust_n()));
  for (int k = 0; k < 2000; ++k) d.step(0.0001, roll, 1.0);
  const double t = 0.2;
  CHECK(d.state()[kRoll] ==
        doctest::Approx(0.1 * (1.0 - 3.0 * std::exp(-10.0 * t) + 2.0 * std::exp(-15.0 * t)))
            .epsilon(3e-4));
  CHECK(d.state()[kPitch] == 0.0);
  // A yaw rate setpoint, level: r = 0.5 (1 - exp(-25 t)), yaw = 0.5 (t - (1 - exp(-25 t)) / 25).
  d.reset(x);
  const Setpoint yaw = attitude(0, 0, 0.5, static_cast<double>(kP.hover_thrust_n()));
  for (int k = 0; k < 2000; ++k) d.step(0.0001, yaw, 1.0);
  CHECK(d.state()[kRateR] == doctest::Approx(0.5 * (1.0 - std::exp(-25.0 * t))).epsilon(1e-9));
  CHECK(d.state()[kYaw] ==
        doctest::Approx(0.5 * (t - (1.0 - std::exp(-25.0 * t)) / 25.0)).epsilon(5e-4));
  // No thrust: free fall, z = 1 - g t^2 / 2 (exact for constant acceleration).
  d.reset(x);
  Setpoint stop;
  for (int k = 0; k < 100; ++k) d.step(0.002, stop, 1.0);
  CHECK(d.state()[kPz] == doctest::Approx(1.0 - 0.5 * kP.gravity_m_s2 * 0.04).epsilon(1e-9));
}

TEST_CASE("dead reckoning with drag: a level coast slows as the drag law says") {
  // Level at the weight, 3 m/s along x: only drag acts, dv/dt = -(k1 + k2 v) v. Separable:
  // v(t) = k1 v0 / ((k1 + k2 v0) e^{k1 t} - k2 v0). Explicit Euler at 1 ms over 1 s is within
  // ~1e-3 m/s of it; 3e-3 allows for that, and a drag law off by 10 % misses by > 0.02 m/s.
  const double k1 = 0.30, k2 = 0.069, v0 = 3.0;
  DeadReckoner d;
  d.configure(kP, 6.0, k1, k2);
  State x;
  x[kPz] = 1.0;
  x[kVx] = v0;
  d.reset(x);
  const Setpoint level = attitude(0, 0, 0, static_cast<double>(kP.hover_thrust_n()));
  for (int k = 0; k < 1000; ++k) d.step(0.001, level, 1.0);
  const double v1 = k1 * v0 / ((k1 + k2 * v0) * std::exp(k1 * 1.0) - k2 * v0);
  CHECK(d.state()[kVx] == doctest::Approx(v1).epsilon(3e-3 / v1));
  CHECK(d.state()[kVx] < 2.3);  // without drag it would still be 3
  // No vertical drag without vertical speed (the float hover thrust leaves ~1e-7 m).
  CHECK(d.state()[kPz] == doctest::Approx(1.0).epsilon(1e-6));
  double a[3];
  d.acceleration(level, 1.0, a);
  CHECK(a[0] == doctest::Approx(-(k1 + k2 * v1) * v1).epsilon(1e-2));
}

// A vertical vehicle with gain g_true and the truth's asymmetric motor lag; the commanded thrust
// jumps between two values every 20 ms like a plan. Returns the estimator's gain after 10 s.
double estimate(double g_true, double tau_up, double tau_down, bool estimator_models_lag) {
  ThrustGainEstimator e;
  e.configure(kP, 2.0, 0.2, 0.6, 1.4, estimator_models_lag ? tau_up : 0.0,
              estimator_models_lag ? tau_down : 0.0);
  const double dt = 0.002, m = kP.mass_kg, g = kP.gravity_m_s2;
  const double hover = m * g / g_true;
  double motor = g_true * hover, vz = 0.0;
  for (int k = 0; k < 5000; ++k) {
    const double cmd = ((k / 10) % 2 == 0) ? 1.3 * hover : 0.7 * hover;
    // The vehicle: the motor output follows g_true * cmd (sim/truth_sim.h), exact per step.
    const double target = g_true * cmd;
    const double tau = target > motor ? tau_up : tau_down;
    const double decay = std::exp(-dt / tau);
    const double mean = target + (motor - target) * tau / dt * (1.0 - decay);
    motor = target + (motor - target) * decay;
    const double dvz = (mean / m - g) * dt;
    vz += dvz;
    e.update(dt, dvz, cmd, 0.0, 0.0, std::abs(vz));
  }
  return e.gain();
}

TEST_CASE("the thrust gain: unbiased through the motor-lag model, biased without it") {
  // No lag: the force balance gives the gain, up to the prior of gain 1 forgotten over 10 s at
  // tau 2 s: 0.1 x e^-5 x 0.2 / 2 ~ 7e-5.
  CHECK(estimate(0.9, 1e-9, 1e-9, false) == doctest::Approx(0.9).epsilon(1e-4));
  // The truth's 12.5 / 25 ms lag with a square-wave command: modelled, the estimate stays within
  // 0.5 % (the prior and the speed weighting are all that remain); unmodelled, the faster rise
  // reads as a gain more than 2 % too high.
  const double with = estimate(0.9, 0.0125, 0.025, true);
  const double without = estimate(0.9, 0.0125, 0.025, false);
  CHECK(with == doctest::Approx(0.9).epsilon(0.005));
  CHECK(without > 0.9 * 1.02);
  // Bounded to [min, max].
  CHECK(estimate(1.5, 1e-9, 1e-9, false) == doctest::Approx(1.4));
}

TEST_CASE(
    "the thrust gain: the prior of 1 fades with the data, gone after half a second of hover") {
  // A level hover at a true gain of 0.9, no lag: the command is m g / 0.9 and the vertical velocity
  // never changes, so every step adds g dt to the data's numerator and g / 0.9 dt to its
  // denominator, both forgotten at lambda = e^(-dt / 2 s): after n steps each is that times
  // L = dt (1 - lambda^n) / (1 - lambda). The prior adds g 0.2 e^(-n dt / 0.1 s) to both.
  ThrustGainEstimator e;
  e.configure(kP, 2.0, 0.2, 0.6, 1.4, 0.0, 0.0);
  const double dt = 0.002, g = kP.gravity_m_s2, g_true = 0.9;
  const double cmd = kP.mass_kg * g / g_true;
  const double lambda = std::exp(-dt / 2.0);
  for (int n = 1; n <= 250; ++n) {
    e.update(dt, 0.0, cmd, 0.0, 0.0, 0.0);
    if (n != 1 && n != 25 && n != 250) continue;
    const double L = dt * (1.0 - std::pow(lambda, n)) / (1.0 - lambda);
    const double prior = g * 0.2 * std::exp(-n * dt / 0.1);
    CAPTURE(n);
    CHECK(e.gain() == doctest::Approx((g * L + prior) / (g / g_true * L + prior)).epsilon(1e-12));
  }
  // After 0.5 s the prior is e^-5 of itself: within 0.05 % of the truth. Forgotten like the data
  // (the fifth session's estimator) it would still be 2.9 % high, 0.926.
  CHECK(e.gain() == doctest::Approx(g_true).epsilon(5e-4));
  // One step in, the prior dominates: within 1 % of 1 (the single sample alone says 0.9).
  ThrustGainEstimator f;
  f.configure(kP, 2.0, 0.2, 0.6, 1.4, 0.0, 0.0);
  f.update(dt, 0.0, cmd, 0.0, 0.0, 0.0);
  CHECK(f.gain() > 0.99);
}

TEST_CASE("the thrust gain starts at 1 and ignores bad samples") {
  ThrustGainEstimator e;
  e.configure(kP, 2.0, 0.2, 0.6, 1.4, 0.0125, 0.025);
  CHECK(e.gain() == 1.0);
  e.update(0.002, std::nan(""), 0.3, 0, 0, 0);
  e.update(0.0, 0.1, 0.3, 0, 0, 0);
  CHECK(e.gain() == 1.0);
}

}  // namespace
}  // namespace pi2rh
