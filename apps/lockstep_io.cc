#include "apps/lockstep_io.h"

#include <algorithm>
#include <cmath>
#include <ostream>

namespace pi2rh {

void write_log_header(std::ostream& o) {
  static const char* kNames[kStateDim] = {"px",   "py",    "pz",  "vx", "vy", "vz",
                                          "roll", "pitch", "yaw", "p",  "q",  "r"};
  o << "t_s";
  for (const char* n : kNames) o << ",true_" << n;
  for (const char* n : kNames) o << ",est_" << n;
  o << ",cmd_p,cmd_q,cmd_r,cmd_thrust_n,cost,waypoint,lap,contact,mode\n";
}

void write_log_row(std::ostream& o, const LogRow& row, const Control& cmd) {
  o << ns_to_s(row.t);
  for (int i = 0; i < kStateDim; ++i) o << ',' << row.truth[i];
  for (int i = 0; i < kStateDim; ++i) o << ',' << (row.est_valid ? row.est[i] : std::nan(""));
  for (int c = 0; c < kControlDim; ++c) o << ',' << cmd[c];
  o << ',' << row.cost << ',' << row.waypoint << ',' << row.lap << ',' << contact_id(row.contact)
    << ',' << to_string(row.mode) << '\n';
}

void write_event_header(std::ostream& o) { o << "t_s,event,from,to,cause\n"; }

void write_event_row(std::ostream& o, const CommanderEvent& e) {
  o << ns_to_s(e.t_ns) << ',' << to_string(e.kind) << ',' << to_string(e.from) << ','
    << to_string(e.to) << ',' << to_string(e.cause) << '\n';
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

}  // namespace pi2rh
