// The terminal cost's geodesic distance field (control/distance_field.h) against cases solved by
// hand: a straight corridor (exact straight-line distances), one pole (the tangent-arc-tangent
// geodesic), the bilinear lookup; never below the straight-line distance on random layouts; and
// the terminal cost in the navigation cost and in a rollout.
#include "control/distance_field.h"

#include <cmath>
#include <random>
#include <vector>

#include <doctest/doctest.h>

#include "control/sampling_optimizer.h"
#include "control/task.h"
#include "models/analytic_model.h"

namespace pi2rh {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The float a field stores for distance d: d rounded up (never below it), so within one float ulp.
double ulp(double d) { return std::nextafter(static_cast<float>(d), 1e30f) - static_cast<float>(d); }
// The library may compute a node's coordinates x0 + i h with a fused multiply-add (built with
// -march=native) and this file without: the straight-line distances then differ in the last
// double bits, far below a float ulp.
constexpr double kCoordRounding = 1e-12;

TEST_CASE("straight corridor: every node holds its exact straight-line distance to the goal") {
  Arena a;
  a.x_min_m = 0.f;
  a.x_max_m = 4.f;
  a.y_min_m = 0.f;
  a.y_max_m = 0.5f;
  DistanceField f;
  REQUIRE(f.build(a, 0.25f, 0.25f, 0.05f, 0.05f).empty());
  REQUIRE(f.nx() == 81);  // 4 m / 0.05 m + 1
  REQUIRE(f.ny() == 11);
  for (int j = 0; j < f.ny(); ++j) {
    for (int i = 0; i < f.nx(); ++i) {
      const double d = std::hypot(i * (4.0 / 80) - 0.25, j * (0.5 / 10) - 0.25);
      CAPTURE(i);
      CAPTURE(j);
      CHECK(static_cast<double>(f.at(i, j)) >= d - kCoordRounding);
      CHECK(static_cast<double>(f.at(i, j)) - d <= ulp(d) + kCoordRounding);
    }
  }
  CHECK(f.at(5, 5) == 0.f);  // the goal is node (5, 5)
  CHECK(f.unreachable() == 0);
}

// The geodesic from a to b around a disc of radius r at the origin when segment a-b cuts the
// disc: the tangent from each end plus the arc between the tangent points.
double around_disc(double ax, double ay, double bx, double by, double r) {
  const double da = std::hypot(ax, ay), db = std::hypot(bx, by);
  const double theta = std::acos(std::clamp((ax * bx + ay * by) / (da * db), -1.0, 1.0));
  return std::sqrt(da * da - r * r) + std::sqrt(db * db - r * r) +
         r * (theta - std::acos(r / da) - std::acos(r / db));
}

// Whether segment a-b stays at least r from the origin.
bool clear_of_disc(double ax, double ay, double bx, double by, double r) {
  const double dx = bx - ax, dy = by - ay;
  if (dx == 0.0 && dy == 0.0) return std::hypot(ax, ay) >= r;
  const double s = std::clamp(-(ax * dx + ay * dy) / (dx * dx + dy * dy), 0.0, 1.0);
  return std::hypot(ax + s * dx, ay + s * dy) >= r;
}

TEST_CASE("one pole: straight where the goal is in sight, else the tangent-arc-tangent geodesic") {
  Arena a;
  a.x_min_m = a.y_min_m = -2.f;
  a.x_max_m = a.y_max_m = 2.f;
  a.vehicle_radius_m = 0.05f;
  a.n_obstacles = 1;
  a.obs_radius_m[0] = 0.1f;
  // The disc: pole + vehicle + clearance, summed as the field sums them (floats, in double).
  const double h = 0.02, r = static_cast<double>(0.1f) + 0.05f + 0.05f;
  const double gx = -1.0, gy = 0.0;
  DistanceField f;
  REQUIRE(f.build(a, static_cast<float>(gx), static_cast<float>(gy), static_cast<float>(h),
                  0.05f)
              .empty());
  REQUIRE(f.nx() == 201);
  // Directly behind the pole, by hand: 2 sqrt(1 - 0.04) + 0.2 (pi - 2 acos(0.2)) = 2.0402 m.
  const double behind = 2.0 * std::sqrt(1.0 - 0.04) + 0.2 * (kPi - 2.0 * std::acos(0.2));
  CHECK(behind == doctest::Approx(around_disc(gx, gy, 1.0, 0.0, r)).epsilon(1e-7));  // r ~ 0.2
  // Bends sit on grid nodes just outside the disc rather than on it: a node next to the disc is
  // within one cell diagonal of it, so the path runs around a disc up to h sqrt(2) wider, which
  // lengthens the arc part by at most pi h sqrt(2) (half a turn); one more h sqrt(2) for the
  // chord from the last bend to the node.
  const double slack = (kPi + 1.0) * h * std::sqrt(2.0);
  double worst = 0.0;
  int shadowed = 0;
  for (int j = 0; j < f.ny(); ++j) {
    for (int i = 0; i < f.nx(); ++i) {
      const double x = f.node_x(i), y = f.node_y(j);
      if (std::hypot(x, y) < r) {
        CHECK(f.blocked(i, j));
        continue;
      }
      CHECK_FALSE(f.blocked(i, j));
      const double d = f.at(i, j);
      CAPTURE(x);
      CAPTURE(y);
      if (clear_of_disc(gx, gy, x, y, r)) {
        const double e = std::hypot(x - gx, y - gy);
        CHECK(d >= e - kCoordRounding);
        CHECK(d - e <= ulp(e) + kCoordRounding);
      } else {
        ++shadowed;
        const double e = around_disc(gx, gy, x, y, r);
        CHECK(d >= e - 1e-9);  // a path that clears the disc is never shorter than the geodesic
        CHECK(d <= e + slack);
        worst = std::max(worst, d - e);
      }
    }
  }
  MESSAGE("shadowed nodes " << shadowed << ", worst excess over the geodesic " << worst << " m");
  CHECK(shadowed > 1000);
  const int ib = 150, jb = 100;  // node (1, 0)
  REQUIRE(f.node_x(ib) == doctest::Approx(1.0));
  CHECK(f.at(ib, jb) >= behind);
  CHECK(f.at(ib, jb) <= behind + slack);
  // Into the pole the field keeps rising from the free node in front of it (-0.22, 0), by the
  // depth (0.22 m, along the grid row), and stays above the straight-line distance (1 m).
  REQUIRE(f.node_x(89) == doctest::Approx(-0.22));
  CHECK(f.at(100, 100) == doctest::Approx(f.at(89, 100) + 0.22).epsilon(1e-6));
  CHECK(f.at(100, 100) >= 1.0);
}

TEST_CASE("field_lookup: node values at nodes, bilinear between, clamped outside") {
  const float d[9] = {0.f, 1.f, 2.f,   //
                      3.f, 4.f, 5.f,   //
                      6.f, 8.f, 10.f};
  DistanceFieldView v;
  v.d = d;
  v.nx = v.ny = 3;
  v.x0_m = 1.f;
  v.y0_m = -1.f;
  v.inv_hx = 2.f;  // 0.5 m spacing in x
  v.inv_hy = 1.f;  // 1 m in y
  CHECK(field_lookup(v, 1.f, -1.f) == 0.f);
  CHECK(field_lookup(v, 2.f, 1.f) == 10.f);
  CHECK(field_lookup(v, 1.5f, 0.f) == 4.f);
  CHECK(field_lookup(v, 1.25f, -0.5f) == doctest::Approx((0.f + 1.f + 3.f + 4.f) / 4.f));
  CHECK(field_lookup(v, 1.75f, 0.5f) == doctest::Approx((4.f + 5.f + 8.f + 10.f) / 4.f));
  CHECK(field_lookup(v, 1.5f, 0.25f) == doctest::Approx(0.75f * 4.f + 0.25f * 8.f));
  CHECK(field_lookup(v, -5.f, 0.f) == 3.f);   // left of the grid: its left border
  CHECK(field_lookup(v, 9.f, 9.f) == 10.f);   // beyond the far corner
}

TEST_CASE("never below the straight-line distance: every node and lookup, random layouts") {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> pos(-2.f, 2.f), rad(0.05f, 0.3f);
  for (int layout = 0; layout < 6; ++layout) {
    CAPTURE(layout);
    Arena a;
    a.n_obstacles = 3 + layout % 3;
    for (int i = 0; i < a.n_obstacles; ++i) {
      a.obs_x_m[i] = pos(rng);
      a.obs_y_m[i] = pos(rng);
      a.obs_radius_m[i] = rad(rng);
    }
    const float gx = pos(rng), gy = pos(rng);
    DistanceField f;
    REQUIRE(f.build(a, gx, gy, 0.05f, 0.05f).empty());
    for (int j = 0; j < f.ny(); ++j)
      for (int i = 0; i < f.nx(); ++i)
        CHECK(static_cast<double>(f.at(i, j)) >=
              std::hypot(f.node_x(i) - gx, f.node_y(j) - gy) - kCoordRounding);
    // Bilinear interpolation of values that are >= a convex function is >= it; the lookup's float
    // arithmetic on values below 8 m adds a few ulps (4.8e-7 each): 4e-6.
    const DistanceFieldView v = f.view();
    for (int s = 0; s < 2000; ++s) {
      const float x = pos(rng) * 1.2f, y = pos(rng) * 1.2f;  // some beyond the walls
      const double cx = std::clamp(x, a.x_min_m, a.x_max_m), cy = std::clamp(y, a.y_min_m, a.y_max_m);
      CHECK(field_lookup(v, x, y) >= std::hypot(cx - gx, cy - gy) - 4e-6);
    }
  }
}

TEST_CASE("a goal inside a pole's clearance shrinks that disc; bad grids are refused") {
  Arena a;
  a.n_obstacles = 1;
  a.obs_radius_m[0] = 0.1f;
  DistanceField f;
  // The goal 0.18 m from the axis: outside pole + vehicle (0.15), inside the 0.2 m disc.
  REQUIRE(f.build(a, 0.18f, 0.f, 0.02f, 0.05f).empty());
  CHECK(f.unreachable() == 0);
  const DistanceFieldView v = f.view();
  CHECK(field_lookup(v, 0.18f, 0.f) < 0.03f);   // within a cell of the goal
  CHECK(field_lookup(v, 1.18f, 0.f) < 1.001f);  // in sight: straight
  CHECK_FALSE(f.build(a, 0.f, 0.f, 0.001f, 0.05f).empty());
  CHECK_FALSE(f.build(a, 0.f, 0.f, 0.05f, -0.1f).empty());
  CHECK_FALSE(f.build(a, 9.f, 0.f, 0.05f, 0.05f).empty());  // the goal outside the arena
}

// --- the terminal cost ---------------------------------------------------------------------------

Task three_point_task() {
  Task t;
  t.n_waypoints = 3;
  const float w[3][3] = {{-1.5f, -1.f, 1.f}, {1.5f, -1.f, 1.f}, {0.f, 1.5f, 1.f}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) t.waypoints_m[i][j] = w[i][j];
  t.arena.n_obstacles = 1;
  t.arena.obs_x_m[0] = 0.f;
  t.arena.obs_y_m[0] = -1.f;
  t.arena.obs_radius_m[0] = 0.1f;
  return t;
}

TEST_CASE("NavigationCost::terminal: weight x the active waypoint's field, none for other goals") {
  const Task task = three_point_task();
  std::vector<DistanceField> fields;
  REQUIRE(build_waypoint_fields(task, 0.05f, 0.05f, &fields).empty());
  REQUIRE(fields.size() == 3);
  NavigationCost cost{task.cost, task.arena, Goal{}};
  attach_fields(task, fields, 7.f, &cost);
  const float x[kStateDim] = {1.f, 0.5f, 1.f};
  for (int w = 0; w < 3; ++w) {
    CAPTURE(w);
    Goal g;
    for (int i = 0; i < 3; ++i) g.position_m[i] = task.waypoints_m[w][i];
    cost.set_goal(g);
    CHECK(cost.terminal(x) == 7.f * field_lookup(fields[static_cast<size_t>(w)].view(), 1.f, 0.5f));
  }
  // From (1.5, -1) to waypoint 0 the pole at (0, -1) is in the way: longer than 3 m.
  Goal g0;
  for (int i = 0; i < 3; ++i) g0.position_m[i] = task.waypoints_m[0][i];
  cost.set_goal(g0);
  const float behind[kStateDim] = {1.5f, -1.f, 1.f};
  CHECK(cost.terminal(behind) > 7.f * 3.f);
  Goal other;  // not a waypoint: no field, no terminal cost
  cost.set_goal(other);
  CHECK(cost.terminal(x) == 0.f);
}

TEST_CASE("a waypoint outside the arena: its field pulls towards the nearest point inside") {
  Task task = three_point_task();
  task.arena.x_min_m = task.arena.y_min_m = -2.f;
  task.arena.x_max_m = task.arena.y_max_m = 2.f;
  task.waypoints_m[1][0] = 2.3f;  // 0.3 m beyond the wall at x = 2 (behind the fence)
  task.waypoints_m[1][1] = 0.5f;
  std::vector<DistanceField> fields;
  REQUIRE(build_waypoint_fields(task, 0.05f, 0.05f, &fields).empty());
  const DistanceFieldView v = fields[1].view();
  CHECK(field_lookup(v, 2.f, 0.5f) == 0.f);  // the clamped goal (2, 0.5) is a node
  // In sight of the clamped goal: the straight-line distance to (2, 0.5), not to (2.3, 0.5).
  CHECK(field_lookup(v, 1.f, 0.5f) == doctest::Approx(1.0).epsilon(1e-6));
  CHECK(field_lookup(v, 2.f, 1.5f) == doctest::Approx(1.0).epsilon(1e-6));
}

TEST_CASE("the rollouts add the terminal cost of the last state: rollout 0 by hand") {
  const Task task = three_point_task();
  std::vector<DistanceField> fields;
  REQUIRE(build_waypoint_fields(task, 0.05f, 0.05f, &fields).empty());
  NavigationCost cost{task.cost, task.arena, Goal{}};
  attach_fields(task, fields, 20.f, &cost);
  for (Weighting wt : {Weighting::kTotal, Weighting::kPerStep}) {
    SamplingOptimizer<AnalyticModel, NavigationCost> o;
    OptimizerConfig c;
    c.rollouts = 64;
    c.iterations = 1;
    c.weighting = wt;
    REQUIRE(o.configure(c, AnalyticModel{}, cost).empty());
    for (int t = 0; t < c.horizon; ++t) {
      Control u;
      u[kCmdQ] = 0.3f;
      u[kThrust] = 0.3f;
      o.set_nominal(t, u);
    }
    Control nom[kMaxHorizon];
    for (int t = 0; t < c.horizon; ++t) nom[t] = o.nominal(t);
    Stamped<State> s;
    s.value[kPx] = -1.5;
    s.value[kPy] = -1.0;
    s.value[kPz] = 1.0;
    Goal g;
    for (int i = 0; i < 3; ++i) g.position_m[i] = task.waypoints_m[1][i];
    Stamped<Plan> p;
    REQUIRE(o.plan(s, g, &p) == Status::kOk);
    AnalyticModel m;
    float x[kStateDim] = {-1.5f, -1.f, 1.f};
    int crashed = 0;
    double j = 0.0, j_abs = 0.0;
    for (int t = 0; t < c.horizon; ++t) {
      m.step(x, nom[t].v, c.dt_s, nullptr);
      const double q = state_cost(task.cost, task.arena, x, g.position_m, &crashed);
      j += q;
      j_abs += q;
    }
    const double phi = 20.0 * field_lookup(fields[1].view(), x[kPx], x[kPy]);
    CHECK(phi > 10.0);
    // Float sum of T + 1 terms against a double one: (T + 1) 2^-24 of the summed terms.
    CHECK(std::abs(o.costs()[0] - (j + phi)) <= (c.horizon + 1) * 0x1p-24 * (j_abs + phi));
    if (wt == Weighting::kPerStep) {
      // The cost-to-go of the last step is the last running cost plus phi.
      const double last = o.cost_to_go(c.horizon - 1)[0];
      CHECK(last > phi);
      CHECK(o.cost_to_go(0)[0] == doctest::Approx(o.costs()[0]).epsilon(1e-5));
    }
  }
}

}  // namespace
}  // namespace pi2rh
