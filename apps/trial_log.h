// What a flown trial is scored and logged with, shared by the lockstep shell (apps/lockstep.h)
// and `pi2rh fly` (apps/fly.h): the per-control-step CSV that tools/plot_trial.py and
// `pi2rh train` read, and the obstacle-pass tracker behind the "mean of 8 closest passes" column
// of the paper's Table 3. Set-up and reporting code (allocates, writes streams).
#pragma once

#include <iosfwd>
#include <vector>

#include "core/arena.h"
#include "core/time.h"
#include "core/types.h"

namespace pi2rh {

// One CSV row: the state at control step t and, written with it, the command the state evolves
// under until the next row.
struct TrialLogRow {
  TimeNs t = 0;  // since the start of the trial
  State truth;
  State est;
  bool est_valid = false;  // false: the est_ columns are NaN
  double cost = 0.0;       // the task's running cost of the true state toward the active goal
  int waypoint = 0;
  int lap = 0;
  Contact contact = Contact::kNone;
  // The supervisor's mode (safety/supervisor.h to_string(Mode)), written as a last "mode" column
  // by the lockstep shell; null in `pi2rh fly`, which does not run the supervisor yet.
  const char* mode = nullptr;
};

// t_s, true_{px..r}, est_{px..r}, cmd_p, cmd_q, cmd_r, cmd_thrust_n, cost, waypoint, lap, contact
// [, mode]: with_mode adds the last column; its rows then carry a non-null mode.
void write_trial_log_header(std::ostream& o, bool with_mode = false);
void write_trial_log_row(std::ostream& o, const TrialLogRow& row, const Control& cmd);

// Passes by each obstacle: a pass is a stretch closer than the pass radius (centre to pole axis);
// its minimum distance counts.
class PassTracker {
 public:
  PassTracker(const Arena& a, double radius);
  void update(const State& x);
  // Closes open passes; every pass's minimum distance, in the order they ended.
  std::vector<double> finish();

 private:
  Arena arena_;
  double radius_;
  std::vector<bool> inside_;
  std::vector<double> best_;
  std::vector<double> passes_;
};

// Mean of the n smallest values (all of them if fewer); 0 for none.
double mean_of_smallest(std::vector<double> values, int n);

}  // namespace pi2rh
