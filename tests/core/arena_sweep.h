// Straight-line sweeps through an arena with three poles, each with its expected contact worked out
// by hand (the s-intervals below), shared by the geometry test (tests/core/arena_test.cc) and the
// truth simulator's contact test (tests/sim/truth_sim_test.cc).
//
// Arena: walls x, y = +-2.5 m, ceiling 2.5 m, floor 0, vehicle radius 0.05 m (Arena defaults);
// poles P0 (1, 0) r 0.1, P1 (-1, 1.5) r 0.2, P2 (2.45, -2) r 0.1. Contact with a pole: the centre
// closer to the pole's axis than pole radius + vehicle radius (0.15, 0.25, 0.15 m); the floor:
// centre below floor + vehicle radius (0.05 m); walls and ceiling: the centre beyond them.
// Precedence: obstacle, then floor, then left arena.
#pragma once

#include <cmath>
#include <vector>

#include "core/arena.h"

namespace pi2rh::test {

inline Arena sweep_arena() {
  Arena a;
  a.n_obstacles = 3;
  const float x[3] = {1.0f, -1.0f, 2.45f}, y[3] = {0.0f, 1.5f, -2.0f}, r[3] = {0.1f, 0.2f, 0.1f};
  for (int i = 0; i < 3; ++i) {
    a.obs_x_m[i] = x[i];
    a.obs_y_m[i] = y[i];
    a.obs_radius_m[i] = r[i];
  }
  return a;
}

struct SweepInterval {
  double s_lo, s_hi;  // open interval of the line parameter
  Contact kind;
};

// Points p0 + s dir for s in [s_min, s_max]; dir is a unit vector.
struct SweepLine {
  const char* name;
  double p0[3];
  double dir[3];
  double s_min, s_max;
  std::vector<SweepInterval> expected;  // first interval containing s wins; else kNone
};

inline std::vector<SweepLine> sweep_lines() {
  constexpr Contact kObs = Contact::kObstacle, kFloor = Contact::kFloor,
                    kLeft = Contact::kLeftArena;
  // Half-chord of P0's 0.15 m contact circle on the line y = 0.149: sqrt(0.15^2 - 0.149^2).
  const double chord = std::sqrt(0.0225 - 0.022201);  // 0.0172916
  return {
      // x = -3 + s along y = 0, z = 1: out past the wall, through P0 (x in (0.85, 1.15)), out.
      {"x axis through P0",
       {-3, 0, 1},
       {1, 0, 0},
       0,
       6,
       {{-1, 0.5, kLeft}, {3.85, 4.15, kObs}, {5.5, 7, kLeft}}},
      // Same line at z = 0.03 (below the 0.05 m vehicle radius): floor, except inside P0.
      {"x axis at floor height",
       {-3, 0, 0.03},
       {1, 0, 0},
       0,
       6,
       {{3.85, 4.15, kObs}, {-1, 7, kFloor}}},
      // Same line at z = 2.501: above the ceiling, except inside P0 (poles are infinite).
      {"x axis above the ceiling",
       {-3, 0, 2.501},
       {1, 0, 0},
       0,
       6,
       {{3.85, 4.15, kObs}, {-1, 7, kLeft}}},
      // Diagonal (0.6, 0.8) through P1's axis at z = 1.5: |s| < 0.25 inside.
      {"diagonal through P1", {-1, 1.5, 1.5}, {0.6, 0.8, 0}, -0.6, 0.6, {{-0.25, 0.25, kObs}}},
      // Vertical at 0.12 m from P0's axis: inside the pole at every height, floor and ceiling too.
      {"vertical inside P0", {1, 0.12, -0.3}, {0, 0, 1}, 0, 3.1, {{-1, 4, kObs}}},
      // Vertical at the origin: z = -0.3 + s; floor below z = 0.05, out above z = 2.5.
      {"vertical at the origin",
       {0, 0, -0.3},
       {0, 0, 1},
       0,
       3.1,
       {{-1, 0.35, kFloor}, {2.8, 4, kLeft}}},
      // y = -3 + s at x = -2, z = 0.5: 1 m from P1's axis, so only the two walls.
      {"y line past P1", {-2, -3, 0.5}, {0, 1, 0}, 0, 6, {{-1, 0.5, kLeft}, {5.5, 7, kLeft}}},
      // Grazing P0 at 0.149 m from its axis: inside only within the half-chord of x = 1.
      {"graze P0 at 0.149", {0.9, 0.149, 1}, {1, 0, 0}, 0, 0.2, {{0.1 - chord, 0.1 + chord, kObs}}},
      // Passing 0.151 m from P0's axis: never inside.
      {"pass P0 at 0.151", {0.9, 0.151, 1}, {1, 0, 0}, 0, 0.2, {}},
      // x = 2 + s through P2 (x in (2.3, 2.6)), which pokes through the x = 2.5 wall: the pole
      // takes
      // precedence up to x = 2.6, then the vehicle is out.
      {"through P2 into the wall",
       {2, -2, 1},
       {1, 0, 0},
       0,
       0.8,
       {{0.3, 0.6, kObs}, {0.5, 1, kLeft}}},
  };
}

// Expected contact at parameter s; *margin receives the distance in s to the nearest interval end.
inline Contact sweep_expected(const SweepLine& l, double s, double* margin) {
  *margin = 1e9;
  for (const SweepInterval& iv : l.expected) {
    *margin = std::fmin(*margin, std::fmin(std::fabs(s - iv.s_lo), std::fabs(s - iv.s_hi)));
  }
  for (const SweepInterval& iv : l.expected) {
    if (s > iv.s_lo && s < iv.s_hi) return iv.kind;
  }
  return Contact::kNone;
}

}  // namespace pi2rh::test
