#include "safety/vehicle_model.h"

#include <algorithm>
#include <cmath>

#include "models/rigid_body.h"

namespace pi2rh {
namespace {

// The weight of a sample falls with speed (halved at 1 m/s) and with tilt (cos^4).
constexpr double kSpeedScale = 1.0;  // m/s
// The prior fades over this many weighted seconds of data: e^-5 of it is left after 0.5 s of hover
// (the fly start hold), when the data's own step-to-step noise has averaged out (vehicle_model.h).
constexpr double kPriorFadeS = 0.1;

}  // namespace

void DeadReckoner::acceleration(const Setpoint& sp, double thrust_gain,
                                double out[3]) const noexcept {
  const SinCos3<double> s = sincos3(x_[kRoll], x_[kPitch], x_[kYaw]);
  double bz[3];
  body_z_world(s, bz);
  const double thrust =
      sp.mode == SetpointMode::kStop ? 0.0 : thrust_gain * static_cast<double>(sp.u[kThrust]);
  const double a = thrust / params_.mass_kg;
  const double speed = std::sqrt(x_[kVx] * x_[kVx] + x_[kVy] * x_[kVy] + x_[kVz] * x_[kVz]);
  const double drag = drag_linear_ + drag_quadratic_ * speed;
  out[0] = a * bz[0] - drag * x_[kVx];
  out[1] = a * bz[1] - drag * x_[kVy];
  out[2] = a * bz[2] - params_.gravity_m_s2 - drag * x_[kVz];
}

void DeadReckoner::step(double dt_s, const Setpoint& sp, double thrust_gain) noexcept {
  if (!(dt_s > 0.0)) return;
  double a[3];
  acceleration(sp, thrust_gain, a);
  if (sp.mode == SetpointMode::kRate || sp.mode == SetpointMode::kAttitude) {
    // The body-rate command: the setpoint's (kRate), or the onboard attitude P loop's as the
    // firmware runs it (sim/crazyflie_firmware.cc rate_demand): k_att (setpoint - angle) for roll
    // and pitch, saturated at the vehicle's rate limit, and the setpoint's yaw rate (kAttitude).
    // (A first-order attitude at k_att, without the rate loop's lag, ran ahead of the vehicle: a
    // blind brake it believed done in 0.3 s took the vehicle 0.5 s, and the hold then pushed it
    // on.) The rates follow the command at the model's rate gain; the angles integrate them.
    double cmd[3];
    for (int i = 0; i < 3; ++i) cmd[i] = static_cast<double>(sp.u[kCmdP + i]);
    if (sp.mode == SetpointMode::kAttitude) {
      const double lim = params_.max_rate_rp_rad_s;
      cmd[0] = std::clamp(k_att_ * (cmd[0] - x_[kRoll]), -lim, lim);
      cmd[1] = std::clamp(k_att_ * (cmd[1] - x_[kPitch]), -lim, lim);
    }
    const double blend = 1.0 - std::exp(-params_.rate_gain_per_s * dt_s);
    for (int i = 0; i < 3; ++i) x_[kRateP + i] += (cmd[i] - x_[kRateP + i]) * blend;
    const SinCos3<double> s = sincos3(x_[kRoll], x_[kPitch], x_[kYaw]);
    double de[3];
    euler_rates(s, x_[kRateP], x_[kRateQ], x_[kRateR], de);
    for (int i = 0; i < 3; ++i) x_[kRoll + i] += de[i] * dt_s;
  }
  for (int i = 0; i < 3; ++i) {
    x_[kPx + i] += (x_[kVx + i] + 0.5 * a[i] * dt_s) * dt_s;
    x_[kVx + i] += a[i] * dt_s;
  }
}

void ThrustGainEstimator::configure(const QuadParams& params, double time_constant_s,
                                    double prior_s, double min_gain, double max_gain,
                                    double motor_tau_up_s, double motor_tau_down_s) noexcept {
  tau_up_s_ = motor_tau_up_s;
  tau_down_s_ = motor_tau_down_s;
  g_ = params.gravity_m_s2;
  m_ = params.mass_kg;
  tau_s_ = time_constant_s;
  prior_s_ = prior_s;
  min_ = min_gain;
  max_ = max_gain;
  reset();
}

void ThrustGainEstimator::reset() noexcept {
  num_ = den_ = weight_s_ = 0.0;
  gain_ = 1.0;
  motor_n_ = -1.0;
}

void ThrustGainEstimator::update(double dt_s, double dvz_m_s, double thrust_n, double roll,
                                 double pitch, double speed_m_s) noexcept {
  if (!(dt_s > 0.0) || !std::isfinite(dvz_m_s) || !std::isfinite(thrust_n)) return;
  // The motor output over the step: exact for a command held over it (average of the
  // exponential approach).
  if (motor_n_ < 0.0) motor_n_ = thrust_n;
  const double tau = thrust_n > motor_n_ ? tau_up_s_ : tau_down_s_;
  double motor_mean = thrust_n;
  if (tau > 0.0) {
    const double decay = std::exp(-dt_s / tau);
    motor_mean = thrust_n + (motor_n_ - thrust_n) * tau / dt_s * (1.0 - decay);
    motor_n_ = thrust_n + (motor_n_ - thrust_n) * decay;
  } else {
    motor_n_ = thrust_n;
  }
  thrust_n = motor_mean;
  const double c = std::cos(roll) * std::cos(pitch);
  const double w = c * c * c * c / (1.0 + speed_m_s * speed_m_s / (kSpeedScale * kSpeedScale));
  if (!(w > 0.0) || !std::isfinite(w)) return;
  const double lambda = std::exp(-dt_s * w / tau_s_);
  num_ = lambda * num_ + w * (dvz_m_s + g_ * dt_s);
  den_ = lambda * den_ + w * thrust_n * c / m_ * dt_s;
  weight_s_ += w * dt_s;
  const double prior = g_ * prior_s_ * std::exp(-weight_s_ / kPriorFadeS);
  if (den_ + prior > 1e-6) gain_ = std::clamp((num_ + prior) / (den_ + prior), min_, max_);
}

}  // namespace pi2rh
