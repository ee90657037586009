#include "control/task.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/range_check.h"

namespace pi2rh {

std::string Task::validate() const {
  std::ostringstream e;
  auto range = [&](const char* key, double v, double lo, double hi) {
    if (std::string m = in_range(key, v, lo, hi, ""); !m.empty()) e << m << "; ";
  };
  // An indoor motion-capture arena spans metres to tens of metres.
  constexpr double kMaxCoordM = 100.0;
  const Arena& a = arena;
  range("arena.x_m", a.x_min_m, -kMaxCoordM, kMaxCoordM);
  range("arena.x_m", a.x_max_m, -kMaxCoordM, kMaxCoordM);
  range("arena.y_m", a.y_min_m, -kMaxCoordM, kMaxCoordM);
  range("arena.y_m", a.y_max_m, -kMaxCoordM, kMaxCoordM);
  range("arena.z_max_m", a.z_max_m, -kMaxCoordM, kMaxCoordM);
  range("arena.floor_z_m", a.floor_z_m, -kMaxCoordM, kMaxCoordM);
  if (!(a.x_min_m < a.x_max_m)) e << "arena.x_m must have min < max; ";
  if (!(a.y_min_m < a.y_max_m)) e << "arena.y_m must have min < max; ";
  if (!(a.z_max_m > a.floor_z_m)) e << "arena.z_max_m must be above floor_z_m; ";
  // A Crazyflie 2.1 is 92 mm motor to motor; 1 m bounds any nano-quadrotor with its guard.
  range("arena.vehicle_radius_m", a.vehicle_radius_m, 0.0, 1.0);
  if (a.n_obstacles < 0 || a.n_obstacles > kMaxObstacles)
    e << "at most " << kMaxObstacles << " obstacles; ";
  for (int i = 0; i < a.n_obstacles && i < kMaxObstacles; ++i) {
    range("obstacle x_m", a.obs_x_m[i], -kMaxCoordM, kMaxCoordM);
    range("obstacle y_m", a.obs_y_m[i], -kMaxCoordM, kMaxCoordM);
    if (!(a.obs_radius_m[i] > 0.f && a.obs_radius_m[i] <= 10.f))
      e << "obstacle " << i << " radius_m must be in (0, 10]; ";
  }
  if (n_waypoints < 2 || n_waypoints > kMaxWaypoints)
    e << "the task needs 2 to " << kMaxWaypoints << " waypoints; ";
  range("laps", laps, 1, 100);
  range("max_time_s", max_time_s, 1e-3, 3600.0);
  range("start_yaw_rad", start_yaw_rad, -3.14159265358979, 3.14159265358979);
  // Switching closer than a few centimetres is below mocap and control precision; the upper
  // bound is checked against the legs below.
  range("switch_radius_m", switch_radius_m, 0.02, 5.0);
  for (int i = 0; i < n_waypoints && i < kMaxWaypoints; ++i) {
    const float* w = waypoints_m[i];
    for (int j = 0; j < 3; ++j) range("waypoints_m", w[j], -kMaxCoordM, kMaxCoordM);
    const Contact c = arena_contact(a, w[0], w[1], w[2]);
    if (c != Contact::kNone)
      e << "waypoint " << i << " is not free space (" << to_string(c) << "); ";
    // A leg shorter than the switching distance is "reached" the moment it starts.
    const float* v = waypoints_m[(i + 1) % n_waypoints];
    const double leg = std::sqrt((v[0] - w[0]) * (v[0] - w[0]) + (v[1] - w[1]) * (v[1] - w[1]) +
                                 (v[2] - w[2]) * (v[2] - w[2]));
    if (!(leg > switch_radius_m))
      e << "waypoints " << i << " and " << (i + 1) % n_waypoints
        << " are closer than switch_radius_m; ";
  }
  // Cost weights: float rollouts sum up to kMaxHorizon steps of cost; 1e6 per term keeps every
  // sum far from float overflow (3.4e38) and the weights' exp() meaningful.
  const CostParams& c = cost;
  range("cost.w_xy", c.w_xy, 0.0, 1e6);
  range("cost.w_z", c.w_z, 0.0, 1e6);
  range("cost.w_attitude", c.w_attitude, 0.0, 1e6);
  range("cost.w_velocity", c.w_velocity, 0.0, 1e6);
  range("cost.w_obstacle", c.w_obstacle, 0.0, 1e6);
  range("cost.w_crash", c.w_crash, 0.0, 1e6);
  range("cost.control_cost_scale", c.control_cost_scale, 0.0, 1e6);
  // exp(-k d^2): k = 1e4 per m^2 is a bump 1 cm wide, finer than any rollout step resolves.
  range("cost.obstacle_sharpness", c.obstacle_sharpness, 0.0, 1e4);
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

std::string build_waypoint_fields(const Task& task, float grid_m, float clearance_m,
                                  std::vector<DistanceField>* fields) {
  fields->assign(static_cast<size_t>(task.n_waypoints), DistanceField{});
  for (int i = 0; i < task.n_waypoints; ++i) {
    // A waypoint beyond the arena (the planner's arena is the fence, planning_task(): a task's
    // waypoint may lie between fence and wall) pulls towards the nearest point inside it.
    const float* w = task.waypoints_m[i];
    const float gx = std::clamp(w[0], task.arena.x_min_m, task.arena.x_max_m);
    const float gy = std::clamp(w[1], task.arena.y_min_m, task.arena.y_max_m);
    if (std::string e =
            (*fields)[static_cast<size_t>(i)].build(task.arena, gx, gy, grid_m, clearance_m);
        !e.empty())
      return "waypoint " + std::to_string(i) + ": " + e;
  }
  return {};
}

void attach_fields(const Task& task, const std::vector<DistanceField>& fields, float weight,
                   NavigationCost* cost) {
  cost->terminal_weight = weight;
  cost->n_fields = std::min(static_cast<int>(fields.size()), task.n_waypoints);
  for (int i = 0; i < cost->n_fields; ++i) {
    cost->fields[i] = fields[static_cast<size_t>(i)].view();
    cost->field_goal_m[i][0] = task.waypoints_m[i][0];
    cost->field_goal_m[i][1] = task.waypoints_m[i][1];
  }
  cost->set_goal(cost->goal);
}

}  // namespace pi2rh
