// The flight pipeline's shared state (Pipeline::Impl) and the small helpers its threads use; private
// to apps/pipeline.cc (set-up, start, stop, reports) and apps/pipeline_threads.cc (the thread
// loops). Not part of the pipeline's interface: include apps/pipeline.h.
#pragma once

#include <time.h>

#include <array>
#include <atomic>
#include <optional>
#include <string>

#include "apps/pipeline.h"
#include "rt/deadline.h"
#include "rt/doorbell.h"
#include "rt/latest.h"
#include "rt/periodic_timer.h"
#include "rt/rt_thread.h"
#include "rt/spsc_ring.h"

namespace pi2rh::flight {
namespace pipeline_detail {

inline TimeNs ms_to_ns(double ms) { return s_to_ns(ms * 1e-3); }

template <class T>
inline void bump(std::atomic<T>& a, T by = 1) {
  a.store(a.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
}

// Touches every slot of a ring once (push until full, pop all), so its storage is resident before
// a real-time thread first uses it, with or without mlockall. No drops are counted: exactly the
// capacity is pushed.
template <class T, std::size_t N>
inline void warm(rt::SpscRing<T, N>& ring) {
  T item{};
  for (std::size_t i = 0; i < N; ++i) (void)ring.push(item);
  while (ring.pop(item)) {
  }
}

inline void sleep_ns(TimeNs ns) {
  timespec ts{static_cast<time_t>(ns / kNsPerS), static_cast<long>(ns % kNsPerS)};
  while (nanosleep(&ts, &ts) != 0) {
  }
}

}  // namespace pipeline_detail

struct Pipeline::Impl {
  PipelineConfig cfg;
  Parts parts;
  // Derived timing.
  TimeNs control_period = 0, commander_period = 0, compute = 0, link_latency = 0;
  TimeNs mocap_latency = 0, receive_timeout = 0, logger_period = 0;
  rt::PlanBudget plan_budget;

  // Channels.
  rt::SpscRing<FrameMsg, 256> frames;
  rt::SpscRing<SentCommand, 256> sent;
  rt::SpscRing<CommandMsg, 64> commands;
  rt::Latest<EstimateMsg> estimate;      // the optimizer's
  rt::Latest<EstimateMsg> estimate_cmd;  // the commander's (one reader per slot)
  rt::Latest<PlanMsg> plan;
  rt::Latest<MocapRxStats> rx_stats;
  rt::Latest<LinkStats> link_stats;
  rt::Doorbell estimator_bell, radio_bell;
  // Log rings, one per real-time thread.
  rt::SpscRing<RxRecord, 4096> log_rx;
  rt::SpscRing<EstimateRecord, 4096> log_estimate;
  rt::SpscRing<PlanRecord, 2048> log_plan;
  rt::SpscRing<CommandRecord, 4096> log_command;
  rt::SpscRing<RadioRecord, 4096> log_radio;

  std::array<rt::LatencyHistogram, kHistCount> hist;
  rt::DeadlineMonitor stages;
  std::optional<rt::PlanDeadline> plan_deadline;  // commander's (counters read anywhere)

  // Thread-owned state.
  MocapEstimator estimator;
  WaypointTracker tracker;
  PlanMsg current_plan, previous_plan;  // commander's
  bool have_current = false, have_previous = false;
  PlanMsg plan_out;  // optimizer's

  // Control and progress.
  // Stop flags, one per real-time thread; stop() raises them upstream first so that each thread
  // finds its input complete and drains it once more before it exits.
  std::array<std::atomic<bool>, 5> stop_flag{};
  std::atomic<bool> stop_logger{false};
  std::atomic<Phase> phase{Phase::kArming};
  TimeNs grid_origin = 0;
  std::atomic<TimeNs> flight_start{0};
  std::atomic<TimeNs> done_at{0};
  std::atomic<int> waypoint{0}, legs_done{0};
  std::atomic<bool> estimate_valid{false};
  std::atomic<TimeNs> last_estimate_ns{0};
  std::atomic<std::uint64_t> rx_ok{0}, rx_timeouts{0}, rx_errors{0};
  std::atomic<std::uint64_t> estimates{0}, estimates_invalid{0};
  std::array<std::atomic<std::uint64_t>, 5> plan_outcomes{};
  std::array<std::atomic<std::uint64_t>, kCommandSources> command_sources{};
  std::atomic<std::uint64_t> commands_total{0};
  std::atomic<std::uint64_t> encode_errors{0}, send_errors{0}, sends{0}, acks{0};
  std::atomic<std::uint64_t> radio_skipped{0};
  std::atomic<std::uint64_t> opt_overruns{0}, opt_skipped{0}, cmd_overruns{0}, cmd_skipped{0};
  std::atomic<std::uint64_t> plans_published{0};
  // The policy's inputs from other threads.
  std::atomic<TimeNs> last_ack_ns{0};
  std::atomic<Status> optimizer_status{Status::kOk};
  std::atomic<std::uint32_t> land_requests{0};
  std::atomic<bool> stop_request{false};
  std::atomic<bool> use_fallback{false};
  std::atomic<std::uint64_t> stalls_injected{0}, errors_injected{0};
  MocapRxStats last_rx{};
  LinkStats last_link{};

  // Threads and their set-up reports.
  rt::RtThread t_rx, t_est, t_opt, t_cmd, t_radio, t_log;
  std::array<rt::RtReport, 5> reports;
  std::atomic<int> ready{0};
  bool started = false, stopped = false;

  void thread_ready(int i, const ThreadRtConfig& c, const char* name) {
    rt::apply_thread(c.rt(), reports[static_cast<size_t>(i)]);
    for (rt::RtCheck& k : reports[static_cast<size_t>(i)].checks)
      k.message = std::string(name) + " thread: " + k.message;
  }
  void signal_ready(const char* name) {
    if (parts.probe != nullptr) parts.probe->on_ready(name);
    ready.fetch_add(1, std::memory_order_acq_rel);
    ready.notify_all();
  }
  void probe_exit(const char* name) {
    if (parts.probe != nullptr) parts.probe->on_exit(name);
  }

  void rx_loop();
  void estimator_loop();
  void optimizer_loop();
  void commander_loop();
  void radio_loop();
  // The radio thread's: writes one command to the link, or logs it as skipped.
  struct RadioState {
    bool thrust_lock_open = false;          // a zero-thrust setpoint has been written (kOk)
    std::uint64_t newest_written_plan = 0;  // plan seq of the newest plan with a command written
    std::uint64_t skipped = 0;
  };
  void radio_write(RadioRecord& rec, RadioState& st);
  void radio_skip(RadioRecord& rec, RadioState& st);
  void logger_loop();
  bool drain_logs();
};


}  // namespace pi2rh::flight
