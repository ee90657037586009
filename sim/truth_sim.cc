#include "sim/truth_sim.h"

#include <algorithm>
#include <cmath>

#include "models/rigid_body.h"

namespace pi2rh {
namespace {

// RNG stream ids (sim_random.h): one per consumer so effects do not shift each other's draws.
constexpr std::uint64_t kStreamFlight = 1;
constexpr std::uint64_t kStreamGyro = 2;
constexpr std::uint64_t kStreamWind = 3;
constexpr std::uint64_t kStreamRateDisturbance = 4;

bool finite_nonneg(double v) { return std::isfinite(v) && v >= 0.0; }
bool finite_pos(double v) { return std::isfinite(v) && v > 0.0; }


double finite_or_zero(float v) { return std::isfinite(v) ? static_cast<double>(v) : 0.0; }

}  // namespace

TruthSimConfig TruthSimConfig::ideal() {
  TruthSimConfig c;
  c.motor_lag.enabled = false;
  c.thrust_gain.enabled = false;
  c.battery_sag.enabled = false;
  c.drag.enabled = false;
  c.rate_loop.bandwidth_enabled = false;
  c.rate_loop.saturation_enabled = false;
  c.rate_loop.accel_limit_enabled = false;
  c.rate_loop.gyro_noise_enabled = false;
  c.rate_loop.disturbance_enabled = false;
  c.thrust_limit.enabled = false;
  c.wind.enabled = false;
  c.mass.enabled = false;
  return c;
}

std::string TruthSimConfig::validate() const {
  if (!finite_pos(max_substep_s) || max_substep_s > 0.002) {
    return "max_substep_s must be in (0, 0.002] (RK4 at >= 500 Hz)";
  }
  if (!finite_pos(motor_lag.tau_up_s) || !finite_pos(motor_lag.tau_down_s)) {
    return "motor_lag.tau_up_s and tau_down_s must be > 0";
  }
  if (!finite_nonneg(thrust_gain.sigma)) return "thrust_gain.sigma must be >= 0";
  if (!finite_pos(thrust_gain.min_gain) || !std::isfinite(thrust_gain.max_gain) ||
      thrust_gain.min_gain > 1.0 || thrust_gain.max_gain < 1.0) {
    return "thrust_gain: need 0 < min_gain <= 1 <= max_gain";
  }
  if (!finite_nonneg(battery_sag.rate_per_s)) return "battery_sag.rate_per_s must be >= 0";
  if (!finite_pos(battery_sag.floor) || battery_sag.floor > 1.0) {
    return "battery_sag.floor must be in (0, 1]";
  }
  if (!finite_pos(battery_sag.time_constant_s)) return "battery_sag.time_constant_s must be > 0";
  if (battery_sag.shape != SagShape::kLinear && battery_sag.shape != SagShape::kExponential) {
    return "battery_sag.shape is not a SagShape";
  }
  for (int i = 0; i < 3; ++i) {
    if (!finite_nonneg(drag.linear_n_s_m[i]) || !finite_nonneg(drag.quadratic_n_s2_m2[i])) {
      return "drag coefficients must be finite and >= 0";
    }
    if (!std::isfinite(wind.mean_force_n[i])) return "wind.mean_force_n must be finite";
  }
  const TruthRateLoop& r = rate_loop;
  if (!finite_pos(r.bandwidth_per_s)) return "rate_loop.bandwidth_per_s must be > 0";
  if (!finite_pos(r.max_rate_rp_rad_s) || !finite_pos(r.max_rate_yaw_rad_s)) {
    return "rate_loop.max_rate_rp_rad_s and max_rate_yaw_rad_s must be > 0";
  }
  if (!finite_pos(r.max_accel_rp_rad_s2) || !finite_pos(r.max_accel_yaw_rad_s2)) {
    return "rate_loop.max_accel_rp_rad_s2 and max_accel_yaw_rad_s2 must be > 0";
  }
  if (!finite_nonneg(r.gyro_noise_rad_s) || !finite_nonneg(r.gyro_bias_sigma_rad_s)) {
    return "rate_loop.gyro_noise_rad_s and gyro_bias_sigma_rad_s must be >= 0";
  }
  if (!finite_nonneg(r.disturbance_rad_s) || !finite_pos(r.disturbance_time_constant_s)) {
    return "rate_loop.disturbance_rad_s must be >= 0 and disturbance_time_constant_s > 0";
  }
  if (!finite_pos(thrust_limit.max_thrust_n)) return "thrust_limit.max_thrust_n must be > 0";
  if (!finite_nonneg(wind.gust_sigma_n)) return "wind.gust_sigma_n must be >= 0";
  if (!finite_pos(wind.gust_time_constant_s)) return "wind.gust_time_constant_s must be > 0";
  if (!finite_pos(mass.mass_kg)) return "mass.mass_kg must be > 0";
  return {};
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
  mass_kg_ = cfg_.mass.enabled ? cfg_.mass.mass_kg : static_cast<double>(params_.mass_kg);
  rate_gain_ = cfg_.rate_loop.bandwidth_enabled ? cfg_.rate_loop.bandwidth_per_s
                                                : static_cast<double>(params_.rate_gain_per_s);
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

  // Per-flight draws are taken in a fixed order whether or not each effect is on.
  const double g_draw = 1.0 + cfg_.thrust_gain.sigma * flight.normal();
  double b_draw[3];
  for (double& b : b_draw) b = cfg_.rate_loop.gyro_bias_sigma_rad_s * flight.normal();
  gain0_ = cfg_.thrust_gain.enabled
               ? std::clamp(g_draw, cfg_.thrust_gain.min_gain, cfg_.thrust_gain.max_gain)
               : 1.0;
  for (int i = 0; i < 3; ++i) {
    bias_[i] = cfg_.rate_loop.gyro_noise_enabled ? b_draw[i] : 0.0;
    wind_n_[i] = cfg_.wind.enabled
                     ? cfg_.wind.mean_force_n[i] + cfg_.wind.gust_sigma_n * rng_wind_.normal()
                     : 0.0;
    dist_[i] = cfg_.rate_loop.disturbance_enabled
                   ? cfg_.rate_loop.disturbance_rad_s * rng_dist_.normal()
                   : 0.0;
  }

  x_ = initial;
  t_s_ = 0.0;
  thrust_n_ = mass_kg_ * static_cast<double>(params_.gravity_m_s2);
  contact_ = ContactEvent{};
  reset_done_ = true;
  check_contact();
}

double TruthSim::sag(double t_s) const {
  const TruthBatterySag& b = cfg_.battery_sag;
  if (!b.enabled) return 1.0;
  if (b.shape == SagShape::kLinear) return std::max(1.0 - b.rate_per_s * t_s, b.floor);
  return b.floor + (1.0 - b.floor) * std::exp(-t_s / b.time_constant_s);
}

double TruthSim::thrust_gain() const { return gain0_ * sag(t_s_); }

void TruthSim::derivative(double t_s, const double y[kN], const Held& in, double dy[kN]) const {
  const double target_n = gain0_ * sag(t_s) * in.thrust_cmd_n;
  double thrust_n;
  if (cfg_.motor_lag.enabled) {
    const double tau =
        target_n > y[kStateDim] ? cfg_.motor_lag.tau_up_s : cfg_.motor_lag.tau_down_s;
    dy[kStateDim] = (target_n - y[kStateDim]) / tau;
    thrust_n = y[kStateDim];
  } else {
    dy[kStateDim] = 0.0;
    thrust_n = target_n;
  }

  double f_ext[3] = {in.wind_n[0], in.wind_n[1], in.wind_n[2]};
  if (cfg_.drag.enabled) {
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

  if (cfg_.rate_loop.accel_limit_enabled) {
    const double a_rp = cfg_.rate_loop.max_accel_rp_rad_s2;
    const double a_y = cfg_.rate_loop.max_accel_yaw_rad_s2;
    dy[kRateP] = std::clamp(dy[kRateP], -a_rp, a_rp);
    dy[kRateQ] = std::clamp(dy[kRateQ], -a_rp, a_rp);
    dy[kRateR] = std::clamp(dy[kRateR], -a_y, a_y);
  }
}

void TruthSim::check_contact() noexcept {
  if (contact_.kind != Contact::kNone) return;
  const Contact c = arena_contact<double>(arena_, x_[kPx], x_[kPy], x_[kPz]);
  if (c == Contact::kNone) return;
  contact_.kind = c;
  contact_.time_s = t_s_;
  for (int i = 0; i < 3; ++i) contact_.position_m[i] = x_[kPx + i];
  for (int i = kVx; i <= kVz; ++i) x_[i] = 0.0;
  for (int i = kRateP; i <= kRateR; ++i) x_[i] = 0.0;
}

void TruthSim::step(const Control& cmd, double dt_s) noexcept {
  if (!configured_ || !reset_done_ || !(dt_s > 0.0) || !std::isfinite(dt_s)) return;
  const int n = std::max(1, static_cast<int>(std::ceil(dt_s / cfg_.max_substep_s - 1e-9)));
  const double h = dt_s / n;

  double rate_sat[3] = {finite_or_zero(cmd[kCmdP]), finite_or_zero(cmd[kCmdQ]),
                        finite_or_zero(cmd[kCmdR])};
  if (cfg_.rate_loop.saturation_enabled) {
    const double rp = cfg_.rate_loop.max_rate_rp_rad_s, ry = cfg_.rate_loop.max_rate_yaw_rad_s;
    rate_sat[0] = std::clamp(rate_sat[0], -rp, rp);
    rate_sat[1] = std::clamp(rate_sat[1], -rp, rp);
    rate_sat[2] = std::clamp(rate_sat[2], -ry, ry);
  }
  Held in{};
  in.thrust_cmd_n = finite_or_zero(cmd[kThrust]);
  if (cfg_.thrust_limit.enabled) {
    in.thrust_cmd_n = std::clamp(in.thrust_cmd_n, 0.0, cfg_.thrust_limit.max_thrust_n);
  }

  const double ou_decay = std::exp(-h / cfg_.wind.gust_time_constant_s);
  const double ou_kick = cfg_.wind.gust_sigma_n * std::sqrt(1.0 - ou_decay * ou_decay);
  const double d_decay = std::exp(-h / cfg_.rate_loop.disturbance_time_constant_s);
  const double d_kick = cfg_.rate_loop.disturbance_rad_s * std::sqrt(1.0 - d_decay * d_decay);

  for (int k = 0; k < n; ++k) {
    if (contact_.kind != Contact::kNone) {
      t_s_ += h;
      continue;
    }
    for (int i = 0; i < 3; ++i) {
      const double noise = cfg_.rate_loop.gyro_noise_enabled
                               ? cfg_.rate_loop.gyro_noise_rad_s * rng_gyro_.normal()
                               : 0.0;
      if (cfg_.rate_loop.disturbance_enabled) {
        dist_[i] = dist_[i] * d_decay + d_kick * rng_dist_.normal();
      }
      in.rate_cmd[i] = rate_sat[i] + dist_[i] - bias_[i] - noise;
      if (cfg_.wind.enabled) {
        const double gust = wind_n_[i] - cfg_.wind.mean_force_n[i];
        wind_n_[i] = cfg_.wind.mean_force_n[i] + gust * ou_decay + ou_kick * rng_wind_.normal();
      }
      in.wind_n[i] = wind_n_[i];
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
    thrust_n_ = cfg_.motor_lag.enabled ? y[kStateDim] : gain0_ * sag(t_s_) * in.thrust_cmd_n;
    check_contact();
  }
}

}  // namespace pi2rh
