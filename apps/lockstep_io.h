// The lockstep shell's logs: the per-control-step CSV (tools/plot_trial.py and `pi2rh train`
// read it by column name; later columns may be added), the supervisor's event log, and the
// obstacle-pass bookkeeping of the summary. Set-up/reporting code (allocates, writes streams).
#pragma once

#include <iosfwd>
#include <vector>

#include "core/arena.h"
#include "core/types.h"
#include "safety/commander.h"

namespace pi2rh {

// What a CSV row holds besides its command (which is known only once its interval is flown).
struct LogRow {
  TimeNs t = 0;
  State truth;
  State est;
  bool est_valid = false;
  double cost = 0.0;
  int waypoint = 0;
  int lap = 0;
  Contact contact = Contact::kNone;
  Mode mode = Mode::kIdle;
};

void write_log_header(std::ostream& o);
void write_log_row(std::ostream& o, const LogRow& row, const Control& cmd);

// The event log: "t_s,event,from,to,cause", one line per commander event.
void write_event_header(std::ostream& o);
void write_event_row(std::ostream& o, const CommanderEvent& e);

// Passes by each obstacle: a pass is a stretch closer than the pass radius; its minimum distance
// counts.
class PassTracker {
 public:
  PassTracker(const Arena& a, double radius);
  void update(const State& x);
  std::vector<double> finish();

 private:
  Arena arena_;
  double radius_;
  std::vector<bool> inside_;
  std::vector<double> best_;
  std::vector<double> passes_;
};

}  // namespace pi2rh
