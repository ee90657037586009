#include "apps/lockstep.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "apps/lockstep_io.h"
#include "apps/trial_log.h"
#include "rt/deadline.h"

namespace pi2rh {

std::string LockstepConfig::validate() const {
  std::ostringstream e;
  if (task.n_waypoints < 2) e << "the task needs at least 2 waypoints; ";
  if (!(control_period_ms >= 1.0 && control_period_ms <= 1000.0))
    e << "control_period_ms must be in [1, 1000]; ";
  if (!(compute_latency_ms >= 0.0 && compute_latency_ms <= 2000.0))
    e << "compute_latency_ms must be in [0, 2000]; ";
  // The deadline lies inside the cycle: a plan that misses it is replaced in the same cycle.
  if (!(safety.plan_deadline_ms <= control_period_ms))
    e << "safety.plan_deadline_ms must be at most control_period_ms; ";
  if (!(sim_step_ms > 0.0 && sim_step_ms <= control_period_ms))
    e << "sim_step_ms must be in (0, control_period_ms]; ";
  // A Crazyflie survives ~1 m/s contacts; 3 m/s is a drop from 0.46 m.
  if (!(touchdown_max_speed_m_s >= 0.05 && touchdown_max_speed_m_s <= 3.0))
    e << "touchdown_max_speed_m_s must be in [0.05, 3]; ";
  if (std::string s = truth.validate(); !s.empty()) e << "truth: " << s << "; ";
  if (std::string s = mocap.validate(); !s.empty()) e << "mocap: " << s << "; ";
  if (std::string s = estimator.validate(); !s.empty()) e << "estimator: " << s << "; ";
  if (std::string s = safety.validate(); !s.empty()) e << "safety: " << s << "; ";
  if (std::string s = firmware.validate(); !s.empty()) e << "firmware: " << s << "; ";
  if (std::string s = faults.validate(); !s.empty()) e << "faults: " << s << "; ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

double max_hold_deviation(const TrialResult& r) {
  double worst = 0.0;
  for (const HoldRecord& h : r.holds) worst = std::max(worst, h.max_deviation_m);
  return worst;
}

void add_commander_stats(const CommanderStats& cs, TrialResult* r) {
  r->hover_engagements = static_cast<long>(cs.hover_engagements);
  for (int i = 0; i < kNumCauses; ++i)
    r->switches[static_cast<size_t>(i)] = static_cast<long>(cs.switches_by_cause[i]);
  r->link_losses = static_cast<long>(cs.link_losses);
  r->plans_late = static_cast<long>(cs.plans_late);
  r->plans_rejected = static_cast<long>(cs.plans_rejected);
  r->blind_steps = static_cast<long>(cs.blind_steps);
}

Task planning_task(const LockstepConfig& cfg) { return planning_task(cfg.task, cfg.safety.fence); }

Task planning_task(const Task& task, const GeofenceConfig& f) {
  Task t = task;
  // The walls also by the plan check's margin, so that the plans the optimizer makes are ones the
  // check accepts (GeofenceConfig::plan_margin_m).
  const float wall = static_cast<float>(f.margin_m + f.plan_margin_m);
  t.arena.x_min_m += wall;
  t.arena.x_max_m -= wall;
  t.arena.y_min_m += wall;
  t.arena.y_max_m -= wall;
  t.arena.z_max_m -= static_cast<float>(f.margin_m);
  t.arena.floor_z_m += static_cast<float>(f.floor_margin_m);
  return t;
}

namespace {

// What the station believes the vehicle's rate loop gets, for the estimator's latency
// compensation: the rates of a kRate setpoint; level (zero rates) for kAttitude, whose rates
// the vehicle computes itself; nothing for kStop.
Control station_command(const Setpoint& sp) {
  Control u;
  if (sp.mode == SetpointMode::kRate) return sp.u;
  if (sp.mode == SetpointMode::kAttitude) {
    u[kCmdR] = sp.u[kCmdR];
    u[kThrust] = sp.u[kThrust];
  }
  return u;
}

double distance(const double a[3], const double b[3]) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                   (a[2] - b[2]) * (a[2] - b[2]));
}

}  // namespace

TrialResult run_trial(const LockstepConfig& cfg, Optimizer& optimizer, int trial,
                      std::uint64_t seed, std::ostream* csv, const ProgressFn& progress,
                      FlightLog* flight, Optimizer* fallback, std::ostream* events) {
  if (std::string e = cfg.validate(); !e.empty()) throw std::runtime_error(e);
  const Task& task = cfg.task;
  TruthSim truth;
  if (truth.configure(cfg.truth, cfg.model_params, task.arena) != Status::kOk)
    throw std::runtime_error("truth simulator rejected its config");
  MocapSim mocap;
  if (mocap.configure(cfg.mocap) != Status::kOk)
    throw std::runtime_error("mocap simulator rejected its config");
  MocapEstimator estimator;
  if (estimator.configure(cfg.estimator, cfg.model_params) != Status::kOk)
    throw std::runtime_error("estimator rejected its config");
  SimFirmware firmware;
  if (firmware.configure(cfg.firmware) != Status::kOk)
    throw std::runtime_error("simulated firmware rejected its config");
  Commander commander;
  if (commander.configure(cfg.safety, cfg.model_params, task.arena) != Status::kOk)
    throw std::runtime_error("commander rejected its config (a fence margin too large?)");

  State x0;
  for (int i = 0; i < 3; ++i) x0[kPx + i] = task.waypoints_m[0][i];
  x0[kYaw] = task.start_yaw_rad;
  truth.reset(seed, x0);
  mocap.reset(seed * 0x9e3779b97f4a7c15ULL + 1, 0);
  estimator.reset();
  optimizer.reset();
  commander.reset(0, Commander::Start::kAirborne, &x0);
  Setpoint hover_sp;  // what the vehicle was told before the trial: hover at its true weight
  hover_sp.mode = SetpointMode::kRate;
  hover_sp.u[kThrust] =
      static_cast<float>(truth.true_mass_kg() * static_cast<double>(cfg.model_params.gravity_m_s2));
  firmware.reset(seed * 0x9e3779b97f4a7c15ULL + 2, 0, hover_sp);
  WaypointTracker tracker;
  tracker.reset(task);
  PassTracker passes(task.arena, cfg.pass_radius_m);
  StallSchedule stalls;
  stalls.reset(cfg.faults.stall);

  const TimeNs sim_dt = s_to_ns(cfg.sim_step_ms * 1e-3);
  const TimeNs period = s_to_ns(cfg.control_period_ms * 1e-3);
  const TimeNs latency = s_to_ns(cfg.compute_latency_ms * 1e-3);
  const TimeNs deadline = s_to_ns(cfg.safety.plan_deadline_ms * 1e-3);
  const rt::PlanBudget budget{deadline, period + deadline};
  const TimeNs t_end = s_to_ns(task.max_time_s);

  Optimizer* planner = &optimizer;
  Stamped<Plan> active, pending;
  bool have_active = false, have_pending = false;
  TimeNs pending_at = 0, busy_until = 0, last_ack = 0;
  Status last_status = Status::kOk;
  Control cmd = hover_sp.u, station_cmd;
  State est{};
  bool est_valid = false;
  TimeNs next_control = 0;
  int crashed_flag = 0;
  TrialResult r;
  r.trial = trial;
  std::vector<double> plan_ms;
  plan_ms.reserve(static_cast<size_t>(t_end / period) + 1);
  if (csv) write_trial_log_header(*csv, /*with_mode=*/true);
  if (events) write_event_header(*events);
  MocapFrame frame;
  double next_progress_s = 5.0;
  bool touched_down = false;
  TimeNs motors_off_at = -1;
  int hold = -1;  // index of the open hover-hold record in r.holds
  double hold_start_p[3] = {};
  // One log row per control step. Its command columns are the mean of the commands applied over
  // [t, next row) (FlightLog's definition of u[i]): the commander switches to the new plan inside
  // that interval, compute_latency_ms after the row, so no single command describes it. A row is
  // written once its interval has been flown.
  TrialLogRow row;
  bool row_open = false;
  double cmd_sum[kControlDim] = {};
  TimeNs cmd_time = 0;
  auto close_row = [&]() {
    if (!row_open) return;
    Control mean = cmd;  // an interval of zero length (the last row): the command due next
    if (cmd_time > 0) {
      for (int c = 0; c < kControlDim; ++c)
        mean[c] = static_cast<float>(cmd_sum[c] / static_cast<double>(cmd_time));
    }
    if (csv) write_trial_log_row(*csv, row, mean);
    if (flight) {
      flight->t_s.push_back(ns_to_s(row.t));
      flight->x.push_back(row.truth);
      flight->u.push_back(mean);
    }
    row_open = false;
  };

  TimeNs t = 0;
  for (;;) {
    mocap.observe(t, truth.state());
    while (mocap.pop_arrived(t, &frame)) estimator.on_frame(frame);
    State est_now{};
    const bool est_now_valid = estimator.estimate(t, &est_now);

    // A plan due now takes effect before the optimizer starts the next one (which may be due at
    // this very step when a stall or a long latency ends on a control step).
    if (have_pending && t >= pending_at) {
      active = pending;
      have_active = true;
      have_pending = false;
    }

    const bool control_step = t >= next_control;
    if (control_step) {
      next_control += period;
      est = est_now;
      est_valid = est_now_valid;
      if (est_valid) {
        const double p[3] = {est[kPx], est[kPy], est[kPz]};
        tracker.update(p);
        if (!tracker.done() && t >= busy_until) {
          const TimeNs stall = stalls.delay_for_call(t);
          if (stall > 0) {
            ++r.stalls;
            r.stall_call_s.push_back(ns_to_s(t));
          }
          Status st = Status::kDeviceError;  // an injected fault of the primary backend
          if (planner != &optimizer || !cfg.faults.optimizer_error.contains(t)) {
            Stamped<State> s{est, t, t};
            const auto w0 = std::chrono::steady_clock::now();
            st = planner->plan(s, tracker.goal(), &pending);
            plan_ms.push_back(
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0)
                    .count());
          }
          last_status = st;
          busy_until = t + latency + stall;
          if (st == Status::kOk) {
            pending.produced_ns = busy_until;
            pending_at = busy_until;
            have_pending = true;
            ++r.plans;
          }
        }
      }
    }

    // The commander: the same step() the real-time shell calls.
    CommanderInput in;
    in.now_ns = t;
    in.estimate = est_now;
    in.estimate_valid = est_now_valid;
    in.mocap_frozen = estimator.frozen();
    in.estimator_diverged = estimator.diverged();
    const rt::PlanStamp stamp{active.measured_ns, active.produced_ns};
    in.plan = have_active ? &active : nullptr;
    in.plan_on_time = rt::plan_timeliness(have_active ? &stamp : nullptr, budget, t) ==
                      rt::PlanTimeliness::kOnTime;
    in.optimizer_status = last_status;
    in.link_last_ack_ns = last_ack;
    in.has_goal = !tracker.done();
    in.goal = tracker.goal();
    in.land_requests = cfg.faults.land_requests(t);
    CommanderOutput out;
    commander.step(in, &out);
    const double p_true[3] = {truth.state()[kPx], truth.state()[kPy], truth.state()[kPz]};
    for (int i = 0; i < out.n_events; ++i) {
      const CommanderEvent& e = out.events[static_cast<size_t>(i)];
      r.events.push_back(e);
      if (events) write_event_row(*events, e);
      if (e.kind != EventKind::kTransition) continue;
      if (hold >= 0 && e.from == Mode::kHoverHold) {
        r.holds[static_cast<size_t>(hold)].t_end_s = ns_to_s(t);
        r.holds[static_cast<size_t>(hold)].next = e.to;
        hold = -1;
      }
      if (e.to == Mode::kHoverHold) {
        HoldRecord h;
        h.t_start_s = ns_to_s(t);
        h.cause = e.cause;
        h.speed_at_start_m_s = std::sqrt(truth.state()[kVx] * truth.state()[kVx] +
                                         truth.state()[kVy] * truth.state()[kVy] +
                                         truth.state()[kVz] * truth.state()[kVz]);
        r.holds.push_back(h);
        hold = static_cast<int>(r.holds.size()) - 1;
        for (int k = 0; k < 3; ++k) hold_start_p[k] = p_true[k];
      }
    }
    if (hold >= 0 && out.mode == Mode::kHoverHold) {
      HoldRecord& h = r.holds[static_cast<size_t>(hold)];
      h.max_deviation_m = std::max(h.max_deviation_m, distance(p_true, out.reference.p));
      h.max_from_start_m = std::max(h.max_from_start_m, distance(p_true, hold_start_p));
    }
    if (out.request_fallback && fallback != nullptr && planner != fallback) {
      planner = fallback;
      planner->reset();
      r.fallback_used = true;
      last_status = Status::kOk;  // that status was the old backend's
      busy_until = t;
    }
    if (out.mode != Mode::kFlying) ++r.hover_fallback_steps;
    // The commander's trapped report (CommanderConfig::trap_time_s) ends the trial, at that step.
    if (out.trapped) {
      r.trapped = true;
      break;
    }
    // Take-off and landing cross the fence's floor margin by design: the fence is measured while
    // flying and holding.
    if (out.mode == Mode::kFlying || out.mode == Mode::kHoverHold)
      r.max_outside_fence_m =
          std::max(r.max_outside_fence_m, commander.fence().distance_outside(p_true));

    // The link, then the vehicle's firmware in front of its rate loop.
    if (!cfg.faults.link_loss.contains(t)) {
      firmware.on_setpoint(t, out.setpoint);
      last_ack = t;
    }
    const Control next = firmware.rate_command(t, truth.state());
    if (r.level_out_at_s < 0.0 && firmware.state() == FirmwareState::kLevelOut)
      r.level_out_at_s = ns_to_s(t);
    if (r.locked_at_s < 0.0 && firmware.locked()) r.locked_at_s = ns_to_s(t);
    const Control believed = station_command(out.setpoint);
    if (std::memcmp(&believed, &station_cmd, sizeof believed) != 0 || t == 0)
      estimator.on_command(t, believed);
    station_cmd = believed;
    cmd = next;

    if (control_step) {
      close_row();
      // The task's cost of the true state toward the active goal, at the control rate.
      float xf[kStateDim];
      for (int i = 0; i < kStateDim; ++i) xf[i] = static_cast<float>(truth.state()[i]);
      const Goal g = tracker.goal();
      const double q = state_cost(task.cost, task.arena, xf, g.position_m, &crashed_flag);
      r.total_cost += q;
      row = TrialLogRow{t,
                        truth.state(),
                        est,
                        est_valid,
                        q,
                        tracker.active(),
                        tracker.laps_done(),
                        touched_down ? Contact::kNone : truth.contact(),
                        to_string(out.mode)};
      row_open = true;
      for (double& v : cmd_sum) v = 0.0;
      cmd_time = 0;
      if (tracker.done()) {
        r.completed = truth.contact() == Contact::kNone;
        break;
      }
      if (progress && ns_to_s(t) >= next_progress_s) {
        progress(trial, ns_to_s(t), tracker.laps_done());
        next_progress_s += 5.0;
      }
    }

    truth.step(cmd, ns_to_s(sim_dt));
    for (int c = 0; c < kControlDim; ++c) cmd_sum[c] += static_cast<double>(cmd[c]) * sim_dt;
    cmd_time += sim_dt;
    t += sim_dt;
    passes.update(truth.state());

    const Mode m = commander.mode();
    if (truth.contact() != Contact::kNone && !touched_down) {
      const ContactEvent& ce = truth.contact_event();
      const double* v = ce.impact_velocity_m_s;
      const double speed = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      r.touchdown_speed_m_s = std::abs(v[2]);
      const bool soft = ce.kind == Contact::kFloor && speed <= cfg.touchdown_max_speed_m_s &&
                        (m == Mode::kLanding || m == Mode::kLanded || m == Mode::kStopped);
      if (!soft) break;  // a crash
      touched_down = true;
    }
    if (m == Mode::kLanded || m == Mode::kStopped) {
      if (motors_off_at < 0) motors_off_at = t;
      // Motors off: done once the vehicle rests on the floor (it may still be falling after a
      // blind touchdown or a stop in the air; that contact is judged above).
      if (touched_down || t - motors_off_at > s_to_ns(3.0)) break;
    }
    if (t >= t_end) {
      r.timed_out = true;
      break;
    }
  }
  close_row();
  r.contact = touched_down ? Contact::kNone : truth.contact();
  r.final_mode = commander.mode();
  r.landed = r.final_mode == Mode::kLanded && r.contact == Contact::kNone;
  r.time_s = ns_to_s(t);
  r.cost_per_s = r.time_s > 0 ? r.total_cost / r.time_s : 0.0;
  r.laps_done = tracker.laps_done();
  const std::vector<double> pv = passes.finish();
  r.passes = static_cast<int>(pv.size());
  r.closest_passes_mean_m = mean_of_smallest(pv, 8);
  if (!plan_ms.empty()) {
    std::sort(plan_ms.begin(), plan_ms.end());
    r.plan_ms_median = plan_ms[plan_ms.size() / 2];
    r.plan_ms_p99 = plan_ms[std::min(plan_ms.size() - 1, plan_ms.size() * 99 / 100)];
  }
  add_commander_stats(commander.stats(), &r);
  r.level_outs = static_cast<long>(firmware.level_outs());
  r.vehicle_locked = firmware.locked();
  return r;
}

}  // namespace pi2rh
