#include "safety/hover_controller.h"

#include <algorithm>
#include <cmath>

#include "core/range_check.h"

namespace pi2rh {
namespace {

constexpr double kPi = 3.14159265358979323846;

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * kPi);
  return a <= -kPi ? a + 2.0 * kPi : a;
}

}  // namespace

std::string HoverGains::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // Position gains: from a sluggish 0.3 rad/s loop to one at the attitude loop's own bandwidth
  // (omega_n = sqrt(kp) must stay well below the ~11 rad/s attitude loop, header).
  check(in_range("hover.pos_kp_per_s2", pos_kp_per_s2, 0.1, 100.0, "1/s^2"));
  check(in_range("hover.vel_kd_per_s", vel_kd_per_s, 0.1, 40.0, "1/s"));
  // Accelerations up to 2 g (a Crazyflie with the 0.48 N limit reaches ~1.7 g total, §11).
  check(in_range("hover.max_accel_xy_m_s2", max_accel_xy_m_s2, 0.1, 20.0, "m/s^2"));
  check(in_range("hover.max_accel_up_m_s2", max_accel_up_m_s2, 0.1, 20.0, "m/s^2"));
  // Below 1 g: more would ask for negative thrust.
  check(in_range("hover.max_accel_down_m_s2", max_accel_down_m_s2, 0.1, 9.0, "m/s^2"));
  check(in_range("hover.max_tilt_rad", max_tilt_rad, 0.05, 1.2, "rad"));
  // The attitude loop must stay inside the rate loop (15-25 /s, sim/truth_sim.h, the paper).
  check(in_range("hover.attitude_gain_per_s", attitude_gain_per_s, 0.5, 25.0, "1/s"));
  check(in_range("hover.yaw_gain_per_s", yaw_gain_per_s, 0.1, 25.0, "1/s"));
  // Up to 10x the truth simulator's drag; 0 switches the feed-forward off.
  check(in_range("hover.drag_linear_per_s", drag_linear_per_s, 0.0, 3.0, "1/s"));
  check(in_range("hover.drag_quadratic_per_m", drag_quadratic_per_m, 0.0, 0.7, "1/m"));
  return e;
}

Status HoverController::configure(const HoverGains& gains, const QuadParams& params) {
  if (!gains.validate().empty() || !params.valid()) return Status::kInvalidArgument;
  g_ = gains;
  params_ = params;
  return Status::kOk;
}

void HoverController::compute(const State& x, const HoverReference& ref, double thrust_gain,
                              HoverCommand* out) const noexcept {
  const double g = params_.gravity_m_s2, m = params_.mass_kg;
  const double speed = std::sqrt(ref.v[0] * ref.v[0] + ref.v[1] * ref.v[1] + ref.v[2] * ref.v[2]);
  const double drag = g_.drag_linear_per_s + g_.drag_quadratic_per_m * speed;
  double a[3];
  for (int i = 0; i < 3; ++i) {
    a[i] = ref.a[i] + drag * ref.v[i] + g_.pos_kp_per_s2 * (ref.p[i] - x[kPx + i]) +
           g_.vel_kd_per_s * (ref.v[i] - x[kVx + i]);
  }
  const double axy = std::hypot(a[0], a[1]);
  if (axy > g_.max_accel_xy_m_s2) {
    a[0] *= g_.max_accel_xy_m_s2 / axy;
    a[1] *= g_.max_accel_xy_m_s2 / axy;
  }
  a[2] = std::clamp(a[2], -g_.max_accel_down_m_s2, g_.max_accel_up_m_s2);
  double f[3] = {a[0], a[1], a[2] + g};  // f_z >= g - max_accel_down > 0 (validate)
  const double fh = std::hypot(f[0], f[1]);
  const double fh_max = f[2] * std::tan(g_.max_tilt_rad);
  if (fh > fh_max) {
    f[0] *= fh_max / fh;
    f[1] *= fh_max / fh;
  }
  for (int i = 0; i < 3; ++i) out->accel_m_s2[i] = f[i] - (i == 2 ? g : 0.0);

  const double cpsi = std::cos(ref.yaw), spsi = std::sin(ref.yaw);
  const double fx = cpsi * f[0] + spsi * f[1];
  const double fy = -spsi * f[0] + cpsi * f[1];
  const double pitch_d = std::atan2(fx, f[2]);
  const double roll_d = std::atan2(-fy, std::hypot(fx, f[2]));

  // Thrust along the current body z axis (models/rigid_body.h body_z_world).
  const double sphi = std::sin(x[kRoll]), cphi = std::cos(x[kRoll]);
  const double sth = std::sin(x[kPitch]), cth = std::cos(x[kPitch]);
  const double sps = std::sin(x[kYaw]), cps = std::cos(x[kYaw]);
  const double bz[3] = {cps * sth * cphi + sps * sphi, sps * sth * cphi - cps * sphi, cth * cphi};
  const double gain = thrust_gain > 0.1 ? thrust_gain : 1.0;
  double thrust = m * (f[0] * bz[0] + f[1] * bz[1] + f[2] * bz[2]) / gain;
  thrust = std::clamp(thrust, static_cast<double>(params_.min_thrust_n),
                      static_cast<double>(params_.max_thrust_n()));

  const double e_roll = roll_d - x[kRoll];
  const double e_pitch = pitch_d - x[kPitch];
  const double e_yaw = wrap_pi(ref.yaw - x[kYaw]);
  const double jx = cpsi * ref.j[0] + spsi * ref.j[1];
  const double jy = -spsi * ref.j[0] + cpsi * ref.j[1];
  const double droll = g_.attitude_gain_per_s * e_roll - jy / f[2];
  const double dpitch = g_.attitude_gain_per_s * e_pitch + jx / f[2];
  const double dyaw = g_.yaw_gain_per_s * e_yaw;
  // Body rates from Euler-angle rates (the inverse of models/rigid_body.h euler_rates).
  double p = droll - sth * dyaw;
  double q = cphi * dpitch + sphi * cth * dyaw;
  double r = -sphi * dpitch + cphi * cth * dyaw;
  const double rp = params_.max_rate_rp_rad_s, ry = params_.max_rate_yaw_rad_s;
  p = std::clamp(p, -rp, rp);
  q = std::clamp(q, -rp, rp);
  r = std::clamp(r, -ry, ry);

  out->rates[kCmdP] = static_cast<float>(p);
  out->rates[kCmdQ] = static_cast<float>(q);
  out->rates[kCmdR] = static_cast<float>(r);
  out->rates[kThrust] = static_cast<float>(thrust);
  out->attitude[kCmdP] = static_cast<float>(roll_d);
  out->attitude[kCmdQ] = static_cast<float>(pitch_d);
  out->attitude[kCmdR] = static_cast<float>(std::clamp(dyaw, -ry, ry));
  out->attitude[kThrust] = static_cast<float>(thrust);
}

}  // namespace pi2rh
