// The geofence: the arena box (core/arena.h) shrunk by a margin on every wall and the ceiling and
// raised above the floor; the commander holds the vehicle inside it and checks each plan against
// it. Obstacles are not part of the fence (the optimizer's cost and the truth simulator's contact
// handle them).
//
// plan_check() flies a plan from the current state for check_horizon_s (or to its end, if
// sooner) through the analytic rigid body (models/rigid_body.h: r_dot = k (r_cmd - r),
// m a = g_hat R e3 F - m g e3), explicit Euler in double, and reports whether that predicted path
// stays inside, and whether the vehicle could still stop inside from where the plan puts it
// stop_check_after_s from now, as a hold reference would stop (stop_distance() below, at the
// hold's largest acceleration): a plan is flown for about one cycle before the next replaces it,
// and if that next one fails, the hold starts from there, so a plan racing towards a wall must
// leave it room. (Checking the stop point at the end of the horizon instead refuses half a dozen
// healthy plans per paper-task flight: their last steps, never flown, often dive at 1-2 m/s; the
// same dives are why the path is checked for check_horizon_s, not to the plan's end.) It is a
// prediction with the model's error (about 0.4 m after 1 s on the realistic truth simulator,
// README Table 1), re-run on every new plan, not a guarantee.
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
  // Hold points are placed this far inside the fence, so that the hold's own tracking error (up
  // to ~0.1 m while braking, tests/safety/hover_closed_loop_test.cc) does not carry it out.
  double hold_inset_m = 0.15;
  // The stop-point check (plan_check) is off by default: on the paper task the optimizer flies at
  // up to 4.5 m/s and 16 m/s^2 towards waypoints 0.4 m inside the fence, from where no hold at
  // 8 m/s^2 stops inside it, so it refuses 13-23 healthy plans a flight (README, the geofence).
  bool stop_check = false;
  double stop_check_after_s = 0.05;  // ~ a 20 ms cycle + a 10 ms deadline + margin
  // The predicted path is checked this far ahead of now (or to the plan's end, if sooner). Not the
  // whole 1 s: a plan is replaced every 20 ms, and its last steps are where the optimizer's stall
  // escape (a 30x terminal pull, configs/controllers/default.yaml) trades height for reach. With
  // the whole horizon checked, of 804 plans refused on one paper-task trial and 10 layouts, 601
  // left through the fence floor, all but 3 of them after 0.6 s, and a hold that refused every
  // such plan for 5 s landed one layout on the hold timeout. At 0.7 s all 50 layouts of
  // `--layouts random:50` complete and the fence tests hold (README, the fallback ladder).
  double check_horizon_s = 0.7;
  // The predicted path must keep this far inside the fence's walls (x and y), where a hold from
  // the current state would stop inside the arena (elsewhere a forced hold is the crash). The
  // optimizer plans inside the same smaller box (apps/lockstep.h: planning_task), so its plans
  // pass. Why: the vehicle follows a plan behind the mocap and pipeline latency, and a hold
  // engaged on a path that just touched the wall overshot it by up to 1.7 cm in real time (1 of
  // 10 `pi2rh fly` flights of configs/tasks/outside_fence.yaml without the margin; 0 of 10 with
  // it, 4.3 cm inside at most; README, the fallback ladder).
  double plan_margin_m = 0.05;
  std::string validate() const;
};

enum class PlanCheck : int { kInside = 0, kLeaves, kNonFinite };

// How far a hold reference (safety/motion_reference.h) travels along its velocity before it stops,
// from speed v and acceleration a_along (along v): for lag_s it keeps its acceleration, then turns
// it to -accel at the jerk bound, then brakes at accel:
//   turn T = (a_along + accel) / jerk:  x1 = v T + a T^2 / 2 - jerk T^3 / 6,
//                                       v1 = v + a T - jerk T^2 / 2;  then v1^2 / (2 accel)
// (stopping inside the turn when v reaches 0 there). At 3 m/s while accelerating at 16 m/s^2
// that is ~4 m, most of it the turn: the speed still grows while the tilt reverses.
double stop_distance(double v, double a_along, double accel, double lag_s, double jerk) noexcept;

// How a hold stops, for the plan check's stop point (MotionReference's parameters).
struct StopModel {
  double accel_m_s2 = 0.0;  // 0: no stop check, and plan_margin_m applies everywhere
  double lag_s = 0.0;
  double jerk_m_s3 = 1.0;
  bool check_stop = true;  // false: the model only decides where plan_margin_m applies
};

class Geofence {
 public:
  // kInvalidArgument for a bad config or when the shrunk box is empty (a margin too large for the
  // arena).
  Status configure(const GeofenceConfig& config, const Arena& arena);

  bool contains(const double p[3]) const noexcept;
  // The nearest point inside (the box projection).
  void clamp(const double p[3], double out[3]) const noexcept;
  // The nearest point of the box shrunk by hold_inset_m: where a hold may end.
  void clamp_hold(const double p[3], double out[3]) const noexcept;
  // Euclidean distance from p to the box; 0 inside.
  double distance_outside(const double p[3]) const noexcept;
  bool far_outside(const double p[3]) const noexcept {
    return distance_outside(p) > cfg_.far_outside_m;
  }

  // The plan's controls from now_ns to its end, flown from x (thrust times thrust_gain); with
  // stop.accel_m_s2 > 0 the stop point stop_check_after_s from now must be inside too.
  PlanCheck plan_check(const Plan& plan, const State& x, TimeNs now_ns, const QuadParams& params,
                       double thrust_gain, const StopModel& stop = {}) const noexcept;

  const double* lo() const noexcept { return lo_; }
  const double* hi() const noexcept { return hi_; }
  const GeofenceConfig& config() const noexcept { return cfg_; }

 private:
  // p inside the box with its walls (x, y), floor and ceiling moved in by these (out where < 0).
  bool in_box(const double p[3], double walls, double floor, double ceiling) const noexcept;

  GeofenceConfig cfg_;
  double lo_[3] = {};
  double hi_[3] = {};
};

}  // namespace pi2rh
