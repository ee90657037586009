// The references the hover controller tracks: a virtual point mass that starts exactly where the
// vehicle is (position, velocity and acceleration) and moves to a target without demanding more
// than the vehicle can do. Starting from the vehicle's own acceleration and bounding the
// reference's jerk (a first-order lag on its acceleration) is what lets the vehicle follow it
// closely from the first cycle: a hold engaged at 4 m/s cannot stop where it engaged, but it can
// track a braking reference that ends at the stop point.
//
// Per step (semi-implicit Euler, dt from the caller):
//   e = target - p, e_hat = e / |e|, v_along = v . e_hat
//   a_req = v_along^2 / (2 |e|)          (the deceleration that stops exactly at the target)
//   a_req >= brake_accel / 2:  a_des = -a_req e_hat - k_perp (v - v_along e_hat)   (braking)
//   otherwise:                 a_des = 2 zeta w (v_des - v),  v_des = sat(w e / (2 zeta), v_max)
//   |a_des| <= max_accel;  a += clamp((a_des - a)(1 - exp(-dt / lag)), +-max_jerk dt);
//   v += a dt;  p += v dt
// The jerk bound is the vehicle's: a change of acceleration is a change of tilt, which the rate
// loop makes at a few rad/s (5 rad/s saturation in sim/truth_sim.h), i.e. ~g x 5 rad/s; the
// hover controller feeds the jerk forward as tilt rate, so the vehicle turns with the reference.
// Hold: the target is the stop point p0 + v0_hat stop_distance(|v0|, a0 along v0, brake_accel)
// (safety/geofence.h), moved to the nearest point
// hold_inset_m inside the geofence when it lies beyond that (the braking law then asks for more,
// up to max_accel).
// Landing: the same law in x-y toward the x-y stop point; z descends at land_speed_m_s and at
// land_final_speed_m_s below land_slow_height_m above the touchdown height, without a floor.
// Take-off: the target is straight above the start, approached at most at climb_speed_m_s.
//
// Pure; start()/step() are noexcept and allocation-free.
#pragma once

#include <string>

#include "safety/geofence.h"
#include "safety/hover_controller.h"

namespace pi2rh {

struct ReferenceConfig {
  double brake_accel_m_s2 = 4.0;      // planned deceleration of a hold
  double max_accel_m_s2 = 8.0;        // bound on the reference's acceleration
  double lag_s = 0.08;                // the reference acceleration's time constant
  double max_jerk_m_s3 = 50.0;        // and its rate limit: g x 5 rad/s of tilt rate
  double approach_omega_per_s = 3.0;  // the PD approach near the target (zeta 0.9)
  double approach_speed_m_s = 1.0;    // fastest approach of a target from rest
  double land_speed_m_s = 0.5;
  double land_final_speed_m_s = 0.2;
  double land_slow_height_m = 0.2;  // above the touchdown height
  double climb_speed_m_s = 0.5;
  std::string validate() const;
};

enum class ReferenceKind : int { kHold = 0, kLand, kTakeoff };

class MotionReference {
 public:
  void configure(const ReferenceConfig& c) noexcept { cfg_ = c; }
  // From the vehicle's position, velocity and acceleration (world frame) and yaw.
  // kHold: fence may be null (no clamping). kLand: touchdown_z is the height of the tracked point
  // when the vehicle rests on the floor. kTakeoff: target_z is the take-off height.
  void start(ReferenceKind kind, const double p[3], const double v[3], const double a[3],
             double yaw, const Geofence* fence, double touchdown_z, double target_z) noexcept;
  void step(double dt_s) noexcept;

  const HoverReference& ref() const noexcept { return ref_; }
  const double* target() const noexcept { return target_; }
  ReferenceKind kind() const noexcept { return kind_; }
  // kTakeoff: within 5 cm of the target height and nearly at rest.
  bool takeoff_reached() const noexcept;

 private:
  void step_axes(double dt_s, int n_axes) noexcept;

  ReferenceConfig cfg_;
  ReferenceKind kind_ = ReferenceKind::kHold;
  HoverReference ref_;
  double target_[3] = {};
  double touchdown_z_ = 0.0;
};

}  // namespace pi2rh
