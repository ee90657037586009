// The navigation task (Williams et al. 2014, §5): fly between waypoints around pole obstacles for
// a number of laps; the goal switches to the next waypoint once the vehicle is within
// switch_radius_m, and the controller only ever sees the active waypoint.
#pragma once

#include <string>
#include <type_traits>
#include <vector>

#include "control/cost.h"
#include "control/distance_field.h"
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

// The terminal cost-to-go of the navigation task: weight times the field's geodesic distance at
// the state's (x, y), 0 without a field (f.d null). NavigationCost::terminal, and the CUDA fast
// kernel, which takes the field from its per-plan parameter block (gpu/fast_rollout.h).
PI2RH_HD float navigation_terminal(const DistanceFieldView& f, float weight, const float* x) {
  return f.d ? weight * field_lookup(f, x[kPx], x[kPy]) : 0.f;
}

// The rollout cost of the navigation task: the paper's state cost toward the active waypoint,
// plus an optional terminal cost-to-go, terminal_weight times the geodesic distance
// (control/distance_field.h) from the rollout's last state to the active waypoint. The paper's
// terminal cost is 0 (terminal_weight 0, or no fields attached). Satisfies the cost contract of
// control/sampling_optimizer.h. The fields are views: whoever attaches them keeps the
// DistanceFields alive (control/cpu_optimizer.cc).
struct NavigationCost {
  CostParams params;
  Arena arena;
  Goal goal;
  float terminal_weight = 0.f;  // cost per metre of geodesic distance at the horizon's end
  int n_fields = 0;             // one field per waypoint, matched to the goal by position
  float field_goal_m[kMaxWaypoints][2] = {};
  DistanceFieldView fields[kMaxWaypoints] = {};
  DistanceFieldView active{};  // the goal's field; d == nullptr: no terminal cost

  // Selects the field whose waypoint lies within 1 mm of the goal in x-y (none: terminal 0).
  void set_goal(const Goal& g) noexcept {
    goal = g;
    active = DistanceFieldView{};
    for (int i = 0; i < n_fields; ++i) {
      const float dx = g.position_m[0] - field_goal_m[i][0];
      const float dy = g.position_m[1] - field_goal_m[i][1];
      if (dx * dx + dy * dy <= 1e-6f) active = fields[i];
    }
  }
  PI2RH_HD float running(const float* x, const float* /*u*/, int* crashed) const {
    return state_cost(params, arena, x, goal.position_m, crashed);
  }
  PI2RH_HD float terminal(const float* x) const {
    return navigation_terminal(active, terminal_weight, x);
  }
  PI2RH_HD float control_cost_scale() const { return params.control_cost_scale; }
};
static_assert(std::is_trivially_copyable_v<NavigationCost>);

// One distance field per waypoint of the task (host, allocates; empty on success, else why).
std::string build_waypoint_fields(const Task& task, float grid_m, float clearance_m,
                                  std::vector<DistanceField>* fields);
// Points cost at the fields (one per waypoint, from build_waypoint_fields) with the given weight;
// the fields must outlive every copy of the cost.
void attach_fields(const Task& task, const std::vector<DistanceField>& fields, float weight,
                   NavigationCost* cost);

}  // namespace pi2rh
