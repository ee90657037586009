#include "apps/trial_log.h"

#include <algorithm>
#include <cmath>
#include <ostream>

namespace pi2rh {

void write_trial_log_header(std::ostream& o, bool with_mode) {
  static const char* kNames[kStateDim] = {"px",   "py",    "pz",  "vx", "vy", "vz",
                                          "roll", "pitch", "yaw", "p",  "q",  "r"};
  o << "t_s";
  for (const char* n : kNames) o << ",true_" << n;
  for (const char* n : kNames) o << ",est_" << n;
  o << ",cmd_p,cmd_q,cmd_r,cmd_thrust_n,cost,waypoint,lap,contact"
    << (with_mode ? ",mode\n" : "\n");
}

void write_trial_log_row(std::ostream& o, const TrialLogRow& row, const Control& cmd) {
  o << ns_to_s(row.t);
  for (int i = 0; i < kStateDim; ++i) o << ',' << row.truth[i];
  for (int i = 0; i < kStateDim; ++i) o << ',' << (row.est_valid ? row.est[i] : std::nan(""));
  for (int c = 0; c < kControlDim; ++c) o << ',' << cmd[c];
  o << ',' << row.cost << ',' << row.waypoint << ',' << row.lap << ',' << contact_id(row.contact);
  if (row.mode) o << ',' << row.mode;
  o << '\n';
}

PassTracker::PassTracker(const Arena& a, double radius)
    : arena_(a), radius_(radius), inside_(a.n_obstacles, false), best_(a.n_obstacles, 0.0) {}

void PassTracker::update(const State& x) {
  for (int i = 0; i < arena_.n_obstacles; ++i) {
    const double d = std::hypot(x[kPx] - arena_.obs_x_m[i], x[kPy] - arena_.obs_y_m[i]);
    if (d < radius_) {
      best_[i] = inside_[i] ? std::min(best_[i], d) : d;
      inside_[i] = true;
    } else if (inside_[i]) {
      passes_.push_back(best_[i]);
      inside_[i] = false;
    }
  }
}

std::vector<double> PassTracker::finish() {
  for (int i = 0; i < arena_.n_obstacles; ++i) {
    if (inside_[i]) passes_.push_back(best_[i]);
    inside_[i] = false;
  }
  return passes_;
}

double mean_of_smallest(std::vector<double> values, int n) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const size_t m = std::min(values.size(), static_cast<size_t>(n));
  double s = 0.0;
  for (size_t i = 0; i < m; ++i) s += values[i];
  return s / static_cast<double>(m);
}

}  // namespace pi2rh
