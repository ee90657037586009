// The geofence (safety/geofence.h): the box by hand from the arena and margins, projections and
// distances by hand, and the plan check against straight-line paths a level hover-thrust plan
// must follow exactly (the model's own equations with no tilt and no thrust surplus).
#include "safety/geofence.h"

#include <cmath>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

Arena arena() {
  Arena a;  // x, y in [-2.5, 2.5], ceiling 2.5, floor 0
  return a;
}

// check_horizon 1 s: the whole of the 1 s plans below is checked.
Geofence fence(double margin = 0.5, double floor_margin = 0.2, double far = 0.3,
               double check_horizon = 1.0) {
  GeofenceConfig c;
  c.margin_m = margin;
  c.floor_margin_m = floor_margin;
  c.far_outside_m = far;
  c.check_horizon_s = check_horizon;
  Geofence f;
  REQUIRE(f.configure(c, arena()) == Status::kOk);
  return f;
}

// A level plan at the model's hover thrust: zero rates, so the vehicle keeps its velocity.
Plan hover_plan(TimeNs t0, int steps) {
  Plan p;
  p.t0_ns = t0;
  p.dt_ns = 20 * kNsPerMs;
  p.steps = steps;
  for (int i = 0; i < steps; ++i) p.u[i][kThrust] = QuadParams{}.hover_thrust_n();
  return p;
}

TEST_CASE("the fence is the arena moved in by the margins") {
  const Geofence f = fence();
  CHECK(f.lo()[0] == doctest::Approx(-2.0));
  CHECK(f.hi()[0] == doctest::Approx(2.0));
  CHECK(f.lo()[1] == doctest::Approx(-2.0));
  CHECK(f.hi()[1] == doctest::Approx(2.0));
  CHECK(f.lo()[2] == doctest::Approx(0.2));
  CHECK(f.hi()[2] == doctest::Approx(2.0));
  const double in[3] = {1.9, -1.9, 1.0};
  const double out[3] = {2.1, 0.0, 1.0};
  const double nan[3] = {std::nan(""), 0.0, 1.0};
  CHECK(f.contains(in));
  CHECK(!f.contains(out));
  CHECK(!f.contains(nan));
  // A margin that leaves no box is refused: at 2.0 m the box is x, y in [-0.5, 0.5] and z in
  // [0.2, 0.5]; raising the floor margin to 0.6 empties z.
  Geofence g;
  GeofenceConfig c;
  c.margin_m = 2.0;
  c.hold_inset_m = 0.1;
  CHECK(g.configure(c, arena()) == Status::kOk);
  CHECK(g.hi()[2] == doctest::Approx(0.5));
  c.floor_margin_m = 0.6;
  CHECK(g.configure(c, arena()) == Status::kInvalidArgument);
  // Nor one too small for the hold inset on both sides: z in [0.2, 0.5] is 0.3 m, less than
  // 2 x 0.2.
  c.floor_margin_m = 0.2;
  c.hold_inset_m = 0.2;
  CHECK(g.configure(c, arena()) == Status::kInvalidArgument);
  c = GeofenceConfig{};
  c.far_outside_m = 0.0;  // below its range
  CHECK(g.configure(c, arena()) == Status::kInvalidArgument);
}

TEST_CASE("nearest point inside and the distance outside") {
  const Geofence f = fence();
  const double p[3] = {2.4, -3.0, 0.05};
  double q[3];
  f.clamp(p, q);
  CHECK(q[0] == doctest::Approx(2.0));
  CHECK(q[1] == doctest::Approx(-2.0));
  CHECK(q[2] == doctest::Approx(0.2));
  // sqrt(0.4^2 + 1.0^2 + 0.15^2)
  CHECK(f.distance_outside(p) == doctest::Approx(std::sqrt(0.16 + 1.0 + 0.0225)));
  const double inside[3] = {0.0, 0.0, 1.0};
  CHECK(f.distance_outside(inside) == 0.0);
  // Hold points keep the 0.15 m inset.
  f.clamp_hold(p, q);
  CHECK(q[0] == doctest::Approx(1.85));
  CHECK(q[1] == doctest::Approx(-1.85));
  CHECK(q[2] == doctest::Approx(0.35));
  f.clamp(inside, q);
  CHECK(q[0] == 0.0);
  CHECK(q[2] == 1.0);
  // Far outside: beyond 0.3 m.
  const double near_out[3] = {2.29, 0.0, 1.0};
  const double far_out[3] = {2.31, 0.0, 1.0};
  CHECK(!f.far_outside(near_out));
  CHECK(f.far_outside(far_out));
}

TEST_CASE("a plan's predicted path: straight at hover thrust, checked against the walls") {
  const Geofence f = fence();
  // From x = 1.0 at 1.5 m/s towards +x, level, for a 1 s plan: the path ends at 2.5 > 2.0, so it
  // leaves (at 0.67 s); at 0.9 m/s it ends at 1.9 and stays inside.
  State x;
  x[kPx] = 1.0;
  x[kPz] = 1.0;
  x[kVx] = 1.5;
  const Plan p = hover_plan(0, 50);
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
  x[kVx] = 0.9;
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  // Only the rest of the plan counts: half of it has been flown at now = 0.5 s, so 1.5 m/s covers
  // 0.75 m more, to 1.75.
  x[kVx] = 1.5;
  CHECK(f.plan_check(p, x, 500 * kNsPerMs, QuadParams{}, 1.0) == PlanCheck::kInside);
  // A thrust gain above 1 makes hover thrust a climb: from z = 1.9 with gain 1.2 the vehicle
  // rises at 0.2 g: 0.98 m in 1 s, through the 2.0 m ceiling.
  State y;
  y[kPz] = 1.9;
  CHECK(f.plan_check(p, y, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  CHECK(f.plan_check(p, y, 0, QuadParams{}, 1.2) == PlanCheck::kLeaves);
  // Zero thrust is a fall: 0.5 g t^2 = 4.9 m in 1 s, through the 0.2 m floor.
  Plan drop = p;
  for (int i = 0; i < drop.steps; ++i) drop.u[i][kThrust] = 0.0f;
  CHECK(f.plan_check(drop, y, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
  // A start outside leaves at once.
  State out;
  out[kPx] = 2.2;
  out[kPz] = 1.0;
  CHECK(f.plan_check(p, out, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
}

TEST_CASE(
    "plan_margin_m: the path keeps the margin off the walls where a hold stops in the arena") {
  const auto with_margin = [](double m, double horizon) {
    GeofenceConfig c;
    c.check_horizon_s = horizon;
    c.plan_margin_m = m;
    Geofence f;
    REQUIRE(f.configure(c, arena()) == Status::kOk);
    return f;
  };
  // From x = 1.0 along +x for 1 s, level: at 0.92 m/s the path ends at 1.92, 8 cm short of the
  // 2.0 m wall; at 0.97 m/s at 1.97, inside the fence but within its 5 cm margin.
  State x;
  x[kPx] = 1.0;
  x[kPz] = 1.0;
  x[kVx] = 0.92;
  const Plan p = hover_plan(0, 50);
  CHECK(with_margin(0.05, 1.0).plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  x[kVx] = 0.97;
  CHECK(with_margin(0.05, 1.0).plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
  CHECK(with_margin(0.0, 1.0).plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  // The margin is on the walls only: 1.97 m up under the 2.0 m ceiling is inside.
  State up;
  up[kPz] = 1.97;
  CHECK(with_margin(0.05, 1.0).plan_check(p, up, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  // With the hold's stop model, where it applies: a hold from x = 1.0 at 0.97 m/s towards +x
  // (8 m/s^2, lag 0.08 s, jerk 50 m/s^3, no acceleration along v) stops after
  // 0.97 * 0.08 + (0.97 * 0.16 - 50 * 0.16^3 / 6) + (0.97 - 25 * 0.16^2)^2 / 16 = 0.205 m,
  // inside the arena: the margin holds, and check_stop false adds no stop-point check.
  const StopModel hold{8.0, 0.08, 50.0, false};
  CHECK(with_margin(0.05, 1.0).plan_check(p, x, 0, QuadParams{}, 1.0, hold) == PlanCheck::kLeaves);
  // Flying along the wall at x = 1.97 at 6 m/s (+y, from y = 0) the stop point is
  // 6 * 0.08 + (6 * 0.16 - 0.034) + (6 - 0.64)^2 / 16 = 3.20 m on, past the arena's 2.5 m wall: a
  // hold from here leaves the arena, so the margin does not force one; the 0.3 s path (to
  // y = 1.8) stays inside the fence and passes. Without the stop model the margin applies.
  State along;
  along[kPx] = 1.97;
  along[kPz] = 1.0;
  along[kVy] = 6.0;
  CHECK(with_margin(0.05, 0.3).plan_check(p, along, 0, QuadParams{}, 1.0, hold) ==
        PlanCheck::kInside);
  CHECK(with_margin(0.05, 0.3).plan_check(p, along, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
  // At 1 m/s along the wall the stop point (0.214 m on) is well inside: the margin holds.
  along[kVy] = 1.0;
  CHECK(with_margin(0.05, 0.3).plan_check(p, along, 0, QuadParams{}, 1.0, hold) ==
        PlanCheck::kLeaves);
  GeofenceConfig bad;
  bad.plan_margin_m = -0.01;
  CHECK(bad.validate().find("plan_margin_m") != std::string::npos);
  bad.plan_margin_m = 0.6;
  CHECK(bad.validate().find("plan_margin_m") != std::string::npos);
}

TEST_CASE("only the next check_horizon_s of a plan's path is checked") {
  // From x = 1.0 at 1.5 m/s towards +x the level path reaches the 2.0 m wall at 2/3 s.
  State x;
  x[kPx] = 1.0;
  x[kPz] = 1.0;
  x[kVx] = 1.5;
  const Plan p = hover_plan(0, 50);
  CHECK(fence(0.5, 0.2, 0.3, 0.7).plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kLeaves);
  CHECK(fence(0.5, 0.2, 0.3, 0.6).plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kInside);
  // The horizon runs from now, not from the plan's start: at now = 0.2 s (the state is now's,
  // 1.0 m from the wall) a 0.6 s horizon covers 0.9 m of the path: inside.
  CHECK(fence(0.5, 0.2, 0.3, 0.6).plan_check(p, x, 200 * kNsPerMs, QuadParams{}, 1.0) ==
        PlanCheck::kInside);
  State near = x;
  near[kPx] = 1.2;  // 0.8 m from the wall: reached at 0.533 s, inside a 0.6 s horizon
  CHECK(fence(0.5, 0.2, 0.3, 0.6).plan_check(p, near, 200 * kNsPerMs, QuadParams{}, 1.0) ==
        PlanCheck::kLeaves);
  // A horizon longer than what is left of the plan stops at the plan's end: at now = 0.5 s half a
  // second is left, 0.75 m at 1.5 m/s, to 1.75.
  CHECK(fence(0.5, 0.2, 0.3, 2.0).plan_check(p, x, 500 * kNsPerMs, QuadParams{}, 1.0) ==
        PlanCheck::kInside);
  GeofenceConfig bad;
  bad.check_horizon_s = 0.01;
  CHECK(bad.validate().find("check_horizon_s") != std::string::npos);
  bad.check_horizon_s = 5.0;
  CHECK(bad.validate().find("check_horizon_s") != std::string::npos);
}

TEST_CASE("stop_distance: braking, lag and the jerk-limited turn by hand") {
  // No lag and an instant turn: v^2 / (2 a).
  CHECK(stop_distance(3.0, -8.0, 8.0, 0.0, 1e9) == doctest::Approx(9.0 / 16.0));
  // Accelerating at 16 m/s^2 at 3 m/s, braking at 8, jerk 50, no lag: the turn takes
  // T = 24 / 50 = 0.48 s, covering 3 T + 8 T^2 - 50 T^3 / 6 = 2.3616 m and ending at
  // 3 + 16 T - 25 T^2 = 4.92 m/s, then 4.92^2 / 16 = 1.5129 m: 3.8745 m, most of it the turn.
  const double T = 0.48;
  const double x1 = 3.0 * T + 8.0 * T * T - 50.0 * T * T * T / 6.0;
  const double v1 = 3.0 + 16.0 * T - 25.0 * T * T;
  CHECK(stop_distance(3.0, 16.0, 8.0, 0.0, 50.0) == doctest::Approx(x1 + v1 * v1 / 16.0));
  CHECK(x1 + v1 * v1 / 16.0 == doctest::Approx(3.8745).epsilon(1e-4));
  // Already braking at low speed, towards a harder 20 m/s^2: it stops inside the turn, where
  // v + a t - j t^2 / 2 = 0 with v = 0.5, a = -8, j = 50: t = (-8 + sqrt(64 + 50)) / 50.
  const double t = (-8.0 + std::sqrt(64.0 + 50.0)) / 50.0;
  CHECK(stop_distance(0.5, -8.0, 20.0, 0.0, 50.0) ==
        doctest::Approx(0.5 * t - 4.0 * t * t - 50.0 * t * t * t / 6.0));
  // At rest, nothing.
  CHECK(stop_distance(0.0, 5.0, 8.0, 0.1, 50.0) == 0.0);
}

TEST_CASE("the optional stop-point check refuses a plan that leaves no room to stop") {
  GeofenceConfig c;
  c.stop_check = true;
  Geofence f;
  REQUIRE(f.configure(c, arena()) == Status::kOk);
  // From x = 1.0 at 0.9 m/s towards +x, level at hover thrust (no acceleration, so the stop
  // distance is v^2 / (2 a) with no lag and an instant turn): the path ends at 1.9, inside.
  State x;
  x[kPz] = 1.0;
  x[kPx] = 1.0;
  x[kVx] = 0.9;
  const Plan p = hover_plan(0, 50);
  const StopModel stop{8.0, 0.0, 1e9};
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0, StopModel{}) == PlanCheck::kInside);
  // 50 ms in: x = 1.045, v = 0.9: stop 1.045 + 0.81 / 16 = 1.096, inside.
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0, stop) == PlanCheck::kInside);
  // A slower hold, 0.3 m/s^2: 1.045 + 0.81 / 0.6 = 2.395, outside.
  const StopModel weak{0.3, 0.0, 1e9};
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0, weak) == PlanCheck::kLeaves);
}

TEST_CASE("a plan with a non-finite control or a bad shape is refused") {
  const Geofence f = fence();
  State x;
  x[kPz] = 1.0;
  Plan p = hover_plan(0, 50);
  p.u[49][kCmdQ] = std::nanf("");  // even in the last step
  CHECK(f.plan_check(p, x, 0, QuadParams{}, 1.0) == PlanCheck::kNonFinite);
  Plan empty = hover_plan(0, 0);
  CHECK(f.plan_check(empty, x, 0, QuadParams{}, 1.0) == PlanCheck::kNonFinite);
}

}  // namespace
}  // namespace pi2rh
