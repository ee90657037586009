#include "control/cost.h"

#include <cmath>

#include <doctest/doctest.h>

#include "control/task.h"

namespace pi2rh {
namespace {

Arena test_arena() {
  Arena a;
  a.n_obstacles = 2;
  a.obs_x_m[0] = 1.0f;
  a.obs_y_m[0] = 0.0f;
  a.obs_radius_m[0] = 0.1f;
  a.obs_x_m[1] = -1.0f;
  a.obs_y_m[1] = 1.0f;
  a.obs_radius_m[1] = 0.1f;
  return a;
}

TEST_CASE("state cost matches a hand computation of the paper's formula") {
  const CostParams c;
  const Arena a = test_arena();
  float x[kStateDim] = {};
  x[kPx] = 0.5f;
  x[kPy] = -0.2f;
  x[kPz] = 1.3f;
  x[kVx] = 1.0f;
  x[kVy] = -2.0f;
  x[kVz] = 0.5f;
  x[kRoll] = 0.1f;
  x[kPitch] = -0.2f;
  x[kYaw] = 0.3f;
  const float goal[3] = {1.5f, 0.8f, 1.0f};
  int crashed = 0;
  const float q = state_cost(c, a, x, goal, &crashed);
  // (x-Wx)^2 + (y-Wy)^2 + 10 (z-Wz)^2 = 1 + 1 + 0.9; 1/5 (0.01+0.04+0.09) = 0.028;
  // 1/10 (1 + 4 + 0.25) = 0.525; obstacles 100 (e^{-10(0.25+0.04)} + e^{-10(2.25+1.44)}).
  const double expected =
      1.0 + 1.0 + 0.9 + 0.028 + 0.525 + 100.0 * (std::exp(-2.9) + std::exp(-36.9));
  CHECK(q == doctest::Approx(expected).epsilon(1e-5));
  CHECK(crashed == 0);
}

TEST_CASE("crash indicator is sticky and adds w_crash") {
  const CostParams c;
  const Arena a = test_arena();
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  const float goal[3] = {0.f, 0.f, 1.f};
  int crashed = 0;
  const float free_q = state_cost(c, a, x, goal, &crashed);
  x[kPz] = 0.01f;  // below the vehicle radius: floor contact
  const float floor_q = state_cost(c, a, x, goal, &crashed);
  CHECK(crashed == 1);
  CHECK(floor_q == doctest::Approx(10.0 * 0.99 * 0.99 +
                                   100.0 * (std::exp(-10.0) + std::exp(-20.0)) + c.w_crash)
                       .epsilon(1e-5));
  x[kPz] = 1.0f;  // back in free space: the flag stays
  CHECK(state_cost(c, a, x, goal, &crashed) == doctest::Approx(free_q + c.w_crash));
  x[kPx] = 1.0f;  // inside the pole
  crashed = 0;
  (void)state_cost(c, a, x, goal, &crashed);
  CHECK(crashed == 1);
}

TEST_CASE("waypoint tracker switches within the radius and counts laps") {
  Task t;
  t.n_waypoints = 3;
  const float w[3][3] = {{0, 0, 1}, {2, 0, 1}, {1, 2, 1}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t.waypoints_m[i][j] = w[i][j];
  t.laps = 2;
  WaypointTracker tr;
  tr.reset(t);
  CHECK(tr.active() == 1);
  const double far[3] = {1.5, 0.0, 1.0};
  CHECK_FALSE(tr.update(far));              // 0.5 m away: no switch
  const double near[3] = {1.8, 0.1, 1.05};  // 0.23 m < 0.25 m
  CHECK(tr.update(near));
  CHECK(tr.active() == 2);
  CHECK(tr.goal().position_m[1] == 2.0f);
  for (int lap = 0; lap < 2; ++lap) {
    for (int i : {2, 0, 1}) {
      if (tr.done()) break;
      const double p[3] = {w[i][0], w[i][1], w[i][2]};
      CHECK(tr.update(p));
    }
  }
  CHECK(tr.done());
  CHECK(tr.laps_done() == 2);
  const double p0[3] = {0, 0, 1};
  CHECK_FALSE(tr.update(p0));  // no switching once done
}

}  // namespace
}  // namespace pi2rh
