#include "apps/pipeline.h"

#include <time.h>

#include <cmath>
#include <cstring>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "rt/deadline.h"
#include "rt/doorbell.h"
#include "rt/latest.h"
#include "rt/periodic_timer.h"
#include "rt/rt_thread.h"
#include "rt/spsc_ring.h"

namespace pi2rh::flight {
namespace {

TimeNs ms_to_ns(double ms) { return s_to_ns(ms * 1e-3); }

template <class T>
void bump(std::atomic<T>& a, T by = 1) {
  a.store(a.load(std::memory_order_relaxed) + by, std::memory_order_relaxed);
}

// Touches every slot of a ring once (push until full, pop all), so its storage is resident before
// a real-time thread first uses it, with or without mlockall. No drops are counted: exactly the
// capacity is pushed.
template <class T, std::size_t N>
void warm(rt::SpscRing<T, N>& ring) {
  T item{};
  for (std::size_t i = 0; i < N; ++i) (void)ring.push(item);
  while (ring.pop(item)) {
  }
}

void sleep_ns(TimeNs ns) {
  timespec ts{static_cast<time_t>(ns / kNsPerS), static_cast<long>(ns % kNsPerS)};
  while (nanosleep(&ts, &ts) != 0) {
  }
}

}  // namespace

rt::RtConfig ThreadRtConfig::rt() const {
  rt::RtConfig c;
  c.lock_memory = false;
  c.prefault_heap_bytes = 0;
  c.fifo_priority = fifo_priority;
  c.cpus = cpus;
  c.prefault_stack_bytes = prefault_stack_bytes;
  return c;
}

std::string PipelineConfig::validate() const {
  std::ostringstream e;
  auto in = [&](const char* name, double v, double lo, double hi) {
    if (!(v >= lo && v <= hi)) e << name << " must be in [" << lo << ", " << hi << "]; ";
  };
  in("control_period_ms", control_period_ms, 1.0, 1000.0);
  in("commander_period_ms", commander_period_ms, 1.0, 100.0);
  in("expected_compute_ms", expected_compute_ms, 0.0, 500.0);
  in("link_latency_ms", link_latency_ms, 0.0, 100.0);
  in("mocap_latency_ms", mocap_latency_ms, 0.0, 200.0);
  in("receive_timeout_ms", receive_timeout_ms, 1.0, 1000.0);
  in("plan_compute_budget_ms", plan_compute_budget_ms, 0.1, 1000.0);
  in("plan_max_age_ms", plan_max_age_ms, plan_compute_budget_ms, 2000.0);
  in("rx_budget_ms", rx_budget_ms, 0.001, 1000.0);
  in("estimator_budget_ms", estimator_budget_ms, 0.001, 1000.0);
  in("commander_budget_ms", commander_budget_ms, 0.001, 1000.0);
  in("radio_budget_ms", radio_budget_ms, 0.001, 1000.0);
  in("logger_period_ms", logger_period_ms, 0.1, 1000.0);
  if (control_period_ms >= 1.0 && commander_period_ms >= 1.0) {
    const double r = control_period_ms / commander_period_ms;
    if (std::abs(r - std::round(r)) > 1e-6)
      e << "commander_period_ms must divide control_period_ms; ";
  }
  // The estimate for a tick must still be fresh when the plan made from it starts to act.
  if (expected_compute_ms + link_latency_ms >= estimator.stale_timeout_ms)
    e << "expected_compute_ms + link_latency_ms must stay below the estimator's stale timeout; ";
  const ThreadRtConfig* threads[] = {&rx_thread,      &estimator_thread, &optimizer_thread,
                                     &worker_threads, &commander_thread, &radio_thread};
  const char* names[] = {"rx", "estimator", "optimizer", "workers", "commander", "radio"};
  for (int i = 0; i < 6; ++i) {
    if (std::string s = rt::validate(threads[i]->rt()); !s.empty())
      e << names[i] << " thread: " << s << "; ";
    if (threads[i]->prefault_stack_bytes + (128 << 10) > threads[i]->stack_bytes)
      e << names[i] << " thread: prefault_stack_bytes must leave 128 KiB of its stack_bytes; ";
  }
  if (std::string s = estimator.validate(); !s.empty()) e << "estimator: " << s << "; ";
  if (task.n_waypoints < 2) e << "the task needs at least 2 waypoints; ";
  std::string out = e.str();
  if (!out.empty()) out.resize(out.size() - 2);
  return out;
}

const char* to_string(Hist h) {
  switch (h) {
    case Hist::kRx: return "mocap_rx";
    case Hist::kMocapToEstimate: return "mocap_to_estimate";
    case Hist::kEstimateToPlan: return "estimate_to_plan";
    case Hist::kPlanCompute: return "plan_compute";
    case Hist::kPlanToCommand: return "plan_to_command";
    case Hist::kEndToEnd: return "end_to_end";
    case Hist::kOverhead: return "pipeline_overhead";
    case Hist::kOptimizerWake: return "optimizer_wake";
    case Hist::kCommanderWake: return "commander_wake";
    case Hist::kCommanderCycle: return "commander_cycle";
    case Hist::kRadioSend: return "radio_send";
    case Hist::kCount: break;
  }
  return "unknown";
}

// ---- worker set-up ----

WorkerRtSetup::WorkerRtSetup(const ThreadRtConfig& cfg, ThreadProbe* probe)
    : cfg_(cfg.rt()), probe_(probe) {}

void WorkerRtSetup::apply(void* self, int /*worker*/) {
  auto* s = static_cast<WorkerRtSetup*>(self);
  rt::RtReport r;
  rt::apply_thread(s->cfg_, r);
  {
    std::lock_guard<std::mutex> lock(s->mu_);
    for (rt::RtCheck& c : r.checks) {
      c.message = "optimizer worker: " + c.message;
      s->report_.checks.push_back(std::move(c));
    }
    ++s->started_;
  }
  if (s->probe_ != nullptr) s->probe_->on_ready("worker");
}

rt::RtReport WorkerRtSetup::report() const {
  std::lock_guard<std::mutex> lock(mu_);
  return report_;
}

int WorkerRtSetup::workers_started() const {
  std::lock_guard<std::mutex> lock(mu_);
  return started_;
}

// ---- the pipeline ----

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
  rt::Latest<EstimateMsg> estimate;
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

Pipeline::Pipeline(const PipelineConfig& cfg, const Parts& parts)
    : impl_(std::make_unique<Impl>()), cfg_(cfg) {
  if (std::string e = cfg.validate(); !e.empty()) throw std::invalid_argument(e);
  if (parts.mocap == nullptr || parts.link == nullptr || parts.optimizer == nullptr ||
      parts.policy == nullptr || parts.encoder == nullptr)
    throw std::invalid_argument(
        "pipeline: mocap source, link, optimizer, policy and encoder needed");
  Impl& m = *impl_;
  m.cfg = cfg;
  m.parts = parts;
  m.control_period = ms_to_ns(cfg.control_period_ms);
  m.commander_period = ms_to_ns(cfg.commander_period_ms);
  m.compute = ms_to_ns(cfg.expected_compute_ms);
  m.link_latency = ms_to_ns(cfg.link_latency_ms);
  m.mocap_latency = ms_to_ns(cfg.mocap_latency_ms);
  m.receive_timeout = ms_to_ns(cfg.receive_timeout_ms);
  m.logger_period = ms_to_ns(cfg.logger_period_ms);
  m.plan_budget =
      rt::PlanBudget{ms_to_ns(cfg.plan_compute_budget_ms), ms_to_ns(cfg.plan_max_age_ms)};
  m.plan_deadline.emplace(m.plan_budget);
  const rt::StageBudget budgets[] = {{"mocap_rx", ms_to_ns(cfg.rx_budget_ms)},
                                     {"estimator", ms_to_ns(cfg.estimator_budget_ms)},
                                     {"optimizer", std::max<TimeNs>(1, m.compute)},
                                     {"commander", ms_to_ns(cfg.commander_budget_ms)},
                                     {"radio", ms_to_ns(cfg.radio_budget_ms)}};
  if (m.stages.configure(budgets) != Status::kOk)
    throw std::invalid_argument("pipeline: stage budgets rejected");
  if (m.estimator.configure(cfg.estimator, cfg.model_params) != Status::kOk)
    throw std::invalid_argument("pipeline: estimator config rejected");
  m.estimator.reset();
  m.tracker.reset(m.cfg.task);
  warm(m.frames);
  warm(m.sent);
  warm(m.commands);
  warm(m.log_rx);
  warm(m.log_estimate);
  warm(m.log_plan);
  warm(m.log_command);
  warm(m.log_radio);
}

Pipeline::~Pipeline() { stop(); }

rt::RtReport Pipeline::start(TimeNs grid_origin_ns) {
  Impl& m = *impl_;
  if (m.started) throw std::runtime_error("pipeline already started");
  m.started = true;
  m.grid_origin = grid_origin_ns != 0 ? grid_origin_ns : rt::monotonic_now_ns() + 20 * kNsPerMs;
  struct T {
    rt::RtThread* thread;
    const char* name;
    const ThreadRtConfig* cfg;
    void (Impl::*loop)();
  };
  const T threads[] = {{&m.t_rx, "pi2rh-mocap", &cfg_.rx_thread, &Impl::rx_loop},
                       {&m.t_est, "pi2rh-estimator", &cfg_.estimator_thread, &Impl::estimator_loop},
                       {&m.t_opt, "pi2rh-optimizer", &cfg_.optimizer_thread, &Impl::optimizer_loop},
                       {&m.t_cmd, "pi2rh-commander", &cfg_.commander_thread, &Impl::commander_loop},
                       {&m.t_radio, "pi2rh-radio", &cfg_.radio_thread, &Impl::radio_loop}};
  for (const T& t : threads) {
    Impl* self = &m;
    auto loop = t.loop;
    const std::string err =
        t.thread->start(t.name, t.cfg->stack_bytes, [self, loop] { (self->*loop)(); });
    if (!err.empty()) {
      stop();
      throw std::runtime_error(err);
    }
  }
  const std::string err = m.t_log.start("pi2rh-logger", 0, [&m] { m.logger_loop(); });
  if (!err.empty()) {
    stop();
    throw std::runtime_error(err);
  }
  int r = m.ready.load(std::memory_order_acquire);
  while (r < 5) {
    m.ready.wait(r, std::memory_order_acquire);
    r = m.ready.load(std::memory_order_acquire);
  }
  rt::RtReport all;
  for (const rt::RtReport& rep : m.reports)
    all.checks.insert(all.checks.end(), rep.checks.begin(), rep.checks.end());
  if (m.parts.workers != nullptr) {
    const rt::RtReport w = m.parts.workers->report();
    all.checks.insert(all.checks.end(), w.checks.begin(), w.checks.end());
  }
  return all;
}

void Pipeline::set_phase(Phase p) noexcept { impl_->phase.store(p, std::memory_order_release); }

void Pipeline::stop() {
  Impl& m = *impl_;
  if (m.stopped) return;
  m.stopped = true;
  rt::RtThread* threads[] = {&m.t_rx, &m.t_est, &m.t_opt, &m.t_cmd, &m.t_radio};
  for (int i = 0; i < 5; ++i) {
    m.stop_flag[static_cast<size_t>(i)].store(true, std::memory_order_release);
    if (i == 1) m.estimator_bell.ring();
    if (i == 4) m.radio_bell.ring();
    threads[i]->join();
  }
  m.stop_logger.store(true, std::memory_order_release);
  m.t_log.join();
  m.drain_logs();  // empty after a normal run; records of a start() that failed half-way
}

Progress Pipeline::progress() {
  Impl& m = *impl_;
  Progress p;
  p.phase = m.phase.load(std::memory_order_acquire);
  p.grid_origin_ns = m.grid_origin;
  p.flight_start_ns = m.flight_start.load(std::memory_order_acquire);
  p.done_ns = m.done_at.load(std::memory_order_acquire);
  p.waypoint = m.waypoint.load(std::memory_order_relaxed);
  p.legs_done = m.legs_done.load(std::memory_order_relaxed);
  p.estimate_valid = m.estimate_valid.load(std::memory_order_relaxed);
  p.last_estimate_ns = m.last_estimate_ns.load(std::memory_order_relaxed);
  p.frames = m.rx_ok.load(std::memory_order_relaxed);
  p.estimates = m.estimates.load(std::memory_order_relaxed);
  p.plans = m.plans_published.load(std::memory_order_relaxed);
  p.commands = m.commands_total.load(std::memory_order_relaxed);
  p.sends = m.sends.load(std::memory_order_relaxed);
  m.last_rx = m.rx_stats.read();
  m.last_link = m.link_stats.read();
  p.rx = m.last_rx;
  p.link = m.last_link;
  return p;
}

PipelineReport Pipeline::report() const {
  const Impl& m = *impl_;
  PipelineReport r;
  r.hist.resize(kHistCount);
  for (int i = 0; i < kHistCount; ++i)
    m.hist[static_cast<size_t>(i)].snapshot(r.hist[static_cast<size_t>(i)]);
  for (int s = 0; s < kStageCount; ++s)
    r.stages[static_cast<size_t>(s)] = m.stages.counts(static_cast<size_t>(s));
  r.plan_deadline_plans = m.plan_deadline->plans();
  r.plan_deadline_late = m.plan_deadline->late_plans();
  r.plan_deadline_lapses = m.plan_deadline->lapses();
  r.overflows.frames = m.frames.dropped();
  r.overflows.sent_commands = m.sent.dropped();
  r.overflows.commands = m.commands.dropped();
  r.overflows.log_rx = m.log_rx.dropped();
  r.overflows.log_estimate = m.log_estimate.dropped();
  r.overflows.log_plan = m.log_plan.dropped();
  r.overflows.log_command = m.log_command.dropped();
  r.overflows.log_radio = m.log_radio.dropped();
  r.rx_ok = m.rx_ok.load();
  r.rx_timeouts = m.rx_timeouts.load();
  r.rx_errors = m.rx_errors.load();
  r.estimates = m.estimates.load();
  r.estimates_invalid = m.estimates_invalid.load();
  for (size_t i = 0; i < r.plan_outcomes.size(); ++i)
    r.plan_outcomes[i] = m.plan_outcomes[i].load();
  for (size_t i = 0; i < r.command_sources.size(); ++i)
    r.command_sources[i] = m.command_sources[i].load();
  r.encode_errors = m.encode_errors.load();
  r.send_errors = m.send_errors.load();
  r.sends = m.sends.load();
  r.acks = m.acks.load();
  r.radio_skipped = m.radio_skipped.load();
  r.optimizer_overruns = m.opt_overruns.load();
  r.optimizer_skipped = m.opt_skipped.load();
  r.commander_overruns = m.cmd_overruns.load();
  r.commander_skipped = m.cmd_skipped.load();
  for (const rt::RtReport& rep : m.reports)
    r.rt.checks.insert(r.rt.checks.end(), rep.checks.begin(), rep.checks.end());
  if (m.parts.workers != nullptr) {
    const rt::RtReport w = m.parts.workers->report();
    r.rt.checks.insert(r.rt.checks.end(), w.checks.begin(), w.checks.end());
  }
  r.rt_message = rt::summarize_problems(r.rt);
  return r;
}

TimeNs Pipeline::overhead_ns(const CommandMsg& cmd, TimeNs send_begin_ns) noexcept {
  const Chain& c = cmd.chain;
  return (c.frame_pushed_ns - c.frame_arrival_ns) + (c.estimate_published_ns - c.frame_pushed_ns) +
         (c.plan_begin_ns - c.plan_woke_ns) + (c.plan_published_ns - c.plan_end_ns) +
         (cmd.pushed_ns - cmd.woke_ns) + (send_begin_ns - cmd.pushed_ns);
}

// ---- mocap receiver ----

void Pipeline::Impl::rx_loop() {
  thread_ready(0, cfg.rx_thread, "mocap");
  signal_ready("mocap");
  while (!stop_flag[0].load(std::memory_order_acquire)) {
    RxRecord rec;
    rec.status = parts.mocap->receive(rec.msg.frame, receive_timeout);
    const TimeNs now = rt::monotonic_now_ns();
    MocapFrame& f = rec.msg.frame;
    if (rec.status == Status::kOk) {
      if (f.arrival_ns == 0) f.arrival_ns = now;
      if (f.measured_ns == 0) f.measured_ns = f.arrival_ns - mocap_latency;
      rec.msg.pushed_ns = rt::monotonic_now_ns();
      rec.pushed = frames.push(rec.msg);
      estimator_bell.ring();
      bump(rx_ok, std::uint64_t{1});
      hist[static_cast<size_t>(Hist::kRx)].record(rec.msg.pushed_ns - f.arrival_ns);
      stages.record(kStageRx, f.arrival_ns, rec.msg.pushed_ns);
    } else if (rec.status == Status::kTimeout) {
      bump(rx_timeouts, std::uint64_t{1});
    } else {
      bump(rx_errors, std::uint64_t{1});
      sleep_ns(receive_timeout);  // a failing socket returns at once: do not spin on it
    }
    rec.stats = parts.mocap->stats();
    rx_stats.publish(rec.stats);
    (void)log_rx.push(rec);
  }
  probe_exit("mocap");
}

// ---- estimator ----

void Pipeline::Impl::estimator_loop() {
  thread_ready(1, cfg.estimator_thread, "estimator");
  signal_ready("estimator");
  std::uint64_t seq = 0;
  for (bool final_pass = false; !final_pass;) {
    // The frames are complete once the flag is up (the mocap thread has been joined): one more
    // pass takes the rest.
    final_pass = stop_flag[1].load(std::memory_order_acquire);
    if (!final_pass) estimator_bell.wait_until(rt::monotonic_now_ns() + receive_timeout);
    SentCommand c;
    while (sent.pop(c)) estimator.on_command(c.applied_ns, c.u);
    FrameMsg f;
    int n = 0;
    FrameMsg last;
    while (frames.pop(f)) {
      estimator.on_frame(f.frame);
      last = f;
      ++n;
    }
    if (n == 0) continue;
    EstimateRecord rec;
    EstimateMsg& e = rec.msg;
    const TimeNs now = rt::monotonic_now_ns();
    e.seq = ++seq;
    e.tick_ns = rt::next_deadline(grid_origin, control_period, now);
    e.target_ns = e.tick_ns + compute + link_latency;
    const bool predicted = estimator.estimate(e.target_ns, &e.predicted);
    const bool at_tick = estimator.estimate(e.tick_ns, &e.at_tick);
    e.valid = predicted && at_tick && estimator.valid(now);
    e.chain.frame_measured_ns = last.frame.measured_ns;
    e.chain.frame_arrival_ns = last.frame.arrival_ns;
    e.chain.frame_pushed_ns = last.pushed_ns;
    e.chain.frame_number = last.frame.frame_number;
    e.chain.estimate_published_ns = rt::monotonic_now_ns();
    estimate.publish(e);
    bump(estimates, std::uint64_t{1});
    if (!e.valid) bump(estimates_invalid, std::uint64_t{1});
    estimate_valid.store(e.valid, std::memory_order_relaxed);
    last_estimate_ns.store(e.chain.estimate_published_ns, std::memory_order_relaxed);
    hist[static_cast<size_t>(Hist::kMocapToEstimate)].record(e.chain.estimate_published_ns -
                                                             last.frame.arrival_ns);
    stages.record(kStageEstimator, last.pushed_ns, e.chain.estimate_published_ns);
    rec.frames = n;
    rec.frames_used = estimator.frames_used();
    rec.frames_occluded = estimator.frames_occluded();
    rec.frames_rejected = estimator.frames_rejected();
    rec.restarts = estimator.restarts();
    (void)log_estimate.push(rec);
  }
  probe_exit("estimator");
}

// ---- optimizer ----

void Pipeline::Impl::optimizer_loop() {
  thread_ready(2, cfg.optimizer_thread, "optimizer");
  rt::PeriodicTimer timer(grid_origin, control_period);
  std::uint64_t seq = 0;
  bool flying = false;
  signal_ready("optimizer");
  while (!stop_flag[2].load(std::memory_order_acquire)) {
    const rt::PeriodicTimer::Wake w = timer.wait();
    opt_overruns.store(timer.schedule().overruns(), std::memory_order_relaxed);
    opt_skipped.store(timer.schedule().skipped(), std::memory_order_relaxed);
    hist[static_cast<size_t>(Hist::kOptimizerWake)].record(w.woke_ns - w.deadline_ns);
    PlanRecord rec;
    rec.tick_ns = w.deadline_ns;
    rec.woke_ns = w.woke_ns;
    const EstimateMsg& e = estimate.read();
    rec.estimate_seq = e.seq;
    rec.estimate_tick_ns = e.tick_ns;
    rec.target_ns = e.target_ns;
    rec.at_tick = e.at_tick;
    rec.estimate_valid = e.valid;
    rec.chain = e.chain;
    const Phase ph = phase.load(std::memory_order_acquire);
    if (ph != Phase::kFlying) {
      rec.outcome = PlanOutcome::kNotFlying;
    } else {
      if (!flying) {
        flying = true;
        tracker.reset(cfg.task);
        flight_start.store(w.deadline_ns, std::memory_order_release);
      }
      if (tracker.done()) {
        rec.outcome = PlanOutcome::kDone;
      } else if (!e.valid || e.tick_ns < w.deadline_ns) {
        // Nothing measured since the previous tick (or the filter is not valid): no new plan;
        // the commander's plan deadline sees the newest one age.
        rec.outcome = PlanOutcome::kNoEstimate;
      } else {
        const double p[3] = {e.at_tick[kPx], e.at_tick[kPy], e.at_tick[kPz]};
        tracker.update(p);
        waypoint.store(tracker.active(), std::memory_order_relaxed);
        legs_done.store(tracker.legs_done(), std::memory_order_relaxed);
        if (tracker.done()) {
          done_at.store(w.deadline_ns, std::memory_order_release);
          rec.outcome = PlanOutcome::kDone;
        } else {
          const Stamped<State> s{e.predicted, e.target_ns, e.chain.estimate_published_ns};
          rec.chain.plan_woke_ns = w.woke_ns;
          rec.chain.plan_begin_ns = rt::monotonic_now_ns();
          rec.status = parts.optimizer->plan(s, tracker.goal(), &plan_out.plan);
          rec.chain.plan_end_ns = rt::monotonic_now_ns();
          hist[static_cast<size_t>(Hist::kPlanCompute)].record(rec.chain.plan_end_ns -
                                                               rec.chain.plan_begin_ns);
          stages.record(kStageOptimizer, rec.chain.plan_begin_ns, rec.chain.plan_end_ns);
          rec.stats = parts.optimizer->stats();
          if (rec.status == Status::kOk) {
            plan_out.seq = ++seq;
            plan_out.plan.produced_ns = rec.chain.plan_end_ns;
            plan_out.waypoint = tracker.active();
            plan_out.legs_done = tracker.legs_done();
            rec.chain.plan_seq = plan_out.seq;
            rec.chain.plan_published_ns = rt::monotonic_now_ns();
            plan_out.chain = rec.chain;
            plan.publish(plan_out);
            bump(plans_published, std::uint64_t{1});
            hist[static_cast<size_t>(Hist::kEstimateToPlan)].record(rec.chain.plan_published_ns -
                                                                    e.chain.estimate_published_ns);
            rec.u0 = plan_out.plan.value.u[0];
            rec.outcome = PlanOutcome::kPlanned;
          } else {
            rec.outcome = PlanOutcome::kFailed;
          }
        }
      }
      rec.waypoint = tracker.active();
      rec.legs_done = tracker.legs_done();
    }
    bump(plan_outcomes[static_cast<size_t>(rec.outcome)], std::uint64_t{1});
    (void)log_plan.push(rec);
  }
  probe_exit("optimizer");
}

// ---- commander ----

void Pipeline::Impl::commander_loop() {
  thread_ready(3, cfg.commander_thread, "commander");
  // Phase-shifted by the expected compute: a tick falls at optimizer tick + compute, when the
  // plan made at that optimizer tick (t0 = tick + compute + link) is one link latency away.
  rt::PeriodicTimer timer(grid_origin + compute, commander_period);
  std::uint64_t seq = 0;
  std::uint64_t used_plan_seq = 0;
  parts.policy->reset();
  signal_ready("commander");
  while (!stop_flag[3].load(std::memory_order_acquire)) {
    const rt::PeriodicTimer::Wake w = timer.wait();
    cmd_overruns.store(timer.schedule().overruns(), std::memory_order_relaxed);
    cmd_skipped.store(timer.schedule().skipped(), std::memory_order_relaxed);
    hist[static_cast<size_t>(Hist::kCommanderWake)].record(w.woke_ns - w.deadline_ns);
    bool fresh = false;
    const PlanMsg& p = plan.read(&fresh);
    if (fresh) {
      if (have_current) {
        previous_plan = current_plan;
        have_previous = true;
      }
      current_plan = p;
      have_current = true;
      plan_deadline->on_plan(rt::PlanStamp{p.chain.frame_measured_ns, p.chain.plan_published_ns});
    }
    // Read the plan before the clock (rt/deadline.h: a plan published after the clock was read
    // would look like one from the future).
    const TimeNs now = rt::monotonic_now_ns();
    CommandRecord rec;
    rec.phase = phase.load(std::memory_order_acquire);
    rec.timeliness = plan_deadline->check(now);
    PolicyInput in;
    in.now_ns = now;
    in.effect_ns = now + link_latency;
    in.phase = rec.phase;
    in.plan = have_current ? &current_plan.plan : nullptr;
    in.previous = have_previous ? &previous_plan.plan : nullptr;
    in.timeliness = rec.timeliness;
    const CommandDecision d = parts.policy->step(in);

    CommandMsg& m = rec.msg;
    m.seq = ++seq;
    m.kind = d.kind;
    m.source = d.source;
    m.u = d.u;
    m.deadline_ns = w.deadline_ns;
    m.woke_ns = w.woke_ns;
    m.effect_ns = in.effect_ns;
    if (d.used == PlanUsed::kNewest) {
      m.chain = current_plan.chain;
      m.first_of_plan = current_plan.seq != used_plan_seq;
      m.from_newest = true;
      used_plan_seq = current_plan.seq;
    } else if (d.used == PlanUsed::kPrevious) {
      m.chain = previous_plan.chain;
    } else if (d.source == CommandSource::kHold && have_current) {
      m.chain = current_plan.chain;
    }
    m.pushed_ns = rt::monotonic_now_ns();
    rec.pushed = commands.push(m);
    radio_bell.ring();
    bump(commands_total, std::uint64_t{1});
    bump(command_sources[static_cast<size_t>(d.source)], std::uint64_t{1});
    hist[static_cast<size_t>(Hist::kCommanderCycle)].record(m.pushed_ns - w.woke_ns);
    stages.record(kStageCommander, w.deadline_ns, m.pushed_ns);
    (void)log_command.push(rec);
  }
  probe_exit("commander");
}

// ---- radio ----

bool radio_skips(const CommandMsg& cmd, const CommandMsg& behind, bool thrust_lock_open) noexcept {
  if (cmd.kind != CommandKind::kSetpoint) return false;  // events are always sent
  if (behind.kind == CommandKind::kStop) return false;   // the setpoint a stop leaves in force
  if (!thrust_lock_open && cmd.u[kThrust] == 0.0f) return false;  // opens the thrust lock
  return true;
}

void Pipeline::Impl::radio_write(RadioRecord& rec, RadioState& st) {
  CrtpPacket pkt;
  rec.encoded = parts.encoder->encode(rec.cmd, &pkt);
  rec.result = LinkResult{};
  if (!rec.encoded) {
    bump(encode_errors, std::uint64_t{1});
    rec.send_begin_ns = rec.send_end_ns = rec.popped_ns;
  } else {
    rec.send_begin_ns = rt::monotonic_now_ns();
    rec.status = parts.link->send(pkt, rec.result, rec.send_begin_ns);
    rec.send_end_ns = rt::monotonic_now_ns();
    bump(sends, std::uint64_t{1});
    if (rec.status != Status::kOk) bump(send_errors, std::uint64_t{1});
    if (rec.result.acked) bump(acks, std::uint64_t{1});
    if (rec.status == Status::kOk && rec.cmd.kind == CommandKind::kSetpoint) {
      (void)sent.push(SentCommand{rec.send_begin_ns + link_latency, rec.cmd.u});
      if (rec.cmd.u[kThrust] == 0.0f) st.thrust_lock_open = true;
    }
    hist[static_cast<size_t>(Hist::kRadioSend)].record(rec.send_end_ns - rec.send_begin_ns);
    // Plan seqs grow, and a plan's commands as newest are consecutive: the first of them that
    // is written (its first_of_plan one unless that was skipped) takes the latency samples.
    const Chain& c = rec.cmd.chain;
    if (rec.cmd.from_newest && c.plan_seq > st.newest_written_plan) {
      st.newest_written_plan = c.plan_seq;
      rec.first_written = true;
      hist[static_cast<size_t>(Hist::kPlanToCommand)].record(rec.send_begin_ns -
                                                             c.plan_published_ns);
      hist[static_cast<size_t>(Hist::kEndToEnd)].record(rec.send_begin_ns - c.frame_arrival_ns);
      hist[static_cast<size_t>(Hist::kOverhead)].record(
          Pipeline::overhead_ns(rec.cmd, rec.send_begin_ns));
    }
  }
  rec.skipped_total = st.skipped;
  stages.record(kStageRadio, rec.cmd.pushed_ns, rec.send_end_ns);
  rec.stats = parts.link->stats();
  link_stats.publish(rec.stats);
  (void)log_radio.push(rec);
}

void Pipeline::Impl::radio_skip(RadioRecord& rec, RadioState& st) {
  rec.skipped = true;
  rec.encoded = false;
  rec.send_begin_ns = rec.send_end_ns = rec.popped_ns;
  rec.skipped_total = ++st.skipped;
  bump(radio_skipped, std::uint64_t{1});
  rec.stats = parts.link->stats();
  (void)log_radio.push(rec);
}

void Pipeline::Impl::radio_loop() {
  thread_ready(4, cfg.radio_thread, "radio");
  signal_ready("radio");
  RadioState st;
  RadioRecord rec, behind;
  for (bool last = false; !last;) {
    last = stop_flag[4].load(std::memory_order_acquire);  // then the commands are complete
    if (!last) radio_bell.wait_until(rt::monotonic_now_ns() + receive_timeout);
    if (!commands.pop(rec.cmd)) continue;
    rec.popped_ns = rt::monotonic_now_ns();
    // One command of look-ahead, popped once the previous send has returned: whatever queued
    // up during a slow send is judged against what is behind it.
    for (;;) {
      behind = RadioRecord{};
      const bool more = commands.pop(behind.cmd);
      if (more) behind.popped_ns = rt::monotonic_now_ns();
      if (more && radio_skips(rec.cmd, behind.cmd, st.thrust_lock_open)) {
        radio_skip(rec, st);
      } else {
        radio_write(rec, st);
      }
      if (!more) break;
      rec = behind;
    }
    rec = RadioRecord{};
  }
  probe_exit("radio");
}

// ---- logger ----

bool Pipeline::Impl::drain_logs() {
  bool any = false;
  LogSink* s = parts.sink;
  {
    RxRecord r;
    while (log_rx.pop(r)) {
      any = true;
      if (s) s->on_rx(r);
    }
  }
  {
    EstimateRecord r;
    while (log_estimate.pop(r)) {
      any = true;
      if (s) s->on_estimate(r);
    }
  }
  {
    PlanRecord r;
    while (log_plan.pop(r)) {
      any = true;
      if (s) s->on_plan(r);
    }
  }
  {
    CommandRecord r;
    while (log_command.pop(r)) {
      any = true;
      if (s) s->on_command(r);
    }
  }
  {
    RadioRecord r;
    while (log_radio.pop(r)) {
      any = true;
      if (s) s->on_radio(r);
    }
  }
  return any;
}

void Pipeline::Impl::logger_loop() {
  for (;;) {
    // Read the flag first: after it is set no real-time thread pushes any more, so one more
    // drain after seeing it empties every ring.
    const bool last = stop_logger.load(std::memory_order_acquire);
    drain_logs();
    if (parts.sink) parts.sink->on_idle(rt::monotonic_now_ns());
    if (last) break;
    sleep_ns(logger_period);
  }
}

}  // namespace pi2rh::flight
