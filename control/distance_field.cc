#include "control/distance_field.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <sstream>
#include <utility>

namespace pi2rh {
namespace {

struct Disc {
  double x, y, r;
};

// Whether the segment a-b stays at least r from every disc's centre (touching counts as clear).
bool sees(const std::vector<Disc>& discs, double ax, double ay, double bx, double by) {
  const double dx = bx - ax, dy = by - ay, len2 = dx * dx + dy * dy;
  for (const Disc& c : discs) {
    double s = len2 > 0.0 ? ((c.x - ax) * dx + (c.y - ay) * dy) / len2 : 0.0;
    s = std::clamp(s, 0.0, 1.0);
    const double px = ax + s * dx - c.x, py = ay + s * dy - c.y;
    if (px * px + py * py < c.r * c.r) return false;
  }
  return true;
}

}  // namespace

std::string DistanceField::build(const Arena& a, float goal_x, float goal_y, float grid_m,
                                 float clearance_m) {
  if (!(grid_m >= 0.005f && grid_m <= 1.0f)) {
    std::ostringstream m;
    m << "terminal_grid_m must be in [0.005, 1] m (got " << grid_m << ")";
    return m.str();
  }
  if (!(clearance_m >= 0.f && clearance_m <= 1.f)) {
    std::ostringstream m;
    m << "terminal_clearance_m must be in [0, 1] m (got " << clearance_m << ")";
    return m.str();
  }
  if (!(goal_x >= a.x_min_m && goal_x <= a.x_max_m && goal_y >= a.y_min_m && goal_y <= a.y_max_m))
    return "the goal of a distance field lies outside the arena";
  const double w = static_cast<double>(a.x_max_m) - a.x_min_m;
  const double h = static_cast<double>(a.y_max_m) - a.y_min_m;
  const double cells_x = std::max(1.0, std::round(w / grid_m));
  const double cells_y = std::max(1.0, std::round(h / grid_m));
  if ((cells_x + 1) * (cells_y + 1) > static_cast<double>(kMaxNodes)) {
    std::ostringstream m;
    m << "a distance field of " << grid_m << " m over the arena needs more than " << kMaxNodes
      << " nodes; use a coarser terminal_grid_m";
    return m.str();
  }
  nx_ = static_cast<int>(cells_x) + 1;
  ny_ = static_cast<int>(cells_y) + 1;
  x0_ = a.x_min_m;
  y0_ = a.y_min_m;
  hx_ = w / cells_x;
  hy_ = h / cells_y;
  const double gx = goal_x, gy = goal_y;

  std::vector<Disc> discs;
  for (int i = 0; i < a.n_obstacles; ++i) {
    Disc c{a.obs_x_m[i], a.obs_y_m[i],
           static_cast<double>(a.obs_radius_m[i]) + a.vehicle_radius_m + clearance_m};
    // A disc that holds the goal shrinks to leave the goal's grid cell free.
    c.r = std::min(c.r, std::max(0.0, std::hypot(gx - c.x, gy - c.y) - 1.5 * std::max(hx_, hy_)));
    discs.push_back(c);
  }

  const size_t n = static_cast<size_t>(nx_) * ny_;
  const double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> dist(n, kInf);
  std::vector<std::int64_t> parent(n, -1);  // -1: the goal itself
  std::vector<std::uint8_t> closed(n, 0);
  blocked_.assign(n, 0);
  auto px = [&](std::int64_t p) { return p < 0 ? gx : x0_ + static_cast<double>(p % nx_) * hx_; };
  auto py = [&](std::int64_t p) { return p < 0 ? gy : y0_ + static_cast<double>(p / nx_) * hy_; };
  using Item = std::pair<double, std::int64_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  for (size_t k = 0; k < n; ++k) {
    const double x = px(static_cast<std::int64_t>(k)), y = py(static_cast<std::int64_t>(k));
    for (const Disc& c : discs) blocked_[k] |= (x - c.x) * (x - c.x) + (y - c.y) * (y - c.y) < c.r * c.r;
    if (!blocked_[k] && sees(discs, gx, gy, x, y)) {
      dist[k] = std::hypot(x - gx, y - gy);  // exact where the goal is in sight
      open.emplace(dist[k], static_cast<std::int64_t>(k));
    }
  }
  static const int kDi[8] = {1, -1, 0, 0, 1, 1, -1, -1};
  static const int kDj[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  while (!open.empty()) {
    const auto [ds, s] = open.top();
    open.pop();
    if (closed[static_cast<size_t>(s)] || ds > dist[static_cast<size_t>(s)]) continue;
    closed[static_cast<size_t>(s)] = 1;
    const int si = static_cast<int>(s % nx_), sj = static_cast<int>(s / nx_);
    const std::int64_t sp = parent[static_cast<size_t>(s)];
    for (int m = 0; m < 8; ++m) {
      const int ni = si + kDi[m], nj = sj + kDj[m];
      if (ni < 0 || nj < 0 || ni >= nx_ || nj >= ny_) continue;
      const std::int64_t nk = static_cast<std::int64_t>(nj) * nx_ + ni;
      if (blocked_[static_cast<size_t>(nk)] || closed[static_cast<size_t>(nk)]) continue;
      const double nxp = px(nk), nyp = py(nk);
      if (!sees(discs, px(s), py(s), nxp, nyp)) continue;  // the edge clips a disc
      double cand;
      std::int64_t par;
      if (sees(discs, px(sp), py(sp), nxp, nyp)) {  // Theta*: straight from s's parent
        const double base = sp < 0 ? 0.0 : dist[static_cast<size_t>(sp)];
        cand = base + std::hypot(nxp - px(sp), nyp - py(sp));
        par = sp;
      } else {
        cand = ds + std::hypot(nxp - px(s), nyp - py(s));
        par = s;
      }
      if (cand < dist[static_cast<size_t>(nk)]) {
        dist[static_cast<size_t>(nk)] = cand;
        parent[static_cast<size_t>(nk)] = par;
        open.emplace(cand, nk);
      }
    }
  }
  // Blocked and unreachable nodes: continue inward from the reached ones along grid edges.
  unreachable_ = 0;
  for (size_t k = 0; k < n; ++k) {
    if (!blocked_[k] && !closed[k]) ++unreachable_;
    if (closed[k]) open.emplace(dist[k], static_cast<std::int64_t>(k));
  }
  while (!open.empty()) {
    const auto [ds, s] = open.top();
    open.pop();
    if (ds > dist[static_cast<size_t>(s)]) continue;
    const int si = static_cast<int>(s % nx_), sj = static_cast<int>(s / nx_);
    for (int m = 0; m < 8; ++m) {
      const int ni = si + kDi[m], nj = sj + kDj[m];
      if (ni < 0 || nj < 0 || ni >= nx_ || nj >= ny_) continue;
      const size_t nk = static_cast<size_t>(nj) * nx_ + ni;
      if (closed[nk]) continue;
      const double cand = ds + std::hypot(kDi[m] * hx_, kDj[m] * hy_);
      if (cand < dist[nk]) {
        dist[nk] = cand;
        open.emplace(cand, static_cast<std::int64_t>(nk));
      }
    }
  }
  d_.resize(n);
  // Rounded up to float, so the stored value is still never below the straight-line distance.
  for (size_t k = 0; k < n; ++k) {
    float f = static_cast<float>(dist[k]);
    if (static_cast<double>(f) < dist[k]) f = std::nextafter(f, std::numeric_limits<float>::max());
    d_[k] = f;
  }
  return {};
}

DistanceFieldView DistanceField::view() const noexcept {
  DistanceFieldView v;
  if (d_.empty()) return v;
  v.d = d_.data();
  v.nx = nx_;
  v.ny = ny_;
  v.x0_m = static_cast<float>(x0_);
  v.y0_m = static_cast<float>(y0_);
  v.inv_hx = static_cast<float>(1.0 / hx_);
  v.inv_hy = static_cast<float>(1.0 / hy_);
  return v;
}

}  // namespace pi2rh
