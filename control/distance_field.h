// Geodesic distance to a goal around the arena's poles, on a grid: the optional terminal
// cost-to-go of the navigation cost (OptimizerConfig::terminal_weight). Built once per waypoint
// when the task loads (host, allocates); looked up in the rollouts by bilinear interpolation
// (host/device, no allocation).
//
// The field: nodes (x0 + i hx, y0 + j hy) span the arena, walls included. A node is blocked when it
// lies within R_i = radius_i + vehicle_radius + clearance of pole i's axis (the poles are vertical,
// so the field is 2-D). Free nodes that see the goal (the segment clears every inflated disc) get
// their straight-line distance exactly; the others get the length of an any-angle path found by
// Dijkstra over the 8-neighbour grid with Theta*'s parent relaxation (Nash et al., "Theta*:
// Any-Angle Path Planning on Grids", JAIR 2010): a node reached from s takes s's parent as its
// own when it sees it, so paths bend only at grid nodes near the discs' tangents instead of
// following the grid's 8 directions. Every value is the length of a polyline from the node to the
// goal, so it is never below the straight-line distance, and above the exact geodesic by at most
// the slack of bending at grid nodes rather than on the discs (tests/control). Blocked and
// unreachable nodes continue the field inward (plain 8-neighbour Dijkstra from the free nodes),
// so the lookup keeps rising into a pole and stays >= the straight-line distance. A disc that
// reaches within 1.5 cells of the goal shrinks to leave the goal's cell free (a waypoint may sit
// closer to a pole than the clearance).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/arena.h"
#include "core/hd.h"

namespace pi2rh {

// What the rollouts see: plain values, trivially copyable (a GPU backend copies the node array to
// the device and points d there).
struct DistanceFieldView {
  const float* d = nullptr;  // [ny][nx] node values, metres; null: no field
  int nx = 0, ny = 0;        // >= 2 each
  float x0_m = 0.f, y0_m = 0.f;
  float inv_hx = 0.f, inv_hy = 0.f;  // 1 / node spacing, per metre
};

// Bilinear interpolation of the node values at (x, y); points outside the grid take the value at
// the nearest point of its border. Branch-free apart from the clamps (vectorizes).
PI2RH_HD float field_lookup(const DistanceFieldView& f, float x, float y) {
  const float gx = clampv((x - f.x0_m) * f.inv_hx, 0.f, static_cast<float>(f.nx - 1));
  const float gy = clampv((y - f.y0_m) * f.inv_hy, 0.f, static_cast<float>(f.ny - 1));
  const int i = clampv(static_cast<int>(gx), 0, f.nx - 2);
  const int j = clampv(static_cast<int>(gy), 0, f.ny - 2);
  const float fx = gx - static_cast<float>(i), fy = gy - static_cast<float>(j);
  const float* p = f.d + static_cast<long>(j) * f.nx + i;
  const float lo = p[0] + fx * (p[1] - p[0]);
  const float hi = p[f.nx] + fx * (p[f.nx + 1] - p[f.nx]);
  return lo + fy * (hi - lo);
}

class DistanceField {
 public:
  // Builds the field to (goal_x, goal_y) over the arena with node spacing about grid_m (exactly
  // the arena's width / (nx - 1) and height / (ny - 1)). Empty on success, else why: grid_m not in
  // [0.005, 1] m, clearance_m not in [0, 1] m, more than kMaxNodes nodes, or the goal outside the
  // arena.
  std::string build(const Arena& arena, float goal_x, float goal_y, float grid_m,
                    float clearance_m);

  DistanceFieldView view() const noexcept;
  int nx() const noexcept { return nx_; }
  int ny() const noexcept { return ny_; }
  double node_x(int i) const noexcept { return x0_ + i * hx_; }
  double node_y(int j) const noexcept { return y0_ + j * hy_; }
  float at(int i, int j) const noexcept { return d_[static_cast<size_t>(j) * nx_ + i]; }
  bool blocked(int i, int j) const noexcept { return blocked_[static_cast<size_t>(j) * nx_ + i]; }
  // Free nodes that no path from the goal reaches (enclosed by discs); 0 for any sane layout.
  int unreachable() const noexcept { return unreachable_; }

  static constexpr long kMaxNodes = 4'000'000;  // 16 MB of floats per waypoint

 private:
  std::vector<float> d_;
  std::vector<std::uint8_t> blocked_;
  int nx_ = 0, ny_ = 0, unreachable_ = 0;
  double x0_ = 0, y0_ = 0, hx_ = 0, hy_ = 0;
};

}  // namespace pi2rh
