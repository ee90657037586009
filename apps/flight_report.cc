#include "apps/flight_report.h"

#include <iomanip>
#include <ostream>
#include <sstream>

namespace pi2rh::flight {
namespace {

const char* hist_label(Hist h) {
  switch (h) {
    case Hist::kRx: return "mocap rx: arrival -> ring";
    case Hist::kMocapToEstimate: return "arrival -> estimate";
    case Hist::kEstimateToPlan: return "estimate -> plan (tick wait + plan)";
    case Hist::kPlanCompute: return "plan() compute";
    case Hist::kPlanToCommand: return "plan -> command written";
    case Hist::kEndToEnd: return "arrival -> command written";
    case Hist::kOverhead: return "pipeline overhead (no plan, no tick waits)";
    case Hist::kOptimizerWake: return "optimizer wake-up latency";
    case Hist::kCommanderWake: return "commander wake-up latency";
    case Hist::kCommanderCycle: return "commander cycle";
    case Hist::kRadioSend: return "radio send (ack wait)";
    case Hist::kCount: break;
  }
  return "?";
}

std::string json_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      o += ' ';
    } else {
      o += c;
    }
  }
  return o;
}

}  // namespace

void print_latency_table(const PipelineReport& r, std::ostream& out) {
  out << std::left << std::setw(44) << "latency (us)" << std::right << std::setw(10) << "p50"
      << std::setw(10) << "p99" << std::setw(10) << "p99.9" << std::setw(10) << "max"
      << std::setw(9) << "count"
      << "\n";
  for (int i = 0; i < kHistCount; ++i) {
    const rt::HistogramSnapshot& s = r.hist[static_cast<size_t>(i)];
    out << std::left << std::setw(44) << hist_label(static_cast<Hist>(i)) << std::right
        << std::fixed << std::setprecision(1) << std::setw(10) << s.p50() * 1e-3 << std::setw(10)
        << s.p99() * 1e-3 << std::setw(10) << s.p999() * 1e-3 << std::setw(10) << s.max_ns * 1e-3
        << std::setw(9) << s.count << "\n";
  }
  out << std::defaultfloat;
}

void print_deadlines(const PipelineReport& r, std::ostream& out) {
  out << std::left << std::setw(12) << "stage" << std::right << std::setw(11) << "budget ms"
      << std::setw(12) << "completions" << std::setw(9) << "misses" << std::setw(11) << "worst ms"
      << "\n";
  for (const rt::StageCounts& s : r.stages) {
    out << std::left << std::setw(12) << std::string(s.name) << std::right << std::fixed
        << std::setprecision(3) << std::setw(11) << s.budget_ns * 1e-6 << std::setw(12)
        << s.completions << std::setw(9) << s.misses << std::setw(11) << s.worst_ns * 1e-6 << "\n";
  }
  out << std::defaultfloat;
  out << "plan deadline (commander): " << r.plan_deadline_plans << " plans, "
      << r.plan_deadline_late << " born late, " << r.plan_deadline_lapses
      << " lapses from on time to not on time\n";
  const RingOverflows& o = r.overflows;
  out << "ring overflows: " << o.total() << " (frames " << o.frames << ", sent commands "
      << o.sent_commands << ", commands " << o.commands << ", log rx " << o.log_rx
      << ", log estimate " << o.log_estimate << ", log plan " << o.log_plan << ", log command "
      << o.log_command << ", log radio " << o.log_radio << ")\n";
  out << "timer overruns: optimizer " << r.optimizer_overruns << " (" << r.optimizer_skipped
      << " periods skipped), commander " << r.commander_overruns << " (" << r.commander_skipped
      << " skipped)\n";
  out << "radio: " << r.sends << " sent, " << r.radio_skipped
      << " skipped (setpoints with a newer command queued behind them)\n";
  const MocapRxStats& m = r.rx;
  out << "mocap: " << m.frames << " frames (" << m.gap_frames << " gap frames, " << m.occluded
      << " occluded, " << m.duplicate + m.out_of_order << " duplicate or out of order, "
      << m.truncated + m.oversized + m.garbage << " malformed, " << m.foreign_source
      << " foreign); frame clock: largest delay removed " << std::fixed << std::setprecision(1)
      << static_cast<double>(m.clock_max_delay_ns) * 1e-6 << std::defaultfloat << " ms, "
      << m.clock_reanchors << " re-anchors"
      << (m.clock_reanchors > 0 ? " (does mocap.rate_hz match the stream?)" : "") << "\n";
}

std::string report_json(const PipelineReport& r) {
  std::ostringstream js;
  js << std::setprecision(9) << "{\"histograms\": [";
  for (int i = 0; i < kHistCount; ++i)
    js << (i ? ", " : "")
       << rt::to_json(r.hist[static_cast<size_t>(i)], to_string(static_cast<Hist>(i)));
  js << "], \"stages\": [";
  for (size_t i = 0; i < r.stages.size(); ++i) {
    const rt::StageCounts& s = r.stages[i];
    js << (i ? ", " : "") << "{\"name\": \"" << std::string(s.name)
       << "\", \"budget_ns\": " << s.budget_ns << ", \"completions\": " << s.completions
       << ", \"misses\": " << s.misses << ", \"worst_ns\": " << s.worst_ns << "}";
  }
  js << "], \"plan_deadline\": {\"plans\": " << r.plan_deadline_plans
     << ", \"late\": " << r.plan_deadline_late << ", \"lapses\": " << r.plan_deadline_lapses << "}";
  const RingOverflows& o = r.overflows;
  js << ", \"overflows\": {\"total\": " << o.total() << ", \"frames\": " << o.frames
     << ", \"sent_commands\": " << o.sent_commands << ", \"commands\": " << o.commands
     << ", \"log_rx\": " << o.log_rx << ", \"log_estimate\": " << o.log_estimate
     << ", \"log_plan\": " << o.log_plan << ", \"log_command\": " << o.log_command
     << ", \"log_radio\": " << o.log_radio << "}";
  js << ", \"timers\": {\"optimizer_overruns\": " << r.optimizer_overruns
     << ", \"optimizer_skipped\": " << r.optimizer_skipped
     << ", \"commander_overruns\": " << r.commander_overruns
     << ", \"commander_skipped\": " << r.commander_skipped << "}";
  const MocapRxStats& m = r.rx;
  js << ", \"mocap\": {\"frames\": " << m.frames << ", \"gap_frames\": " << m.gap_frames
     << ", \"occluded\": " << m.occluded << ", \"duplicate\": " << m.duplicate
     << ", \"out_of_order\": " << m.out_of_order
     << ", \"malformed\": " << m.truncated + m.oversized + m.garbage
     << ", \"foreign_source\": " << m.foreign_source
     << ", \"clock_max_delay_ns\": " << m.clock_max_delay_ns
     << ", \"clock_reanchors\": " << m.clock_reanchors << "}";
  js << ", \"counters\": {\"rx_ok\": " << r.rx_ok << ", \"rx_timeouts\": " << r.rx_timeouts
     << ", \"rx_errors\": " << r.rx_errors << ", \"estimates\": " << r.estimates
     << ", \"estimates_invalid\": " << r.estimates_invalid << ", \"plan_outcomes\": {";
  for (size_t i = 0; i < r.plan_outcomes.size(); ++i)
    js << (i ? ", " : "") << "\"" << to_string(static_cast<PlanOutcome>(i))
       << "\": " << r.plan_outcomes[i];
  js << "}, \"command_sources\": {";
  for (size_t i = 0; i < r.command_sources.size(); ++i)
    js << (i ? ", " : "") << "\"" << to_string(static_cast<CommandSource>(i))
       << "\": " << r.command_sources[i];
  js << "}, \"sends\": " << r.sends << ", \"acks\": " << r.acks
     << ", \"send_errors\": " << r.send_errors << ", \"encode_errors\": " << r.encode_errors
     << ", \"radio_skipped\": " << r.radio_skipped << "}";
  js << ", \"realtime\": {\"ok\": " << (rt::realtime_ok(r.rt) ? "true" : "false")
     << ", \"checks\": [";
  for (size_t i = 0; i < r.rt.checks.size(); ++i) {
    const rt::RtCheck& c = r.rt.checks[i];
    js << (i ? ", " : "") << "{\"item\": \"" << rt::to_string(c.item) << "\", \"outcome\": \""
       << rt::to_string(c.outcome) << "\", \"message\": \"" << json_escape(c.message) << "\"}";
  }
  js << "]}}\n";
  return js.str();
}

}  // namespace pi2rh::flight
