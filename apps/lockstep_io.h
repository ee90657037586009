// The lockstep shell's supervisor event log. The per-control-step CSV (with the lockstep's extra
// "mode" column) and the obstacle-pass bookkeeping are apps/trial_log.h, shared with `pi2rh fly`.
// Set-up/reporting code (allocates, writes streams).
#pragma once

#include <iosfwd>

#include "safety/commander.h"

namespace pi2rh {

// The event log: "t_s,event,from,to,cause", one line per commander event.
void write_event_header(std::ostream& o);
void write_event_row(std::ostream& o, const CommanderEvent& e);

}  // namespace pi2rh
