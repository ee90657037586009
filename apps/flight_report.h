// The pipeline's measurements as tables and JSON, for `pi2rh fly` and `pi2rh bench pipeline`:
// the per-stage latency table (p50 / p99 / p99.9 / max), deadline misses per stage, the plan
// deadline, ring overflows, timer overruns and the real-time set-up. Reporting code (allocates).
#pragma once

#include <iosfwd>
#include <string>

#include "apps/pipeline.h"

namespace pi2rh::flight {

void print_latency_table(const PipelineReport& r, std::ostream& out);
void print_deadlines(const PipelineReport& r, std::ostream& out);
// {"histograms": [...rt::to_json...], "stages": [...], "plan_deadline": {...},
//  "overflows": {...}, "timers": {...}, "counters": {...}, "realtime": {...}}
std::string report_json(const PipelineReport& r);

}  // namespace pi2rh::flight
