#include "safety/motion_reference.h"

#include <algorithm>
#include <cmath>

#include "core/range_check.h"

namespace pi2rh {
namespace {

constexpr double kZeta = 0.9;
constexpr double kPerpDamping = 4.0;  // 1/s, on the reference's velocity across the stop line
constexpr double kLandVelGain = 6.0;  // 1/s, the descent speed loop of the landing reference
constexpr double kEndTimeS = 0.15;    // s, the time constant of the braking law's soft end

double norm3(const double v[3]) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

}  // namespace

std::string ReferenceConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // 1 m/s^2 (a 4 m/s hold needs 8 m) to 1.5 g; max_accel above it is the braking law's headroom,
  // up to the hover controller's 2 g bound.
  check(in_range("brake_accel_m_s2", brake_accel_m_s2, 1.0, 15.0, "m/s^2"));
  check(in_range("max_accel_m_s2", max_accel_m_s2, brake_accel_m_s2, 20.0,
                 "m/s^2 (from brake_accel_m_s2)"));
  // 10 ms to 0.5 s: the vehicle re-tilts in ~0.1 s (the 11 rad/s attitude loop).
  check(in_range("reference_lag_s", lag_s, 0.01, 0.5, "s"));
  // 2 m/s^3 (a 4 m/s^2 change takes 2 s) to g x 10 rad/s.
  check(in_range("max_jerk_m_s3", max_jerk_m_s3, 2.0, 100.0, "m/s^3"));
  check(in_range("approach_omega_per_s", approach_omega_per_s, 0.3, 10.0, "1/s"));
  check(in_range("approach_speed_m_s", approach_speed_m_s, 0.05, 5.0, "m/s"));
  // Landing: a Crazyflie survives ~1 m/s contact; 0.05 m/s is the slowest that still lands.
  check(in_range("land_speed_m_s", land_speed_m_s, 0.05, 1.5, "m/s"));
  check(in_range("land_final_speed_m_s", land_final_speed_m_s, 0.02, land_speed_m_s,
                 "m/s (to land_speed_m_s)"));
  check(in_range("land_slow_height_m", land_slow_height_m, 0.0, 2.0, "m"));
  check(in_range("climb_speed_m_s", climb_speed_m_s, 0.05, 2.0, "m/s"));
  return e;
}

void MotionReference::start(ReferenceKind kind, const double p[3], const double v[3],
                            const double a[3], double yaw, const Geofence* fence,
                            double touchdown_z, double target_z) noexcept {
  kind_ = kind;
  touchdown_z_ = touchdown_z;
  for (int i = 0; i < 3; ++i) {
    ref_.p[i] = p[i];
    ref_.v[i] = v[i];
    ref_.a[i] = std::isfinite(a[i]) ? a[i] : 0.0;
  }
  // The reference starts with the vehicle's acceleration, but no more than it may ask for itself.
  // (Starting at the vehicle's full acceleration, up to 16 m/s^2 under the optimizer, made the
  // reference race on for longer while it turned: the lockstep stall holds then deviated more,
  // 0.10 against 0.08 m at worst over eight seeds.)
  const double an = norm3(ref_.a);
  if (an > cfg_.max_accel_m_s2) {
    for (double& x : ref_.a) x *= cfg_.max_accel_m_s2 / an;
  }
  ref_.yaw = yaw;
  for (double& x : ref_.j) x = 0.0;
  if (kind == ReferenceKind::kTakeoff) {
    target_[0] = p[0];
    target_[1] = p[1];
    target_[2] = target_z;
    return;
  }
  const int n = kind == ReferenceKind::kLand ? 2 : 3;
  double speed = 0.0;
  for (int i = 0; i < n; ++i) speed += v[i] * v[i];
  speed = std::sqrt(speed);
  // Where braking at brake_accel after turning the current acceleration around ends.
  double a_along = 0.0;
  for (int i = 0; i < n; ++i) a_along += speed > 1e-9 ? ref_.a[i] * v[i] / speed : 0.0;
  const double d =
      stop_distance(speed, a_along, cfg_.brake_accel_m_s2, cfg_.lag_s, cfg_.max_jerk_m_s3);
  double stop[3] = {p[0], p[1], p[2]};
  for (int i = 0; i < n; ++i) stop[i] = speed > 1e-9 ? p[i] + v[i] / speed * d : p[i];
  if (fence != nullptr && kind == ReferenceKind::kHold) {
    fence->clamp_hold(stop, target_);
  } else {
    for (int i = 0; i < 3; ++i) target_[i] = stop[i];
  }
  if (kind == ReferenceKind::kLand) target_[2] = touchdown_z;
}

void MotionReference::step_axes(double dt_s, int n) noexcept {
  double e[3] = {}, ad[3] = {};
  for (int i = 0; i < n; ++i) e[i] = target_[i] - ref_.p[i];
  double en = 0.0, v_along = 0.0;
  for (int i = 0; i < n; ++i) en += e[i] * e[i];
  en = std::sqrt(en);
  if (en > 1e-9) {
    for (int i = 0; i < n; ++i) v_along += ref_.v[i] * e[i] / en;
  }
  const double a_req = (en > 1e-9 && v_along > 0.0) ? v_along * v_along / (2.0 * en) : 0.0;
  const double w = cfg_.approach_omega_per_s;
  const double v_max =
      kind_ == ReferenceKind::kTakeoff ? cfg_.climb_speed_m_s : cfg_.approach_speed_m_s;
  // The braking law ends softly: below brake_accel * kEndTimeS of speed the deceleration falls
  // with the speed (v / kEndTimeS), so the reference's acceleration never steps from -brake_accel
  // to 0 at the stop, a step the vehicle could follow only ~0.2 s late.
  const double a_brake = std::min(a_req, v_along / kEndTimeS);
  if (a_brake >= 0.5 * cfg_.brake_accel_m_s2) {
    for (int i = 0; i < n; ++i) {
      const double along = e[i] / en;
      ad[i] = -a_brake * along - kPerpDamping * (ref_.v[i] - v_along * along);
    }
  } else {
    double vd[3] = {};
    double vdn = 0.0;
    for (int i = 0; i < n; ++i) {
      vd[i] = w / (2.0 * kZeta) * e[i];
      vdn += vd[i] * vd[i];
    }
    vdn = std::sqrt(vdn);
    if (vdn > v_max) {
      for (int i = 0; i < n; ++i) vd[i] *= v_max / vdn;
    }
    for (int i = 0; i < n; ++i) ad[i] = 2.0 * kZeta * w * (vd[i] - ref_.v[i]);
  }
  double an = 0.0;
  for (int i = 0; i < n; ++i) an += ad[i] * ad[i];
  an = std::sqrt(an);
  if (an > cfg_.max_accel_m_s2) {
    for (int i = 0; i < n; ++i) ad[i] *= cfg_.max_accel_m_s2 / an;
  }
  const double blend = 1.0 - std::exp(-dt_s / cfg_.lag_s);
  const double dj = cfg_.max_jerk_m_s3 * dt_s;
  for (int i = 0; i < n; ++i) {
    const double da = std::clamp((ad[i] - ref_.a[i]) * blend, -dj, dj);
    ref_.j[i] = da / dt_s;
    ref_.a[i] += da;
    ref_.v[i] += ref_.a[i] * dt_s;
    ref_.p[i] += ref_.v[i] * dt_s;
  }
}

void MotionReference::step(double dt_s) noexcept {
  if (!(dt_s > 0.0)) return;
  if (kind_ != ReferenceKind::kLand) {
    step_axes(dt_s, 3);
    return;
  }
  step_axes(dt_s, 2);
  const double vz_des = ref_.p[2] > touchdown_z_ + cfg_.land_slow_height_m
                            ? -cfg_.land_speed_m_s
                            : -cfg_.land_final_speed_m_s;
  const double az_des = std::clamp(kLandVelGain * (vz_des - ref_.v[2]), -cfg_.brake_accel_m_s2,
                                   cfg_.brake_accel_m_s2);
  const double blend = 1.0 - std::exp(-dt_s / cfg_.lag_s);
  const double dj = cfg_.max_jerk_m_s3 * dt_s;
  const double daz = std::clamp((az_des - ref_.a[2]) * blend, -dj, dj);
  ref_.j[2] = daz / dt_s;
  ref_.a[2] += daz;
  ref_.v[2] += ref_.a[2] * dt_s;
  ref_.p[2] += ref_.v[2] * dt_s;
}

bool MotionReference::takeoff_reached() const noexcept {
  return kind_ == ReferenceKind::kTakeoff && std::abs(ref_.p[2] - target_[2]) < 0.05 &&
         norm3(ref_.v) < 0.1;
}

}  // namespace pi2rh
