#include "safety/geofence.h"

#include <algorithm>
#include <cmath>

#include "core/range_check.h"
#include "models/rigid_body.h"

namespace pi2rh {

double stop_distance(double v, double a_along, double accel, double lag_s, double jerk) noexcept {
  if (!(v > 0.0)) return 0.0;
  double x = 0.0;
  // The lag: the reference keeps the vehicle's acceleration.
  if (lag_s > 0.0) {
    const double v_lag = v + a_along * lag_s;
    if (v_lag <= 0.0) return v * v / (2.0 * -a_along);  // a_along < 0 stops it within the lag
    x += v * lag_s + 0.5 * a_along * lag_s * lag_s;
    v = v_lag;
  }
  // The turn: acceleration from a_along down to -accel at the jerk bound.
  const double turn = (a_along + accel) / jerk;
  if (turn > 0.0) {
    const double v_end = v + a_along * turn - 0.5 * jerk * turn * turn;
    if (v_end <= 0.0) {
      // v + a t - j t^2 / 2 = 0 within the turn.
      const double t = (a_along + std::sqrt(a_along * a_along + 2.0 * jerk * v)) / jerk;
      return x + v * t + 0.5 * a_along * t * t - jerk * t * t * t / 6.0;
    }
    x += v * turn + 0.5 * a_along * turn * turn - jerk * turn * turn * turn / 6.0;
    v = v_end;
  }
  return x + v * v / (2.0 * accel);
}

std::string GeofenceConfig::validate() const {
  std::string e;
  auto check = [&e](std::string m) {
    if (e.empty()) e = std::move(m);
  };
  // Up to 2 m: the paper's arena is 5 m across (configs/tasks/paper.yaml); configure() also
  // refuses a margin that leaves no box.
  check(in_range("fence_margin_m", margin_m, 0.0, 2.0, "m"));
  check(in_range("fence_floor_margin_m", floor_margin_m, 0.0, 2.0, "m"));
  // 5 cm (one vehicle radius, core/arena.h) to 2 m.
  check(in_range("far_outside_m", far_outside_m, 0.05, 2.0, "m"));
  check(in_range("hold_inset_m", hold_inset_m, 0.0, 1.0, "m"));
  // Within the shortest plan a 1 s horizon gives.
  check(in_range("stop_check_after_s", stop_check_after_s, 0.0, 1.0, "s"));
  // At least two 20 ms cycles; at most the longest plan (kMaxHorizon steps of 20 ms, 2.56 s).
  check(in_range("check_horizon_s", check_horizon_s, 0.04, 3.0, "s"));
  check(in_range("plan_margin_m", plan_margin_m, 0.0, 0.5, "m"));
  return e;
}

Status Geofence::configure(const GeofenceConfig& config, const Arena& arena) {
  if (!config.validate().empty()) return Status::kInvalidArgument;
  cfg_ = config;
  lo_[0] = arena.x_min_m + config.margin_m;
  hi_[0] = arena.x_max_m - config.margin_m;
  lo_[1] = arena.y_min_m + config.margin_m;
  hi_[1] = arena.y_max_m - config.margin_m;
  lo_[2] = arena.floor_z_m + config.floor_margin_m;
  hi_[2] = arena.z_max_m - config.margin_m;
  for (int i = 0; i < 3; ++i) {
    if (!(lo_[i] + 2.0 * config.hold_inset_m < hi_[i])) return Status::kInvalidArgument;
  }
  return Status::kOk;
}

bool Geofence::in_box(const double p[3], double walls, double floor,
                      double ceiling) const noexcept {
  const double lo[3] = {lo_[0] + walls, lo_[1] + walls, lo_[2] + floor};
  const double hi[3] = {hi_[0] - walls, hi_[1] - walls, hi_[2] - ceiling};
  for (int i = 0; i < 3; ++i) {
    if (!(p[i] >= lo[i] && p[i] <= hi[i])) return false;  // NaN is outside
  }
  return true;
}

bool Geofence::contains(const double p[3]) const noexcept { return in_box(p, 0.0, 0.0, 0.0); }

void Geofence::clamp(const double p[3], double out[3]) const noexcept {
  for (int i = 0; i < 3; ++i) {
    out[i] = std::isfinite(p[i]) ? std::clamp(p[i], lo_[i], hi_[i]) : 0.5 * (lo_[i] + hi_[i]);
  }
}

void Geofence::clamp_hold(const double p[3], double out[3]) const noexcept {
  const double d = cfg_.hold_inset_m;
  for (int i = 0; i < 3; ++i) {
    out[i] =
        std::isfinite(p[i]) ? std::clamp(p[i], lo_[i] + d, hi_[i] - d) : 0.5 * (lo_[i] + hi_[i]);
  }
}

double Geofence::distance_outside(const double p[3]) const noexcept {
  double s = 0.0;
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(p[i])) return HUGE_VAL;
    const double d = p[i] < lo_[i] ? lo_[i] - p[i] : (p[i] > hi_[i] ? p[i] - hi_[i] : 0.0);
    s += d * d;
  }
  return std::sqrt(s);
}

PlanCheck Geofence::plan_check(const Plan& plan, const State& x0, TimeNs now_ns,
                               const QuadParams& params, double thrust_gain,
                               const StopModel& sm) const noexcept {
  // a: the acceleration the plan's thrust gives at x (world).
  // in_arena: the stop point inside the arena (the fence grown back by its margins) instead.
  auto stop_inside = [&](const double* x, const double* a, bool in_arena = false) {
    if (!(sm.accel_m_s2 > 0.0)) return true;
    const double v = std::sqrt(x[kVx] * x[kVx] + x[kVy] * x[kVy] + x[kVz] * x[kVz]);
    double stop[3];
    for (int i = 0; i < 3; ++i) stop[i] = x[kPx + i];
    if (v >= 1e-9) {
      double a_along = 0.0;
      for (int i = 0; i < 3; ++i) a_along += a[i] * x[kVx + i] / v;
      const double d = stop_distance(v, a_along, sm.accel_m_s2, sm.lag_s, sm.jerk_m_s3);
      for (int i = 0; i < 3; ++i) stop[i] += x[kVx + i] / v * d;
    }
    return in_arena ? in_box(stop, -cfg_.margin_m, -cfg_.floor_margin_m, -cfg_.margin_m)
                    : contains(stop);
  };
  if (plan.steps < 1 || plan.steps > kMaxHorizon || plan.dt_ns <= 0) return PlanCheck::kNonFinite;
  for (int s = 0; s < plan.steps; ++s) {
    for (int c = 0; c < kControlDim; ++c) {
      if (!std::isfinite(plan.u[s][c])) return PlanCheck::kNonFinite;
    }
  }
  double x[kStateDim];
  for (int i = 0; i < kStateDim; ++i) x[i] = x0[i];
  if (!contains(&x[kPx])) return PlanCheck::kLeaves;
  const TimeNs t_end =
      std::min(plan.t0_ns + plan.steps * plan.dt_ns, now_ns + s_to_ns(cfg_.check_horizon_s));
  // Two Euler steps per plan step (10 ms at the paper's 20 ms): the explicit Euler error of one
  // 1 s path is then well below the model error the check carries anyway.
  const TimeNs h_ns = std::max<TimeNs>(1, plan.dt_ns / 2);
  const double m = params.mass_kg, g = params.gravity_m_s2, k = params.rate_gain_per_s;
  const TimeNs t_stop = now_ns + s_to_ns(cfg_.stop_check_after_s);
  bool stop_checked = !sm.check_stop;
  double dx[kStateDim] = {};
  // The path's box: the fence with its walls moved in by plan_margin_m, while a hold from here
  // would stop inside the arena. Where it would not (fast, near a wall), a hold is a crash where
  // the optimizer's own plan turns in time (a lockstep paper-task trial left the arena so with
  // the margin everywhere), and the margin would only force that hold.
  double pm = cfg_.plan_margin_m;
  if (pm > 0.0 && sm.accel_m_s2 > 0.0) {
    const Control& u0 = plan.at(std::max(now_ns, plan.t0_ns));
    const double rc0[3] = {u0[kCmdP], u0[kCmdQ], u0[kCmdR]};
    rigid_body_derivative<double>(x, rc0, thrust_gain * static_cast<double>(u0[kThrust]), m, g, k,
                                  nullptr, dx);
    if (!stop_inside(x, &dx[kVx], true)) pm = 0.0;
  }
  for (TimeNs t = std::max(now_ns, plan.t0_ns); t < t_end; t += h_ns) {
    const Control& u = plan.at(t);
    const double rate_cmd[3] = {u[kCmdP], u[kCmdQ], u[kCmdR]};
    rigid_body_derivative<double>(x, rate_cmd, thrust_gain * static_cast<double>(u[kThrust]), m, g,
                                  k, nullptr, dx);
    if (!stop_checked && t >= t_stop) {
      if (!stop_inside(x, &dx[kVx])) return PlanCheck::kLeaves;
      stop_checked = true;
    }
    const double h = static_cast<double>(std::min(h_ns, t_end - t)) * 1e-9;
    for (int i = 0; i < kStateDim; ++i) x[i] += h * dx[i];
    if (!in_box(&x[kPx], pm, 0.0, 0.0)) return PlanCheck::kLeaves;
  }
  if (!stop_checked && !stop_inside(x, &dx[kVx])) return PlanCheck::kLeaves;
  return PlanCheck::kInside;
}

}  // namespace pi2rh
