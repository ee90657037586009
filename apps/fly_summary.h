// The supervisor's part of a `pi2rh fly` flight's results: the summary lines on the console and
// the "supervisor" object of flight.json, from the commander's counters, the flight's row and the
// pipeline's fault counts. Result formatting, not real-time code.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>

#include "apps/lockstep.h"
#include "apps/pipeline.h"
#include "safety/commander.h"

namespace pi2rh {

// "supervisor: final mode ...", the hover holds and the mode switches by cause.
void print_supervisor_summary(const TrialResult& r, const CommanderStats& cs,
                              const flight::PipelineReport& report, std::uint64_t n_events,
                              std::ostream& out);
// {"final_mode": ..., "holds": [...]}: flight.json's "supervisor" value.
std::string supervisor_json(const TrialResult& r, const CommanderStats& cs,
                            const flight::PipelineReport& report, std::uint64_t n_events);

}  // namespace pi2rh
