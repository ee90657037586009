// Random navigation tasks in the paper's style (Williams et al. 2014, §5: three waypoints, three
// pole obstacles, four laps) for `pi2rh experiment --layouts random:N --layout-seed S`. The arena,
// heights, laps, switching radius, time limit and cost weights come from a base task (the --task
// file); the generator draws the waypoints and poles. Set-up code (allocates).
//
// The rules every layout obeys (checked by layout_violations(), which the generator runs on each
// draw, rejecting and redrawing until one passes; tests/apps/layout_generator_test.cc checks them
// again with its own geometry):
//  1. Waypoints: three, at the base task's first waypoint height, each at least kWallMarginM from
//     every wall; every leg kMinLegM to kMaxLegM long; every corner of the triangle at least
//     kMinAngleDeg.
//  2. Poles: three, radius kMinRadiusM to kMaxRadiusM; each pole's surface at least kWallGapM
//     from every wall; pole centres at least kMinGapM apart.
//  3. Obstruction, by one of three patterns drawn with equal odds:
//     - two gates (the paper's own layout): two consecutive legs each pass between two poles, the
//       two gates sharing one pole inside the triangle;
//     - gate + blocker: one leg passes between two poles, another leg has a pole on its line;
//     - three blockers: every leg has a pole on its line.
//     A gate is two poles kMinGapM to kMaxGapM apart (centre to centre) whose connecting segment
//     the leg crosses at kMinCrossFraction to kMaxCrossFraction of its length, with the crossing
//     point at least the pole's radius + kGateMarginM from each pole's centre. A blocker's centre
//     lies within kBlockerOffsetM of the leg's line, at kMinCrossFraction to kMaxCrossFraction of
//     its length. So every lap passes between or around obstacles at least twice.
//  4. Reach: every pole centre at least kReachM from every waypoint, so the vehicle hovering
//     within the switching radius of a waypoint stays clear of every pole's surface by
//     kReachM - 0.25 - 0.1 >= 0.35 m and each pole's obstacle term there is at most
//     100 exp(-10 kReachM^2) = 0.74.
//  5. The task passes Task::validate().
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "control/task.h"

namespace pi2rh {

struct LayoutRules {
  static constexpr double kWallMarginM = 0.8;
  static constexpr double kMinLegM = 2.5, kMaxLegM = 4.0;
  static constexpr double kMinAngleDeg = 35.0;
  static constexpr double kMinRadiusM = 0.05, kMaxRadiusM = 0.10;
  static constexpr double kWallGapM = 0.5;
  static constexpr double kMinGapM = 0.5, kMaxGapM = 1.5;
  static constexpr double kMinCrossFraction = 0.3, kMaxCrossFraction = 0.7;
  static constexpr double kGateMarginM = 0.15;
  static constexpr double kBlockerOffsetM = 0.1;
  static constexpr double kReachM = 0.7;
  static constexpr double kMaxGateTiltDeg = 25.0;  // gate segment against the leg's normal
};

enum class LayoutPattern : int { kTwoGates = 0, kGateAndBlocker, kThreeBlockers };
const char* to_string(LayoutPattern p);

struct Layout {
  Task task;
  LayoutPattern pattern = LayoutPattern::kTwoGates;
  int index = 0;
  double min_gate_gap_m = 0.0;  // the narrowest gate, centre to centre (0 without a gate)
  int draws = 0;                // draws rejected before this one passed, plus one
};

// Layout `index` of the sequence for `seed` (a pure function of base, seed and index). Throws
// std::runtime_error if the base task's arena cannot hold the rules (after 100000 draws).
Layout generate_layout(const Task& base, std::uint64_t seed, int index);

// The rules above that the task breaks, for a layout of the given pattern: empty when it keeps
// them all.
std::vector<std::string> layout_violations(const Task& task, LayoutPattern pattern);

// How leg i (waypoint i to i + 1) is obstructed: 'g' passes between two poles (a gate), 'b' has a
// pole on its line (a blocker), '-' neither (rule 3's definitions). The layout's pattern string
// is the three legs in order, e.g. "gg-".
std::string leg_obstructions(const Task& task);

}  // namespace pi2rh
