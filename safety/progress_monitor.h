// The "trapped" report: a controller that makes no progress towards its waypoint, for instance
// hovering in front of obstacles whose cost ridge outweighs the distance term (README, "The
// paper's task"). Progress is a new best distance to the goal by at least min_progress_m; no
// progress for timeout_s reports the vehicle trapped, once, until it makes progress again or
// the goal changes.
//
// Pure, inline, noexcept, allocation-free.
#pragma once

#include <cmath>

#include "core/time.h"

namespace pi2rh {

class ProgressMonitor {
 public:
  void configure(double timeout_s, double min_progress_m) noexcept {
    timeout_ns_ = s_to_ns(timeout_s);
    min_progress_m_ = min_progress_m;
  }
  void reset() noexcept { active_ = false; }
  // Returns true on the call that first finds the vehicle trapped.
  bool update(TimeNs now_ns, const double p[3], const float goal[3]) noexcept {
    const double d =
        std::sqrt((p[0] - goal[0]) * (p[0] - goal[0]) + (p[1] - goal[1]) * (p[1] - goal[1]) +
                  (p[2] - goal[2]) * (p[2] - goal[2]));
    const bool new_goal =
        !active_ || goal[0] != goal_[0] || goal[1] != goal_[1] || goal[2] != goal_[2];
    if (new_goal || d <= best_m_ - min_progress_m_) {
      active_ = true;
      for (int i = 0; i < 3; ++i) goal_[i] = goal[i];
      best_m_ = d;
      since_ns_ = now_ns;
      trapped_ = false;
      return false;
    }
    if (!trapped_ && now_ns - since_ns_ > timeout_ns_) {
      trapped_ = true;
      return true;
    }
    return false;
  }
  bool trapped() const noexcept { return active_ && trapped_; }

 private:
  TimeNs timeout_ns_ = 0;
  double min_progress_m_ = 0.0;
  bool active_ = false;
  bool trapped_ = false;
  float goal_[3] = {};
  double best_m_ = 0.0;
  TimeNs since_ns_ = 0;
};

}  // namespace pi2rh
