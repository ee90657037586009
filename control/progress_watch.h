// "No progress towards the goal for a while": the test behind the optimizer's stall exploration
// (OptimizerConfig::stall_time_s) and the safety commander's trapped report
// (CommanderConfig::trap_time_s, which ends a lockstep trial as trapped). Progress is a new best
// straight-line distance to the goal, at least progress_m below the previous best; the watch
// fires once stall_ns have passed without any. A new goal (another position) starts afresh. Host
// only, noexcept, no allocation.
#pragma once

#include <cmath>

#include "core/types.h"

namespace pi2rh {

class ProgressWatch {
 public:
  void configure(TimeNs stall_ns, double progress_m) noexcept {
    stall_ns_ = stall_ns;
    progress_m_ = progress_m;
    reset();
  }
  void reset() noexcept { have_goal_ = false; }

  // Feeds the position at time t_ns with the goal then active; true while stalled (never when
  // stall_ns <= 0 or for a non-finite position).
  bool update(TimeNs t_ns, const double pos[3], const float goal[3]) noexcept {
    const double d = std::sqrt((pos[0] - goal[0]) * (pos[0] - goal[0]) +
                               (pos[1] - goal[1]) * (pos[1] - goal[1]) +
                               (pos[2] - goal[2]) * (pos[2] - goal[2]));
    if (!std::isfinite(d)) return false;
    const bool same_goal =
        have_goal_ && goal[0] == goal_[0] && goal[1] == goal_[1] && goal[2] == goal_[2];
    if (!same_goal || d <= best_m_ - progress_m_) {
      for (int i = 0; i < 3; ++i) goal_[i] = goal[i];
      have_goal_ = true;
      best_m_ = d;
      since_ns_ = t_ns;
    }
    return stall_ns_ > 0 && t_ns - since_ns_ >= stall_ns_;
  }
  // When progress was last made (or the goal last changed).
  TimeNs since_ns() const noexcept { return since_ns_; }

 private:
  TimeNs stall_ns_ = 0;
  double progress_m_ = 0.1;
  bool have_goal_ = false;
  float goal_[3] = {};
  double best_m_ = 0.0;
  TimeNs since_ns_ = 0;
};

}  // namespace pi2rh
