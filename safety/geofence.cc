#include "safety/geofence.h"

#include <algorithm>
#include <cmath>

#include "core/range_check.h"
#include "models/rigid_body.h"

namespace pi2rh {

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
    if (!(lo_[i] < hi_[i])) return Status::kInvalidArgument;
  }
  return Status::kOk;
}

bool Geofence::contains(const double p[3]) const noexcept {
  for (int i = 0; i < 3; ++i) {
    if (!(p[i] >= lo_[i] && p[i] <= hi_[i])) return false;  // NaN is outside
  }
  return true;
}

void Geofence::clamp(const double p[3], double out[3]) const noexcept {
  for (int i = 0; i < 3; ++i) {
    out[i] = std::isfinite(p[i]) ? std::clamp(p[i], lo_[i], hi_[i]) : 0.5 * (lo_[i] + hi_[i]);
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
                               const QuadParams& params, double thrust_gain) const noexcept {
  if (plan.steps < 1 || plan.steps > kMaxHorizon || plan.dt_ns <= 0) return PlanCheck::kNonFinite;
  for (int s = 0; s < plan.steps; ++s) {
    for (int c = 0; c < kControlDim; ++c) {
      if (!std::isfinite(plan.u[s][c])) return PlanCheck::kNonFinite;
    }
  }
  double x[kStateDim];
  for (int i = 0; i < kStateDim; ++i) x[i] = x0[i];
  if (!contains(&x[kPx])) return PlanCheck::kLeaves;
  const TimeNs t_end = plan.t0_ns + plan.steps * plan.dt_ns;
  // Two Euler steps per plan step (10 ms at the paper's 20 ms): the explicit Euler error of one
  // 1 s path is then well below the model error the check carries anyway.
  const TimeNs h_ns = std::max<TimeNs>(1, plan.dt_ns / 2);
  const double m = params.mass_kg, g = params.gravity_m_s2, k = params.rate_gain_per_s;
  for (TimeNs t = std::max(now_ns, plan.t0_ns); t < t_end; t += h_ns) {
    const Control& u = plan.at(t);
    const double rate_cmd[3] = {u[kCmdP], u[kCmdQ], u[kCmdR]};
    double dx[kStateDim];
    rigid_body_derivative<double>(x, rate_cmd, thrust_gain * static_cast<double>(u[kThrust]), m,
                                  g, k, nullptr, dx);
    const double h = static_cast<double>(std::min(h_ns, t_end - t)) * 1e-9;
    for (int i = 0; i < kStateDim; ++i) x[i] += h * dx[i];
    if (!contains(&x[kPx])) return PlanCheck::kLeaves;
  }
  return PlanCheck::kInside;
}

}  // namespace pi2rh
