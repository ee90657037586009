#include "sim/truth_sim.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>

#include "core/range_check.h"
#include "models/rigid_body.h"

namespace pi2rh {
namespace {

// RNG stream ids (sim_random.h): one per consumer so effects do not shift each other's draws.
constexpr std::uint64_t kStreamFlight = 1;
constexpr std::uint64_t kStreamGyro = 2;
constexpr std::uint64_t kStreamWind = 3;
constexpr std::uint64_t kStreamRateDisturbance = 4;

constexpr double kInf = std::numeric_limits<double>::infinity();

// As in_range(), but the neutral value `off` (which switches the effect off) is accepted too.
std::string off_or_range(const char* key, double v, double off, const char* off_means, double lo,
                         double hi, const char* unit) {
  if (v == off || (v >= lo && v <= hi)) return {};
  return std::string(key) + " must be " + format_number(off) + " (" + off_means + ") or in [" +
         format_number(lo) + ", " + format_number(hi) + "] " + unit + " (got " + format_number(v) +
         ")";
}

}  // namespace

TruthSimConfig TruthSimConfig::ideal() {
  TruthSimConfig c;
  c.motor_lag.tau_up_s = 0.0;
  c.motor_lag.tau_down_s = 0.0;
  c.thrust_gain.sigma = 0.0;
  c.battery_sag.rate_per_s = 0.0;
  for (int i = 0; i < 3; ++i) c.drag.linear_n_s_m[i] = c.drag.quadratic_n_s2_m2[i] = 0.0;
  TruthRateLoop& r = c.rate_loop;
  r.bandwidth_per_s = 0.0;
  r.max_rate_rp_rad_s = r.max_rate_yaw_rad_s = kInf;
  r.max_accel_rp_rad_s2 = r.max_accel_yaw_rad_s2 = kInf;
  r.gyro_noise_rad_s = r.gyro_bias_sigma_rad_s = r.disturbance_rad_s = 0.0;
  c.thrust_limit.min_thrust_n = -kInf;
  c.thrust_limit.max_thrust_n = kInf;
  c.wind = TruthWind{};
  c.gust = TruthGust{};
  c.mass = TruthMass{};
  return c;
}

// Each bound keeps the value physically meaningful for a Crazyflie-class vehicle (29 g, 0.48 N,
// crazyflie-protocol.md §11) or keeps step() bounded and stable; the reason is beside each.
std::string TruthSimConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // <= 2 ms: RK4 at >= 500 Hz, the firmware's rate-loop rate (crazyflie-protocol.md §5.4);
  // >= 10 us: at most 2000 substeps in a 20 ms step (bounded time).
  check(in_range("max_substep_s", max_substep_s, 1e-5, 0.002, "s"));
  // >= 2 ms: h / tau <= 1 at the largest substep, inside RK4's stability limit (~2.8); <= 200 ms:
  // a CF 2.0's full 0 -> 25k rpm step takes ~180 ms (crazyflie-protocol.md §11).
  if ((motor_lag.tau_up_s == 0.0) != (motor_lag.tau_down_s == 0.0)) {
    check("motor_lag.tau_up_s and motor_lag.tau_down_s must both be 0 (no lag) or both > 0");
  } else if (motor_lag.tau_up_s != 0.0) {
    check(in_range("motor_lag.tau_up_s", motor_lag.tau_up_s, 0.002, 0.2, "s"));
    check(in_range("motor_lag.tau_down_s", motor_lag.tau_down_s, 0.002, 0.2, "s"));
  }
  // 30 %: nearly 4x the assumed 8 %, already a badly calibrated vehicle.
  check(in_range("thrust_gain.sigma", thrust_gain.sigma, 0.0, 0.3, ""));
  // A gain below 0.3 or above 2 is another vehicle: hover needs 59 % of 0.48 N at gain 1.
  check(in_range("thrust_gain.min_gain", thrust_gain.min_gain, 0.3, 1.0, ""));
  check(in_range("thrust_gain.max_gain", thrust_gain.max_gain, 1.0, 2.0, ""));
  if (battery_sag.shape != SagShape::kLinear && battery_sag.shape != SagShape::kExponential) {
    check("battery_sag.shape is not a SagShape");
  }
  // 5 %/s halves the thrust in 10 s, 25x the assumed 0.2 %/s; floor 0.5: below it even the
  // 0.48 N limit cannot hold a 29 g hover, a dead battery.
  check(in_range("battery_sag.rate_per_s", battery_sag.rate_per_s, 0.0, 0.05, "/s"));
  check(in_range("battery_sag.floor", battery_sag.floor, 0.5, 1.0, ""));
  for (int i = 0; i < 3; ++i) {
    // 0.1 N s/m: 12x the CrazySim-derived 0.0086, a third of the weight at 1 m/s.
    check(in_range("drag.linear_n_s_m", drag.linear_n_s_m[i], 0.0, 0.1, "N s/m"));
    // 0.05 N s^2/m^2: 0.5 rho Cd A with Cd = 1 and A = 0.08 m^2, 8x the frame's area.
    check(in_range("drag.quadratic_n_s2_m2", drag.quadratic_n_s2_m2[i], 0.0, 0.05, "N s^2/m^2"));
  }
  const TruthRateLoop& r = rate_loop;
  // 1..200 /s around the paper's 25 /s; 200 /s is k h = 0.4 at the largest substep.
  check(off_or_range("rate_loop.bandwidth_per_s", r.bandwidth_per_s, 0.0, "the model's rate gain",
                     1.0, 200.0, "/s"));
  // The firmware's own rate-mode limits are 12.6 rad/s roll/pitch and 7 rad/s yaw (cppm,
  // crazyflie-protocol.md §5.2); below 0.1 rad/s no attitude can be held against disturbances.
  check(off_or_range("rate_loop.max_rate_rp_rad_s", r.max_rate_rp_rad_s, kInf, "no limit", 0.1,
                     20.0, "rad/s"));
  check(off_or_range("rate_loop.max_rate_yaw_rad_s", r.max_rate_yaw_rad_s, kInf, "no limit", 0.1,
                     20.0, "rad/s"));
  // Derived 380 / 45 rad/s^2 at 0.12 N per motor; 4000: 10x that with room for bigger motors.
  check(off_or_range("rate_loop.max_accel_rp_rad_s2", r.max_accel_rp_rad_s2, kInf, "no limit", 1.0,
                     4000.0, "rad/s^2"));
  check(off_or_range("rate_loop.max_accel_yaw_rad_s2", r.max_accel_yaw_rad_s2, kInf, "no limit",
                     1.0, 4000.0, "rad/s^2"));
  // 20x the assumed 0.05 rad/s white noise; a 0.5 rad/s (29 deg/s) bias is an uncalibrated gyro.
  check(in_range("rate_loop.gyro_noise_rad_s", r.gyro_noise_rad_s, 0.0, 1.0, "rad/s"));
  check(in_range("rate_loop.gyro_bias_sigma_rad_s", r.gyro_bias_sigma_rad_s, 0.0, 0.5, "rad/s"));
  // 8x the assumed 0.25 rad/s; correlation from a few substeps to 20x the PID integral's 0.5 s.
  check(in_range("rate_loop.disturbance_rad_s", r.disturbance_rad_s, 0.0, 2.0, "rad/s"));
  check(in_range("rate_loop.disturbance_time_constant_s", r.disturbance_time_constant_s, 0.01, 10.0,
                 "s"));
  // Propellers only push; 0.1 N is twice the firmware's 4 x 0.0128 N idle (crazyflie-protocol.md
  // §5.4). Half to 4x the 2.1+ limit of 0.48 N (the 0.72 N thrust-upgrade kit inside).
  check(off_or_range("thrust_limit.min_thrust_n", thrust_limit.min_thrust_n, -kInf, "no limit", 0.0,
                     0.1, "N"));
  check(off_or_range("thrust_limit.max_thrust_n", thrust_limit.max_thrust_n, kInf, "no limit", 0.24,
                     2.0, "N"));
  for (double f : wind.mean_force_n) {
    // 0.2 N is 70 % of the 0.285 N weight: a gale for a 29 g vehicle.
    check(in_range("wind.mean_force_n", f, -0.2, 0.2, "N"));
  }
  check(in_range("wind.gust_sigma_n", wind.gust_sigma_n, 0.0, 0.1, "N"));
  // From a few substeps to a minute.
  check(in_range("wind.gust_time_constant_s", wind.gust_time_constant_s, 0.01, 60.0, "s"));
  // A pulse of up to 10 s from any time of a trial; 0.5 N is 1.75 g on 29 g, a shove the 0.48 N
  // motors can only just answer.
  check(in_range("gust.start_s", gust.start_s, 0.0, 10000.0, "s"));
  check(in_range("gust.duration_s", gust.duration_s, 0.0, 10.0, "s"));
  for (double f : gust.force_n) check(in_range("gust.force_n", f, -0.5, 0.5, "N"));
  // Within a factor 2 of CF_MASS 0.029 kg (max takeoff 42 g, crazyflie-protocol.md §11).
  check(off_or_range("mass.mass_kg", mass.mass_kg, 0.0, "the model's mass", 0.0145, 0.058, "kg"));
  return e;
}

Status TruthSim::configure(const TruthSimConfig& config, const QuadParams& params,
                           const Arena& arena) {
  configured_ = false;
  reset_done_ = false;
  if (!config.validate().empty()) return Status::kInvalidArgument;
  if (!params.valid()) return Status::kInvalidArgument;
  cfg_ = config;
  params_ = params;
  arena_ = arena;
  mass_kg_ = cfg_.mass.mass_kg > 0.0 ? cfg_.mass.mass_kg : static_cast<double>(params_.mass_kg);
  rate_gain_ = cfg_.rate_loop.bandwidth_per_s > 0.0 ? cfg_.rate_loop.bandwidth_per_s
                                                    : static_cast<double>(params_.rate_gain_per_s);
  lag_on_ = cfg_.motor_lag.tau_up_s > 0.0;  // validate(): both time constants > 0, or both 0
  drag_on_ = false;
  for (int i = 0; i < 3; ++i) {
    drag_on_ = drag_on_ || cfg_.drag.linear_n_s_m[i] > 0.0 || cfg_.drag.quadratic_n_s2_m2[i] > 0.0;
  }
  configured_ = true;
  return Status::kOk;
}

void TruthSim::reset(std::uint64_t seed, const State& initial) {
  if (!configured_) return;
  SimRng flight;
  flight.seed(seed, kStreamFlight);
  rng_gyro_.seed(seed, kStreamGyro);
  rng_wind_.seed(seed, kStreamWind);
  rng_dist_.seed(seed, kStreamRateDisturbance);

  // Per-flight draws are taken in a fixed order whatever the stds (a zero std gives exactly the
  // neutral value: gain 1, bias 0), so one effect's setting never shifts another's draws.
  const double g_draw = 1.0 + cfg_.thrust_gain.sigma * flight.normal();
  gain0_ = std::clamp(g_draw, cfg_.thrust_gain.min_gain, cfg_.thrust_gain.max_gain);
  for (double& b : bias_) b = cfg_.rate_loop.gyro_bias_sigma_rad_s * flight.normal();
  for (int i = 0; i < 3; ++i) {
    // The gusts and the rate disturbance start in their stationary distributions.
    wind_n_[i] = cfg_.wind.mean_force_n[i] +
                 (cfg_.wind.gust_sigma_n > 0.0 ? cfg_.wind.gust_sigma_n * rng_wind_.normal() : 0.0);
    dist_[i] = cfg_.rate_loop.disturbance_rad_s > 0.0
                   ? cfg_.rate_loop.disturbance_rad_s * rng_dist_.normal()
                   : 0.0;
  }

  x_ = initial;
  t_s_ = 0.0;
  thrust_n_ = mass_kg_ * static_cast<double>(params_.gravity_m_s2);
  for (int i = 0; i < kControlDim; ++i) last_cmd_[i] = 0.0;
  last_cmd_[kThrust] = thrust_n_;
  nonfinite_commands_ = 0;
  contact_ = ContactEvent{};
  reset_done_ = true;
  check_contact();
}

double TruthSim::sag(double t_s) const {
  const TruthBatterySag& b = cfg_.battery_sag;
  if (b.rate_per_s == 0.0 || b.floor == 1.0) return 1.0;
  if (b.shape == SagShape::kLinear) return std::max(1.0 - b.rate_per_s * t_s, b.floor);
  return b.floor + (1.0 - b.floor) * std::exp(-b.rate_per_s * t_s / (1.0 - b.floor));
}

double TruthSim::thrust_gain() const { return gain0_ * sag(t_s_); }

void TruthSim::derivative(double t_s, const double y[kN], const Held& in, double dy[kN]) const {
  const double target_n = gain0_ * sag(t_s) * in.thrust_cmd_n;
  double thrust_n;
  if (lag_on_) {
    const double tau =
        target_n > y[kStateDim] ? cfg_.motor_lag.tau_up_s : cfg_.motor_lag.tau_down_s;
    dy[kStateDim] = (target_n - y[kStateDim]) / tau;
    thrust_n = y[kStateDim];
  } else {
    dy[kStateDim] = 0.0;
    thrust_n = target_n;
  }

  double f_ext[3] = {in.wind_n[0], in.wind_n[1], in.wind_n[2]};
  if (drag_on_) {
    const SinCos3<double> s = sincos3(y[kRoll], y[kPitch], y[kYaw]);
    double vb[3], fb[3], fw[3];
    world_to_body(s, &y[kVx], vb);
    const double speed = std::sqrt(vb[0] * vb[0] + vb[1] * vb[1] + vb[2] * vb[2]);
    for (int i = 0; i < 3; ++i) {
      fb[i] = -(cfg_.drag.linear_n_s_m[i] + cfg_.drag.quadratic_n_s2_m2[i] * speed) * vb[i];
    }
    body_to_world(s, fb, fw);
    for (int i = 0; i < 3; ++i) f_ext[i] += fw[i];
  }

  rigid_body_derivative<double>(y, in.rate_cmd, thrust_n, mass_kg_,
                                static_cast<double>(params_.gravity_m_s2), rate_gain_, f_ext, dy);

  // An infinite limit leaves the value unchanged.
  const double a_rp = cfg_.rate_loop.max_accel_rp_rad_s2;
  const double a_y = cfg_.rate_loop.max_accel_yaw_rad_s2;
  dy[kRateP] = std::clamp(dy[kRateP], -a_rp, a_rp);
  dy[kRateQ] = std::clamp(dy[kRateQ], -a_rp, a_rp);
  dy[kRateR] = std::clamp(dy[kRateR], -a_y, a_y);
}

void TruthSim::check_contact() noexcept {
  if (contact_.kind != Contact::kNone) return;
  const Contact c = arena_contact<double>(arena_, x_[kPx], x_[kPy], x_[kPz]);
  if (c == Contact::kNone) return;
  contact_.kind = c;
  contact_.time_s = t_s_;
  for (int i = 0; i < 3; ++i) contact_.position_m[i] = x_[kPx + i];
  for (int i = 0; i < 3; ++i) contact_.impact_velocity_m_s[i] = x_[kVx + i];
  for (int i = kVx; i <= kVz; ++i) x_[i] = 0.0;
  for (int i = kRateP; i <= kRateR; ++i) x_[i] = 0.0;
}

void TruthSim::step(const Control& cmd, double dt_s) noexcept {
  if (!configured_ || !reset_done_ || !(dt_s > 0.0) || !std::isfinite(dt_s)) return;
  const int n = std::max(1, static_cast<int>(std::ceil(dt_s / cfg_.max_substep_s - 1e-9)));
  const double h = dt_s / n;

  bool finite = true;
  for (int i = 0; i < kControlDim; ++i) finite = finite && std::isfinite(cmd[i]);
  if (finite) {
    for (int i = 0; i < kControlDim; ++i) last_cmd_[i] = static_cast<double>(cmd[i]);
  } else {
    ++nonfinite_commands_;
  }
  double rate_sat[3] = {last_cmd_[kCmdP], last_cmd_[kCmdQ], last_cmd_[kCmdR]};
  const double rp = cfg_.rate_loop.max_rate_rp_rad_s, ry = cfg_.rate_loop.max_rate_yaw_rad_s;
  rate_sat[0] = std::clamp(rate_sat[0], -rp, rp);  // an infinite limit: unchanged
  rate_sat[1] = std::clamp(rate_sat[1], -rp, rp);
  rate_sat[2] = std::clamp(rate_sat[2], -ry, ry);
  Held in{};
  in.thrust_cmd_n = std::clamp(last_cmd_[kThrust], cfg_.thrust_limit.min_thrust_n,
                               cfg_.thrust_limit.max_thrust_n);

  const double ou_decay = std::exp(-h / cfg_.wind.gust_time_constant_s);
  const double ou_kick = cfg_.wind.gust_sigma_n * std::sqrt(1.0 - ou_decay * ou_decay);
  const double d_decay = std::exp(-h / cfg_.rate_loop.disturbance_time_constant_s);
  const double d_kick = cfg_.rate_loop.disturbance_rad_s * std::sqrt(1.0 - d_decay * d_decay);

  for (int k = 0; k < n; ++k) {
    if (contact_.kind != Contact::kNone) {
      t_s_ += h;
      continue;
    }
    const bool gusting = cfg_.gust.duration_s > 0.0 && t_s_ >= cfg_.gust.start_s &&
                         t_s_ < cfg_.gust.start_s + cfg_.gust.duration_s;
    for (int i = 0; i < 3; ++i) {
      const double noise = cfg_.rate_loop.gyro_noise_rad_s > 0.0
                               ? cfg_.rate_loop.gyro_noise_rad_s * rng_gyro_.normal()
                               : 0.0;
      if (cfg_.rate_loop.disturbance_rad_s > 0.0) {
        dist_[i] = dist_[i] * d_decay + d_kick * rng_dist_.normal();
      }
      in.rate_cmd[i] = rate_sat[i] + dist_[i] - bias_[i] - noise;
      if (cfg_.wind.gust_sigma_n > 0.0) {
        const double gust = wind_n_[i] - cfg_.wind.mean_force_n[i];
        wind_n_[i] = cfg_.wind.mean_force_n[i] + gust * ou_decay + ou_kick * rng_wind_.normal();
      }
      in.wind_n[i] = wind_n_[i] + (gusting ? cfg_.gust.force_n[i] : 0.0);
    }

    double y[kN], k1[kN], k2[kN], k3[kN], k4[kN], tmp[kN];
    for (int i = 0; i < kStateDim; ++i) y[i] = x_[i];
    y[kStateDim] = thrust_n_;
    derivative(t_s_, y, in, k1);
    for (int i = 0; i < kN; ++i) tmp[i] = y[i] + 0.5 * h * k1[i];
    derivative(t_s_ + 0.5 * h, tmp, in, k2);
    for (int i = 0; i < kN; ++i) tmp[i] = y[i] + 0.5 * h * k2[i];
    derivative(t_s_ + 0.5 * h, tmp, in, k3);
    for (int i = 0; i < kN; ++i) tmp[i] = y[i] + h * k3[i];
    derivative(t_s_ + h, tmp, in, k4);
    for (int i = 0; i < kN; ++i) y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);

    t_s_ += h;
    for (int i = 0; i < kStateDim; ++i) x_[i] = y[i];
    thrust_n_ = lag_on_ ? y[kStateDim] : gain0_ * sag(t_s_) * in.thrust_cmd_n;
    check_contact();
  }
}

}  // namespace pi2rh
