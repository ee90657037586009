#include "apps/layout_generator.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>

namespace pi2rh {
namespace {

using R = LayoutRules;
constexpr double kPi = 3.14159265358979323846;

struct P2 {
  double x = 0, y = 0;
};
P2 operator+(P2 a, P2 b) { return {a.x + b.x, a.y + b.y}; }
P2 operator-(P2 a, P2 b) { return {a.x - b.x, a.y - b.y}; }
P2 operator*(double s, P2 a) { return {s * a.x, s * a.y}; }
double dot(P2 a, P2 b) { return a.x * b.x + a.y * b.y; }
double cross(P2 a, P2 b) { return a.x * b.y - a.y * b.x; }
double norm(P2 a) { return std::hypot(a.x, a.y); }
P2 rotate(P2 a, double rad) {
  return {a.x * std::cos(rad) - a.y * std::sin(rad), a.x * std::sin(rad) + a.y * std::cos(rad)};
}

P2 waypoint(const Task& t, int i) { return {t.waypoints_m[i][0], t.waypoints_m[i][1]}; }
P2 pole(const Task& t, int i) { return {t.arena.obs_x_m[i], t.arena.obs_y_m[i]}; }

// Uniform in [lo, hi) from the generator's raw bits (the standard distributions are not specified
// bit for bit across libraries; this is).
double uniform(std::mt19937_64& g, double lo, double hi) {
  return lo + (hi - lo) * static_cast<double>(g() >> 11) * 0x1p-53;
}

// Whether leg a-b passes between poles i and j (rule 3's gate).
bool is_gate(const Task& t, P2 a, P2 b, int i, int j) {
  const P2 p = pole(t, i), q = pole(t, j);
  const double gap = norm(q - p);
  if (gap < R::kMinGapM || gap > R::kMaxGapM) return false;
  const P2 leg = b - a, pq = q - p;
  const double den = cross(leg, pq);
  if (std::abs(den) < 1e-12) return false;
  const double s = cross(p - a, pq) / den;   // along the leg
  const double u = cross(p - a, leg) / den;  // along p-q
  if (s < R::kMinCrossFraction || s > R::kMaxCrossFraction || u < 0.0 || u > 1.0) return false;
  const P2 c = a + s * leg;
  return norm(c - p) >= t.arena.obs_radius_m[i] + R::kGateMarginM &&
         norm(c - q) >= t.arena.obs_radius_m[j] + R::kGateMarginM;
}

// Whether pole i sits on leg a-b (rule 3's blocker).
bool is_blocker(const Task& t, P2 a, P2 b, int i) {
  const P2 leg = b - a, p = pole(t, i);
  const double len = norm(leg);
  const double s = dot(p - a, leg) / (len * len);
  const double off = std::abs(cross(leg, p - a)) / len;
  return s >= R::kMinCrossFraction && s <= R::kMaxCrossFraction && off <= R::kBlockerOffsetM;
}

// Places the poles of one draw for the pattern; the rules are checked afterwards.
void place_poles(std::mt19937_64& g, LayoutPattern pattern, Task* t) {
  Arena& a = t->arena;
  a.n_obstacles = 3;
  for (int i = 0; i < 3; ++i)
    a.obs_radius_m[i] = static_cast<float>(uniform(g, R::kMinRadiusM, R::kMaxRadiusM));
  auto set = [&](int i, P2 p) {
    a.obs_x_m[i] = static_cast<float>(p.x);
    a.obs_y_m[i] = static_cast<float>(p.y);
  };
  // The inward unit normal of leg i and the point at fraction f along it.
  const P2 centroid = (1.0 / 3.0) * (waypoint(*t, 0) + waypoint(*t, 1) + waypoint(*t, 2));
  auto inward = [&](int leg) {
    const P2 w0 = waypoint(*t, leg), w1 = waypoint(*t, (leg + 1) % 3);
    const P2 d = (1.0 / norm(w1 - w0)) * (w1 - w0);
    P2 n{-d.y, d.x};
    if (dot(n, centroid - w0) < 0) n = -1.0 * n;
    return n;
  };
  auto along = [&](int leg, double f) {
    const P2 w0 = waypoint(*t, leg), w1 = waypoint(*t, (leg + 1) % 3);
    return w0 + f * (w1 - w0);
  };
  const double tilt = R::kMaxGateTiltDeg * kPi / 180.0;
  auto frac = [&] { return uniform(g, R::kMinCrossFraction, R::kMaxCrossFraction); };
  auto blocker = [&](int i, int leg) {
    set(i, along(leg, frac()) + uniform(g, -R::kBlockerOffsetM, R::kBlockerOffsetM) * inward(leg));
  };
  // Two poles straddling leg `leg`: the gate's direction is the leg's normal tilted by up to
  // kMaxGateTiltDeg, the crossing point split between them at random.
  auto gate = [&](int i, int j, int leg) {
    const P2 c = along(leg, frac());
    const P2 d = rotate(inward(leg), uniform(g, -tilt, tilt));
    const double gap = uniform(g, R::kMinGapM, R::kMaxGapM);
    const double lo = a.obs_radius_m[i] + R::kGateMarginM;
    const double hi = gap - a.obs_radius_m[j] - R::kGateMarginM;
    const double o = uniform(g, lo, std::max(lo, hi));
    set(i, c + o * d);
    set(j, c - (gap - o) * d);
  };
  const int leg = static_cast<int>(uniform(g, 0.0, 3.0)) % 3;
  switch (pattern) {
    case LayoutPattern::kTwoGates: {
      // Gate on `leg` with pole 0 inside the triangle, then a gate on the next leg from pole 0
      // through a crossing point of that leg to pole 2.
      gate(0, 1, leg);
      const int next = (leg + 1) % 3;
      const P2 s = pole(*t, 0), c = along(next, frac());
      const P2 d = (1.0 / norm(c - s)) * (c - s);
      set(2, s + uniform(g, R::kMinGapM, R::kMaxGapM) * d);
      break;
    }
    case LayoutPattern::kGateAndBlocker: {
      gate(0, 1, leg);
      blocker(2, (leg + 1 + static_cast<int>(uniform(g, 0.0, 2.0)) % 2) % 3);
      break;
    }
    case LayoutPattern::kThreeBlockers:
      for (int i = 0; i < 3; ++i) blocker(i, i);
      break;
  }
}

}  // namespace

const char* to_string(LayoutPattern p) {
  switch (p) {
    case LayoutPattern::kTwoGates: return "two gates";
    case LayoutPattern::kGateAndBlocker: return "gate + blocker";
    case LayoutPattern::kThreeBlockers: return "three blockers";
  }
  return "?";
}

std::string leg_obstructions(const Task& t) {
  std::string out;
  for (int leg = 0; leg < t.n_waypoints; ++leg) {
    const P2 a = waypoint(t, leg), b = waypoint(t, (leg + 1) % t.n_waypoints);
    char c = '-';
    for (int i = 0; i < t.arena.n_obstacles && c == '-'; ++i) {
      for (int j = i + 1; j < t.arena.n_obstacles; ++j) {
        if (is_gate(t, a, b, i, j)) c = 'g';
      }
    }
    for (int i = 0; i < t.arena.n_obstacles && c == '-'; ++i) {
      if (is_blocker(t, a, b, i)) c = 'b';
    }
    out += c;
  }
  return out;
}

std::vector<std::string> layout_violations(const Task& t, LayoutPattern pattern) {
  std::vector<std::string> v;
  auto fail = [&](const std::string& why) { v.push_back(why); };
  const Arena& a = t.arena;
  if (t.n_waypoints != 3) fail("rule 1: three waypoints");
  if (a.n_obstacles != 3) fail("rule 2: three poles");
  if (!v.empty()) return v;
  for (int i = 0; i < 3; ++i) {
    const P2 w = waypoint(t, i);
    if (std::min({w.x - a.x_min_m, a.x_max_m - w.x, w.y - a.y_min_m, a.y_max_m - w.y}) <
        R::kWallMarginM)
      fail("rule 1: waypoint " + std::to_string(i) + " too close to a wall");
    const P2 n = waypoint(t, (i + 1) % 3), p = waypoint(t, (i + 2) % 3);
    const double leg = norm(n - w);
    if (leg < R::kMinLegM || leg > R::kMaxLegM)
      fail("rule 1: leg " + std::to_string(i) + " length " + std::to_string(leg));
    const double ang = std::acos(std::clamp(dot(n - w, p - w) / (norm(n - w) * norm(p - w)),
                                            -1.0, 1.0)) * 180.0 / kPi;
    if (ang < R::kMinAngleDeg) fail("rule 1: corner " + std::to_string(i) + " too sharp");
  }
  for (int i = 0; i < 3; ++i) {
    const P2 p = pole(t, i);
    const double r = a.obs_radius_m[i];
    if (r < R::kMinRadiusM - 1e-6 || r > R::kMaxRadiusM + 1e-6)
      fail("rule 2: pole " + std::to_string(i) + " radius");
    if (std::min({p.x - a.x_min_m, a.x_max_m - p.x, p.y - a.y_min_m, a.y_max_m - p.y}) - r <
        R::kWallGapM)
      fail("rule 2: pole " + std::to_string(i) + " too close to a wall");
    for (int j = i + 1; j < 3; ++j) {
      if (norm(pole(t, j) - p) < R::kMinGapM)
        fail("rule 2: poles " + std::to_string(i) + " and " + std::to_string(j) + " too close");
    }
    for (int w = 0; w < 3; ++w) {
      if (norm(waypoint(t, w) - p) < R::kReachM)
        fail("rule 4: pole " + std::to_string(i) + " within reach of waypoint " +
             std::to_string(w));
    }
  }
  const std::string legs = leg_obstructions(t);
  const auto gates = std::count(legs.begin(), legs.end(), 'g');
  const auto blockers = std::count(legs.begin(), legs.end(), 'b');
  const bool ok = pattern == LayoutPattern::kTwoGates        ? gates >= 2
                  : pattern == LayoutPattern::kGateAndBlocker ? gates >= 1 && blockers >= 1
                                                              : blockers == 3;
  if (!ok) fail(std::string("rule 3: legs '") + legs + "' do not make the pattern " +
                to_string(pattern));
  if (std::string e = t.validate(); !e.empty()) fail("rule 5: " + e);
  return v;
}

Layout generate_layout(const Task& base, std::uint64_t seed, int index) {
  std::mt19937_64 g(seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(index) * 0xBF58476D1CE4E5B9ULL + 1);
  Layout l;
  l.index = index;
  l.pattern = static_cast<LayoutPattern>(static_cast<int>(uniform(g, 0.0, 3.0)) % 3);
  const Arena& a = base.arena;
  const double z = base.n_waypoints > 0 ? base.waypoints_m[0][2] : 1.0;
  for (int draw = 1; draw <= 100000; ++draw) {
    Task t = base;
    t.n_waypoints = 3;
    for (int i = 0; i < 3; ++i) {
      t.waypoints_m[i][0] = static_cast<float>(
          uniform(g, a.x_min_m + R::kWallMarginM, a.x_max_m - R::kWallMarginM));
      t.waypoints_m[i][1] = static_cast<float>(
          uniform(g, a.y_min_m + R::kWallMarginM, a.y_max_m - R::kWallMarginM));
      t.waypoints_m[i][2] = static_cast<float>(z);
    }
    t.start_yaw_rad = 0.f;
    place_poles(g, l.pattern, &t);
    if (!layout_violations(t, l.pattern).empty()) continue;
    l.task = t;
    l.draws = draw;
    const std::string legs = leg_obstructions(t);
    l.min_gate_gap_m = 0.0;
    for (int i = 0; i < 3; ++i) {
      for (int j = i + 1; j < 3; ++j) {
        for (int leg = 0; leg < 3; ++leg) {
          if (is_gate(t, waypoint(t, leg), waypoint(t, (leg + 1) % 3), i, j)) {
            const double gap = norm(pole(t, j) - pole(t, i));
            l.min_gate_gap_m = l.min_gate_gap_m == 0.0 ? gap : std::min(l.min_gate_gap_m, gap);
          }
        }
      }
    }
    return l;
  }
  std::ostringstream m;
  m << "no layout in 100000 draws keeps the rules in this arena (layout " << index << ")";
  throw std::runtime_error(m.str());
}

}  // namespace pi2rh
