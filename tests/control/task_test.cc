// Task validation and the waypoint tracker's handling of a position that is not a number.
#include "control/task.h"

#include <cmath>
#include <string>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

Task two_points() {
  Task t;
  t.n_waypoints = 2;
  t.waypoints_m[0][2] = 1.f;
  t.waypoints_m[1][0] = 1.f;
  t.waypoints_m[1][2] = 1.f;
  return t;
}

TEST_CASE("a NaN position never reaches a waypoint") {
  const Task t = two_points();
  WaypointTracker w;
  w.reset(t);
  const double nan_p[3] = {std::nan(""), 0.0, 1.0};
  for (int i = 0; i < 10; ++i) CHECK_FALSE(w.update(nan_p));
  CHECK(w.legs_done() == 0);
  CHECK_FALSE(w.done());
  const double at_1[3] = {1.0, 0.0, 1.0};
  CHECK(w.update(at_1));
}

TEST_CASE("Task::validate accepts a sane task and names every bad value") {
  CHECK(two_points().validate().empty());
  Task t = two_points();
  t.cost.w_obstacle = INFINITY;
  CHECK(t.validate().find("cost.w_obstacle") != std::string::npos);
  t = two_points();
  t.switch_radius_m = 1.5f;  // the legs are 1 m long
  CHECK(t.validate().find("closer than switch_radius_m") != std::string::npos);
  t = two_points();
  t.arena.n_obstacles = 1;
  t.arena.obs_x_m[0] = 1.f;  // on top of waypoint 1
  t.arena.obs_radius_m[0] = 0.2f;
  CHECK(t.validate().find("waypoint 1 is not free space") != std::string::npos);
  t = two_points();
  t.n_waypoints = 1;
  CHECK(t.validate().find("waypoints") != std::string::npos);
  t = two_points();
  t.laps = 0;
  CHECK(t.validate().find("laps") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh
