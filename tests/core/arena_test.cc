#include "core/arena.h"

#include <doctest/doctest.h>

#include "tests/core/arena_sweep.h"

namespace pi2rh {
namespace {

Arena one_pole() {
  Arena a;
  a.n_obstacles = 1;
  a.obs_x_m[0] = 1.0f;
  a.obs_y_m[0] = 0.0f;
  a.obs_radius_m[0] = 0.1f;
  return a;
}

TEST_CASE("arena_contact at hand-computed distances from a pole, the floor, walls and ceiling") {
  const Arena a = one_pole();
  // Pole (1, 0), radius 0.1, vehicle radius 0.05: contact closer than 0.15 m to the axis. Points at
  // distance d along (0.6, 0.8) and along -x, at three heights (an infinite cylinder).
  struct Case {
    double d;
    Contact want;
  };
  const Case cases[] = {
      {0.0, Contact::kObstacle},     // on the axis
      {0.05, Contact::kObstacle},    // inside the pole
      {0.1, Contact::kObstacle},     // on the pole's surface: the vehicle's centre is inside 0.15
      {0.1499, Contact::kObstacle},  // 0.1 mm inside pole + vehicle radius
      {0.1501, Contact::kNone},      // 0.1 mm outside
      {0.3, Contact::kNone},
  };
  for (const double z : {0.3, 1.0, 2.2}) {
    for (const Case& c : cases) {
      CAPTURE(c.d);
      CAPTURE(z);
      CHECK(arena_contact(a, 1.0 + 0.6 * c.d, 0.8 * c.d, z) == c.want);
      CHECK(arena_contact(a, 1.0 - c.d, 0.0, z) == c.want);
      CHECK(arena_contact(a, 1.0f - static_cast<float>(c.d), 0.0f, static_cast<float>(z)) ==
            c.want);
      CHECK(arena_hit(a, 1.0f - static_cast<float>(c.d), 0.0f, static_cast<float>(z)) ==
            (c.want != Contact::kNone));
    }
  }
  // The vehicle radius is part of the pole test: 0.1001 m from the axis touches with a 0.05 m
  // vehicle and not with a point vehicle.
  Arena point = a;
  point.vehicle_radius_m = 0.0f;
  CHECK(arena_contact(a, 1.1001, 0.0, 1.0) == Contact::kObstacle);
  CHECK(arena_contact(point, 1.1001, 0.0, 1.0) == Contact::kNone);
  CHECK(arena_contact(point, 1.0999, 0.0, 1.0) == Contact::kObstacle);

  // Floor: the centre below floor + 0.05 m. Walls and ceiling: the centre beyond them.
  CHECK(arena_contact(a, 0.0, 0.0, 0.0499) == Contact::kFloor);
  CHECK(arena_contact(a, 0.0, 0.0, 0.0501) == Contact::kNone);
  CHECK(arena_contact(point, 0.0, 0.0, 0.0001) == Contact::kNone);
  CHECK(arena_contact(a, 2.4999, 0.0, 1.0) == Contact::kNone);
  CHECK(arena_contact(a, 2.5001, 0.0, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, -2.5001, 0.0, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, 0.0, 2.5001, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, 0.0, -2.4999, 1.0) == Contact::kNone);
  CHECK(arena_contact(a, 0.0, -2.5001, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, 0.0, 0.0, 2.4999) == Contact::kNone);
  CHECK(arena_contact(a, 0.0, 0.0, 2.5001) == Contact::kLeftArena);
  // Precedence: obstacle before floor before walls.
  CHECK(arena_contact(a, 1.0, 0.0, 0.0) == Contact::kObstacle);
  CHECK(arena_contact(a, 3.0, 0.0, 0.0) == Contact::kFloor);
}

TEST_CASE("sweeps through poles, floor, ceiling and walls match the hand-derived intervals") {
  const Arena a = test::sweep_arena();
  int seen[4] = {};
  for (const test::SweepLine& l : test::sweep_lines()) {
    CAPTURE(l.name);
    for (double s = l.s_min; s <= l.s_max + 1e-12; s += 0.001) {
      double margin;
      const Contact want = test::sweep_expected(l, s, &margin);
      const double x = l.p0[0] + s * l.dir[0], y = l.p0[1] + s * l.dir[1],
                   z = l.p0[2] + s * l.dir[2];
      CAPTURE(s);
      // Exactly at an interval end the answer depends on rounding; 1e-9 m is far above double's.
      if (margin > 1e-9) {
        CHECK(arena_contact<double>(a, x, y, z) == want);
        ++seen[static_cast<int>(want)];
      }
      // The rollouts' float form (the cost's crash indicator): float positions round at ~1e-7 m
      // here, and the float arena's radii are the same floats.
      if (margin > 1e-5) {
        const auto xf = static_cast<float>(x), yf = static_cast<float>(y),
                   zf = static_cast<float>(z);
        CHECK(arena_contact<float>(a, xf, yf, zf) == want);
        CHECK(arena_hit<float>(a, xf, yf, zf) == (want != Contact::kNone));
      }
    }
  }
  // Every branch was exercised many times (1 mm steps).
  for (int k = 0; k < 4; ++k) CHECK(seen[k] > 100);
}

}  // namespace
}  // namespace pi2rh
