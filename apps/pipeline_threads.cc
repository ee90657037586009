// The flight pipeline's threads: mocap receiver, estimator, optimizer, commander, radio (real-time)
// and the logger. Set-up, start, stop and the reports are in apps/pipeline.cc; the shared state
// in apps/pipeline_impl.h.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "apps/pipeline.h"
#include "apps/pipeline_impl.h"

namespace pi2rh::flight {

using namespace pipeline_detail;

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
    e.cmd_target_ns =
        rt::next_deadline(grid_origin + compute, commander_period, now) + link_latency;
    // One forward prediction through the three instants (tick, the plan's target, the
    // commander's next effect).
    const TimeNs at[3] = {e.tick_ns, e.target_ns, e.cmd_target_ns};
    State st[3];
    const bool running = estimator.estimate_at(at, 3, st);
    if (running) {
      e.at_tick = st[0];
      e.predicted = st[1];
      e.cmd_predicted = st[2];
    }
    // Valid as estimate() judges each instant: frames enough, the last one not too old then.
    e.valid = running && estimator.valid(now) &&
              estimator.valid(std::max({e.tick_ns, e.target_ns, e.cmd_target_ns}));
    e.frozen = estimator.frozen();
    e.diverged = estimator.diverged();
    e.chain.frame_measured_ns = last.frame.measured_ns;
    e.chain.frame_arrival_ns = last.frame.arrival_ns;
    e.chain.frame_pushed_ns = last.pushed_ns;
    e.chain.frame_number = last.frame.frame_number;
    e.chain.estimate_published_ns = rt::monotonic_now_ns();
    estimate.publish(e);
    estimate_cmd.publish(e);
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
  StallSchedule stalls;
  stalls.reset(cfg.stall);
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
          const bool fallback =
              parts.fallback != nullptr && use_fallback.load(std::memory_order_acquire);
          Optimizer* opt = fallback ? parts.fallback : parts.optimizer;
          const TimeNs flight_t = w.deadline_ns - flight_start.load(std::memory_order_relaxed);
          // Fault injection: the stall is part of this plan() call's time, as a slow one's.
          if (const TimeNs stall = stalls.delay_for_call(flight_t); stall > 0) {
            bump(stalls_injected, std::uint64_t{1});
            sleep_ns(stall);
          }
          rec.chain.plan_begin_ns = rt::monotonic_now_ns();
          if (!fallback && cfg.optimizer_error.contains(flight_t)) {
            rec.status = Status::kDeviceError;
            bump(errors_injected, std::uint64_t{1});
          } else {
            rec.status = opt->plan(s, tracker.goal(), &plan_out.plan);
          }
          optimizer_status.store(rec.status, std::memory_order_release);
          rec.chain.plan_end_ns = rt::monotonic_now_ns();
          hist[static_cast<size_t>(Hist::kPlanCompute)].record(rec.chain.plan_end_ns -
                                                               rec.chain.plan_begin_ns);
          stages.record(kStageOptimizer, rec.chain.plan_begin_ns, rec.chain.plan_end_ns);
          rec.stats = opt->stats();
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
    bool est_fresh = false;
    const EstimateMsg& est = estimate_cmd.read(&est_fresh);
    PolicyInput in;
    in.now_ns = now;
    in.effect_ns = now + link_latency;
    in.phase = rec.phase;
    in.plan = have_current ? &current_plan.plan : nullptr;
    in.previous = have_previous ? &previous_plan.plan : nullptr;
    in.timeliness = rec.timeliness;
    in.estimate = est.seq != 0 ? &est : nullptr;
    in.optimizer_status = optimizer_status.load(std::memory_order_acquire);
    in.link_last_ack_ns = last_ack_ns.load(std::memory_order_acquire);
    in.waypoint = done_at.load(std::memory_order_acquire) != 0
                      ? -1
                      : waypoint.load(std::memory_order_relaxed);
    in.land_requests = land_requests.load(std::memory_order_acquire);
    in.stop_request = stop_request.load(std::memory_order_acquire);
    const CommandDecision d = parts.policy->step(in);
    if (d.request_fallback) use_fallback.store(true, std::memory_order_release);

    CommandMsg& m = rec.msg;
    m.seq = ++seq;
    m.kind = d.kind;
    m.source = d.source;
    m.u = d.u;
    m.supervisor_mode = d.supervisor_mode;
    for (int i = 0; i < 3; ++i) m.reference_m[i] = d.reference_m[i];
    m.blind = d.blind;
    for (int i = 0; i < 6; ++i) m.acted_on[i] = d.acted_on[i];
    m.thrust_gain = d.thrust_gain;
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
  if (!is_setpoint(cmd.kind)) return false;             // events are always sent
  if (behind.kind == CommandKind::kStop) return false;  // the setpoint a stop leaves in force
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
    if (rec.status == Status::kOk && is_setpoint(rec.cmd.kind)) {
      // What the vehicle's rate loop gets, for the estimator's prediction: an attitude setpoint's
      // rates are the vehicle's own, taken as level (its yaw rate and thrust as sent).
      Control u = rec.cmd.u;
      if (rec.cmd.kind == CommandKind::kAttitude) u[kCmdP] = u[kCmdQ] = 0.0f;
      (void)sent.push(SentCommand{rec.send_begin_ns + link_latency, u});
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
  last_ack_ns.store(rec.stats.last_ack_ns, std::memory_order_release);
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

// Pops every record of one log ring into the sink's handler for it (sink may be null).
template <class Record, std::size_t N>
static bool drain_ring(rt::SpscRing<Record, N>& ring, LogSink* sink,
                       void (LogSink::*handler)(const Record&)) {
  bool any = false;
  Record r;
  while (ring.pop(r)) {
    any = true;
    if (sink) (sink->*handler)(r);
  }
  return any;
}

bool Pipeline::Impl::drain_logs() {
  LogSink* s = parts.sink;
  bool any = drain_ring(log_rx, s, &LogSink::on_rx);
  any = drain_ring(log_estimate, s, &LogSink::on_estimate) || any;
  any = drain_ring(log_plan, s, &LogSink::on_plan) || any;
  any = drain_ring(log_command, s, &LogSink::on_command) || any;
  any = drain_ring(log_radio, s, &LogSink::on_radio) || any;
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
