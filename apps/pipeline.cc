#include "apps/pipeline.h"

#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "apps/pipeline_impl.h"

namespace pi2rh::flight {

using namespace pipeline_detail;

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
  {
    LockstepFaults f;  // the same ranges as the lockstep shell's faults
    f.stall = stall;
    f.optimizer_error = optimizer_error;
    if (std::string s = f.validate(); !s.empty()) e << "faults: " << s << "; ";
  }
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
void Pipeline::request_land() noexcept {
  impl_->land_requests.fetch_add(1, std::memory_order_acq_rel);
}
void Pipeline::request_stop() noexcept {
  impl_->stop_request.store(true, std::memory_order_release);
}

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
  r.rx = impl_->rx_stats.read();  // the reader side belongs to the calling (main) thread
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
  r.stalls_injected = m.stalls_injected.load();
  r.errors_injected = m.errors_injected.load();
  r.fallback_used = m.use_fallback.load() && m.parts.fallback != nullptr;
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

}  // namespace pi2rh::flight
