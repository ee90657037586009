// The geofence: the arena box (core/arena.h) shrunk by a margin on every wall and the ceiling and
// raised above the floor; the commander holds the vehicle inside it and checks each plan against
// it. Obstacles are not part of the fence (the optimizer's cost and the truth simulator's contact
// handle them).
//
// plan_check() flies a plan from the current state to its end through the analytic rigid body
// (models/rigid_body.h: r_dot = k (r_cmd - r), m a = g_hat R e3 F - m g e3), explicit Euler in
// double, and reports whether that predicted path stays inside. It is a prediction with the
// model's error (about 0.4 m after 1 s on the realistic truth simulator, README Table 1), re-run
// on every new plan, not a guarantee.
//
// Pure; everything here is noexcept, bounded (at most 2 kMaxHorizon Euler steps) and never
// allocates. Units: metres, world frame z up.
#pragma once

#include <string>

#include "core/arena.h"
#include "core/status.h"
#include "core/time.h"
#include "core/types.h"
#include "models/quad_params.h"

namespace pi2rh {

struct GeofenceConfig {
  double margin_m = 0.5;        // walls and ceiling moved in by this
  double floor_margin_m = 0.2;  // the lowest height flying and holding may use, above the floor
  double far_outside_m = 0.3;   // beyond the fence by more than this: land instead of hold
  std::string validate() const;
};

enum class PlanCheck : int { kInside = 0, kLeaves, kNonFinite };

class Geofence {
 public:
  // kInvalidArgument for a bad config or when the shrunk box is empty (a margin too large for the
  // arena).
  Status configure(const GeofenceConfig& config, const Arena& arena);

  bool contains(const double p[3]) const noexcept;
  // The nearest point inside (the box projection).
  void clamp(const double p[3], double out[3]) const noexcept;
  // Euclidean distance from p to the box; 0 inside.
  double distance_outside(const double p[3]) const noexcept;
  bool far_outside(const double p[3]) const noexcept {
    return distance_outside(p) > cfg_.far_outside_m;
  }

  // The plan's controls from now_ns to its end, flown from x (thrust times thrust_gain).
  PlanCheck plan_check(const Plan& plan, const State& x, TimeNs now_ns, const QuadParams& params,
                       double thrust_gain) const noexcept;

  const double* lo() const noexcept { return lo_; }
  const double* hi() const noexcept { return hi_; }
  const GeofenceConfig& config() const noexcept { return cfg_; }

 private:
  GeofenceConfig cfg_;
  double lo_[3] = {};
  double hi_[3] = {};
};

}  // namespace pi2rh
