#include "apps/fly_summary.h"

#include <iomanip>
#include <ostream>
#include <sstream>

namespace pi2rh {
namespace {

// "name count" pairs of the causes that switched modes, with sep and the name quoted as given.
std::string causes_list(const CommanderStats& cs, const char* quote, const char* sep) {
  std::ostringstream o;
  for (int c = 0; c < kNumCauses; ++c) {
    if (cs.switches_by_cause[c] == 0) continue;
    o << (o.tellp() > 0 ? ", " : "") << quote << to_string(static_cast<Cause>(c)) << quote << sep
      << cs.switches_by_cause[c];
  }
  return o.str();
}

}  // namespace

void print_supervisor_summary(const TrialResult& r, const CommanderStats& cs,
                              const flight::PipelineReport& report, std::uint64_t n_events,
                              std::ostream& out) {
  const std::string causes = causes_list(cs, "", " ");
  out << "supervisor: final mode " << to_string(r.final_mode) << "; " << cs.hover_engagements
      << " hover engagements; stalls injected " << report.stalls_injected
      << ", optimizer errors injected " << report.errors_injected << "; plans late "
      << cs.plans_late << ", rejected " << cs.plans_rejected << " of " << cs.plans_seen
      << "; link losses " << cs.link_losses << "; trapped reports " << cs.trapped_reports
      << "; blind steps " << cs.blind_steps << "\n  hover holds " << r.holds.size()
      << ", worst distance from the hold reference " << std::fixed << std::setprecision(3)
      << max_hold_deviation(r) << std::defaultfloat << " m (truth against the reference flown)"
      << (report.fallback_used ? "; planned with the fallback (CPU) backend" : "")
      << "\n  mode switches by cause: " << (causes.empty() ? "none" : causes) << " (" << n_events
      << " events in events.csv)\n";
}

std::string supervisor_json(const TrialResult& r, const CommanderStats& cs,
                            const flight::PipelineReport& report, std::uint64_t n_events) {
  std::ostringstream holds;
  for (const HoldRecord& h : r.holds) {
    holds << (holds.tellp() > 0 ? ", " : "") << "{\"t_start_s\": " << h.t_start_s
          << ", \"t_end_s\": " << h.t_end_s << ", \"next\": \"" << to_string(h.next)
          << "\", \"speed_at_start_m_s\": " << h.speed_at_start_m_s
          << ", \"max_deviation_m\": " << h.max_deviation_m << "}";
  }
  std::ostringstream js;
  js << "{\"final_mode\": \"" << to_string(r.final_mode)
     << "\", \"hover_engagements\": " << cs.hover_engagements
     << ", \"stalls_injected\": " << report.stalls_injected
     << ", \"errors_injected\": " << report.errors_injected << ", \"plans_seen\": " << cs.plans_seen
     << ", \"plans_late\": " << cs.plans_late << ", \"plans_rejected\": " << cs.plans_rejected
     << ", \"link_losses\": " << cs.link_losses << ", \"trapped_reports\": " << cs.trapped_reports
     << ", \"blind_steps\": " << cs.blind_steps
     << ", \"fallback_used\": " << (report.fallback_used ? "true" : "false")
     << ", \"events\": " << n_events << ", \"switches_by_cause\": {" << causes_list(cs, "\"", ": ")
     << "}, \"max_hold_deviation_m\": " << max_hold_deviation(r) << ", \"holds\": [" << holds.str()
     << "]}";
  return js.str();
}

}  // namespace pi2rh
