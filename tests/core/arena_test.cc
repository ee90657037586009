#include "core/arena.h"

#include <doctest/doctest.h>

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

TEST_CASE("arena_contact classifies floor, pole and walls") {
  const Arena a = one_pole();
  CHECK(arena_contact(a, 0.0, 0.0, 1.0) == Contact::kNone);
  CHECK(arena_contact(a, 0.0, 0.0, 0.04) == Contact::kFloor);
  CHECK(arena_contact(a, 1.0, 0.14, 1.0) == Contact::kObstacle);  // 0.14 < 0.1 + 0.05
  CHECK(arena_contact(a, 1.0, 0.16, 1.0) == Contact::kNone);
  CHECK(arena_contact(a, 2.6, 0.0, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, 0.0, -2.6, 1.0) == Contact::kLeftArena);
  CHECK(arena_contact(a, 0.0, 0.0, 2.6) == Contact::kLeftArena);
}

TEST_CASE("arena_hit agrees with arena_contact") {
  const Arena a = one_pole();
  for (float x = -3.f; x <= 3.f; x += 0.05f) {
    for (float z = -0.2f; z <= 2.8f; z += 0.1f) {
      const float y = 0.5f * x - 0.3f;
      CHECK(arena_hit(a, x, y, z) == (arena_contact(a, x, y, z) != Contact::kNone));
    }
  }
}

}  // namespace
}  // namespace pi2rh
