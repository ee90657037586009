// The layout generator's rules (apps/layout_generator.h) checked on 150 layouts with this file's
// own geometry (segment intersection by orientation signs, distances to lines by projection),
// not the generator's; determinism; all three patterns drawn; the rule checker catches breaks.
#include "apps/layout_generator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <set>
#include <string>

#include <doctest/doctest.h>

#include "apps/config_io.h"

namespace pi2rh {
namespace {

using V = std::array<double, 2>;
V wp(const Task& t, int i) { return {t.waypoints_m[i][0], t.waypoints_m[i][1]}; }
V pole(const Task& t, int i) { return {t.arena.obs_x_m[i], t.arena.obs_y_m[i]}; }
double dist(V a, V b) { return std::hypot(a[0] - b[0], a[1] - b[1]); }
double orient(V a, V b, V c) { return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]); }

// The point where segments a-b and c-d cross, if they properly cross.
bool crossing(V a, V b, V c, V d, V* at) {
  if (!(orient(a, b, c) * orient(a, b, d) < 0 && orient(c, d, a) * orient(c, d, b) < 0))
    return false;
  const double t = orient(c, d, a) / (orient(c, d, a) - orient(c, d, b));
  *at = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])};
  return true;
}

// Leg a-b passes between poles i and j: 0.5-1.5 m apart, the leg crosses their segment in its
// middle 30-70 %, 0.15 m clear of each pole's surface.
bool gate(const Task& t, V a, V b, int i, int j) {
  const V p = pole(t, i), q = pole(t, j);
  V c;
  if (dist(p, q) < 0.5 || dist(p, q) > 1.5 || !crossing(a, b, p, q, &c)) return false;
  const double f = dist(a, c) / dist(a, b);
  return f >= 0.3 && f <= 0.7 && dist(c, p) >= t.arena.obs_radius_m[i] + 0.15 &&
         dist(c, q) >= t.arena.obs_radius_m[j] + 0.15;
}

// Pole i's centre within 0.1 m of leg a-b's line, its foot at 30-70 % of the leg.
bool blocker(const Task& t, V a, V b, int i) {
  const V p = pole(t, i);
  const double len = dist(a, b);
  const double f = ((p[0] - a[0]) * (b[0] - a[0]) + (p[1] - a[1]) * (b[1] - a[1])) / (len * len);
  return f >= 0.3 && f <= 0.7 && std::abs(orient(a, b, p)) / len <= 0.1;
}

void check_rules(const Layout& l) {
  const Task& t = l.task;
  const Arena& a = t.arena;
  CAPTURE(l.index);
  CAPTURE(to_string(l.pattern));
  REQUIRE(t.n_waypoints == 3);
  REQUIRE(a.n_obstacles == 3);
  CHECK(t.validate() == "");
  // Rule 1.
  for (int i = 0; i < 3; ++i) {
    const V w = wp(t, i);
    CHECK(w[0] - a.x_min_m >= 0.8 - 1e-6);
    CHECK(a.x_max_m - w[0] >= 0.8 - 1e-6);
    CHECK(w[1] - a.y_min_m >= 0.8 - 1e-6);
    CHECK(a.y_max_m - w[1] >= 0.8 - 1e-6);
    CHECK(t.waypoints_m[i][2] == 1.f);  // the paper task's height
    const double leg = dist(w, wp(t, (i + 1) % 3));
    CHECK(leg >= 2.5 - 1e-6);
    CHECK(leg <= 4.0 + 1e-6);
    // Law of cosines at corner i.
    const double b = dist(w, wp(t, (i + 1) % 3)), c = dist(w, wp(t, (i + 2) % 3));
    const double opp = dist(wp(t, (i + 1) % 3), wp(t, (i + 2) % 3));
    CHECK(std::acos((b * b + c * c - opp * opp) / (2 * b * c)) >= 35.0 * M_PI / 180.0 - 1e-6);
  }
  // Rules 2 and 4.
  for (int i = 0; i < 3; ++i) {
    const V p = pole(t, i);
    const double r = a.obs_radius_m[i];
    CHECK(r >= 0.05 - 1e-6);
    CHECK(r <= 0.10 + 1e-6);
    CHECK(std::min({p[0] - a.x_min_m, a.x_max_m - p[0], p[1] - a.y_min_m, a.y_max_m - p[1]}) - r >=
          0.5 - 1e-6);
    for (int j = i + 1; j < 3; ++j) CHECK(dist(p, pole(t, j)) >= 0.5 - 1e-6);
    for (int w = 0; w < 3; ++w) CHECK(dist(p, wp(t, w)) >= 0.7 - 1e-6);
  }
  // Rule 3: the pattern's obstructions, and every lap obstructed at least twice.
  int gates = 0, blockers = 0;
  double narrowest = 0.0;
  for (int leg = 0; leg < 3; ++leg) {
    const V s = wp(t, leg), e = wp(t, (leg + 1) % 3);
    bool g = false, b = false;
    for (int i = 0; i < 3; ++i) {
      for (int j = i + 1; j < 3; ++j) {
        if (!gate(t, s, e, i, j)) continue;
        g = true;
        const double gap = dist(pole(t, i), pole(t, j));
        narrowest = narrowest == 0.0 ? gap : std::min(narrowest, gap);
      }
      b |= blocker(t, s, e, i);
    }
    gates += g;
    blockers += !g && b;
  }
  CHECK(gates + blockers >= 2);
  switch (l.pattern) {
    case LayoutPattern::kTwoGates: CHECK(gates >= 2); break;
    case LayoutPattern::kGateAndBlocker:
      CHECK(gates >= 1);
      CHECK(blockers >= 1);
      break;
    case LayoutPattern::kThreeBlockers: CHECK(blockers == 3); break;
  }
  CHECK(l.min_gate_gap_m == doctest::Approx(narrowest).epsilon(1e-6));
}

TEST_CASE("150 generated layouts keep every rule, by this test's own geometry") {
  const Task base = load_task("configs/tasks/paper.yaml");
  std::set<int> patterns;
  for (std::uint64_t seed : {1ULL, 2ULL, 77ULL}) {
    CAPTURE(seed);
    for (int i = 0; i < 50; ++i) {
      const Layout l = generate_layout(base, seed, i);
      check_rules(l);
      CHECK(layout_violations(l.task, l.pattern).empty());
      patterns.insert(static_cast<int>(l.pattern));
      // The base task's other settings carry over.
      CHECK(l.task.laps == base.laps);
      CHECK(l.task.switch_radius_m == base.switch_radius_m);
      CHECK(l.task.cost.w_obstacle == base.cost.w_obstacle);
      CHECK(l.task.arena.x_max_m == base.arena.x_max_m);
    }
  }
  CHECK(patterns.size() == 3);
}

TEST_CASE("a layout is a pure function of (base, seed, index); other seeds give other layouts") {
  const Task base = load_task("configs/tasks/paper.yaml");
  const Layout a = generate_layout(base, 5, 3), b = generate_layout(base, 5, 3);
  CHECK(std::memcmp(&a.task, &b.task, sizeof a.task) == 0);
  const Layout c = generate_layout(base, 6, 3), d = generate_layout(base, 5, 4);
  CHECK(std::memcmp(&a.task.waypoints_m, &c.task.waypoints_m, sizeof a.task.waypoints_m) != 0);
  CHECK(std::memcmp(&a.task.waypoints_m, &d.task.waypoints_m, sizeof a.task.waypoints_m) != 0);
}

TEST_CASE("layout_violations names the rule a task breaks") {
  const Task base = load_task("configs/tasks/paper.yaml");
  const Layout l = generate_layout(base, 1, 0);
  auto names = [](const std::vector<std::string>& v, const std::string& rule) {
    return std::any_of(v.begin(), v.end(),
                       [&](const std::string& s) { return s.rfind(rule, 0) == 0; });
  };
  Task t = l.task;
  t.arena.obs_x_m[0] = t.waypoints_m[1][0] + 0.3f;  // a pole within reach of waypoint 1
  t.arena.obs_y_m[0] = t.waypoints_m[1][1];
  CHECK(names(layout_violations(t, l.pattern), "rule 4"));
  t = l.task;
  t.arena.obs_radius_m[1] = 0.3f;
  CHECK(names(layout_violations(t, l.pattern), "rule 2"));
  t = l.task;
  t.waypoints_m[2][0] = t.arena.x_max_m - 0.2f;
  CHECK(names(layout_violations(t, l.pattern), "rule 1"));
  t = l.task;
  for (int i = 0; i < 3; ++i) {  // the poles moved out of every leg's way, to a far corner
    t.arena.obs_x_m[i] = t.arena.x_min_m + 0.7f + 0.55f * static_cast<float>(i);
    t.arena.obs_y_m[i] = t.arena.y_min_m + 0.65f;
  }
  const auto v = layout_violations(t, l.pattern);
  CHECK((names(v, "rule 3") || names(v, "rule 4")));
  // The paper's layout before the re-lay: two gates sharing a pole (legs 1->2 and 2->3).
  CHECK(leg_obstructions(load_task("tests/apps/data/wide_gates.yaml")) == "gg-");
}

}  // namespace
}  // namespace pi2rh
