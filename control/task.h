// The navigation task (Williams et al. 2014, §5): fly between waypoints around pole obstacles for
// a number of laps; the goal switches to the next waypoint once the vehicle is within
// switch_radius_m, and the controller only ever sees the active waypoint.
#pragma once

#include <string>
#include <type_traits>

#include "control/cost.h"
#include "core/arena.h"
#include "core/hd.h"
#include "core/types.h"

namespace pi2rh {

inline constexpr int kMaxWaypoints = 16;

// The optimizer's view of the task at one instant.
struct Goal {
  float position_m[3] = {0.f, 0.f, 1.f};
};

struct Task {
  Arena arena;
  CostParams cost;
  int n_waypoints = 0;
  float waypoints_m[kMaxWaypoints][3] = {};
  int laps = 4;
  float switch_radius_m = 0.25f;  // the paper's switching distance
  float start_yaw_rad = 0.0f;     // the vehicle starts hovering at waypoint 0
  float max_time_s = 120.0f;      // a trial that has not finished by then is "timed out"
  // Every value in a physically meaningful range and the layout consistent (waypoints in free
  // space, legs longer than the switching distance). Empty when valid.
  std::string validate() const;
};
static_assert(std::is_trivially_copyable_v<Task>);

// Tracks the active waypoint. Lap l is complete when the vehicle is back at waypoint 0 after
// visiting the others in order; the trial starts at waypoint 0 with waypoint 1 active.
class WaypointTracker {
 public:
  void reset(const Task& task) noexcept {
    task_ = &task;
    active_ = task.n_waypoints > 1 ? 1 : 0;
    legs_done_ = 0;
  }

  // Feed the vehicle position; returns true when the goal switched on this call.
  bool update(const double p[3]) noexcept {
    if (done()) return false;
    const float* w = task_->waypoints_m[active_];
    const double dx = p[0] - w[0], dy = p[1] - w[1], dz = p[2] - w[2];
    const double r = task_->switch_radius_m;
    if (!(dx * dx + dy * dy + dz * dz <= r * r)) return false;  // a NaN position reaches nothing
    ++legs_done_;
    active_ = (active_ + 1) % task_->n_waypoints;
    return true;
  }

  int active() const noexcept { return active_; }
  int legs_done() const noexcept { return legs_done_; }
  int laps_done() const noexcept { return legs_done_ / task_->n_waypoints; }
  bool done() const noexcept { return legs_done_ >= task_->laps * task_->n_waypoints; }
  Goal goal() const noexcept {
    Goal g;
    for (int i = 0; i < 3; ++i) g.position_m[i] = task_->waypoints_m[active_][i];
    return g;
  }

 private:
  const Task* task_ = nullptr;
  int active_ = 0;
  int legs_done_ = 0;
};

// The rollout cost of the navigation task: the paper's state cost toward the active waypoint.
// Satisfies the cost contract of control/sampling_optimizer.h.
struct NavigationCost {
  CostParams params;
  Arena arena;
  Goal goal;

  void set_goal(const Goal& g) noexcept { goal = g; }
  PI2RH_HD float running(const float* x, const float* /*u*/, int* crashed) const {
    return state_cost(params, arena, x, goal.position_m, crashed);
  }
  PI2RH_HD float control_cost_scale() const { return params.control_cost_scale; }
};
static_assert(std::is_trivially_copyable_v<NavigationCost>);

}  // namespace pi2rh
