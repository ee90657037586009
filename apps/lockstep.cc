#include "apps/lockstep.h"

#include "apps/trial_log.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "control/progress_watch.h"

namespace pi2rh {

std::string LockstepConfig::validate() const {
  std::ostringstream e;
  if (task.n_waypoints < 2) e << "the task needs at least 2 waypoints; ";
  if (!(control_period_ms >= 1.0 && control_period_ms <= 1000.0))
    e << "control_period_ms must be in [1, 1000]; ";
  if (!(compute_latency_ms >= 0.0 && compute_latency_ms <= 2000.0))
    e << "compute_latency_ms must be in [0, 2000]; ";
  if (!(sim_step_ms > 0.0 && sim_step_ms <= control_period_ms))
    e << "sim_step_ms must be in (0, control_period_ms]; ";
  if (!(trap_time_s >= 0.0 && trap_time_s <= 3600.0)) e << "trap_time_s must be in [0, 3600]; ";
  if (!(trap_progress_m >= 0.01 && trap_progress_m <= 5.0))
    e << "trap_progress_m must be in [0.01, 5]; ";
  if (std::string s = truth.validate(); !s.empty()) e << "truth: " << s << "; ";
  if (std::string s = mocap.validate(); !s.empty()) e << "mocap: " << s << "; ";
  if (std::string s = estimator.validate(); !s.empty()) e << "estimator: " << s << "; ";
  std::string s = e.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}


TrialResult run_trial(const LockstepConfig& cfg, Optimizer& optimizer, int trial,
                      std::uint64_t seed, std::ostream* csv, const ProgressFn& progress,
                      FlightLog* flight) {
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

  State x0;
  for (int i = 0; i < 3; ++i) x0[kPx + i] = task.waypoints_m[0][i];
  x0[kYaw] = task.start_yaw_rad;
  truth.reset(seed, x0);
  mocap.reset(seed * 0x9e3779b97f4a7c15ULL + 1, 0);
  estimator.reset();
  optimizer.reset();
  WaypointTracker tracker;
  tracker.reset(task);
  PassTracker passes(task.arena, cfg.pass_radius_m);
  ProgressWatch trap;
  trap.configure(s_to_ns(cfg.trap_time_s), cfg.trap_progress_m);

  const TimeNs sim_dt = s_to_ns(cfg.sim_step_ms * 1e-3);
  const TimeNs period = s_to_ns(cfg.control_period_ms * 1e-3);
  const TimeNs latency = s_to_ns(cfg.compute_latency_ms * 1e-3);
  const TimeNs t_end = s_to_ns(task.max_time_s);
  Control hover;
  hover[kThrust] = cfg.model_params.hover_thrust_n();

  Stamped<Plan> active, pending;
  bool have_active = false, have_pending = false;
  TimeNs pending_at = 0;
  Control cmd = hover;
  State est{};
  bool est_valid = false;
  TimeNs next_control = 0;
  int crashed_flag = 0;
  TrialResult r;
  r.trial = trial;
  std::vector<double> plan_ms;
  plan_ms.reserve(static_cast<size_t>(t_end / period) + 1);
  if (csv) write_trial_log_header(*csv);
  MocapFrame frame;
  double next_progress_s = 5.0;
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

    const bool control_step = t >= next_control;
    if (control_step) {
      next_control += period;
      est_valid = estimator.estimate(t, &est) && estimator.valid(t);
      if (est_valid) {
        const double p[3] = {est[kPx], est[kPy], est[kPz]};
        tracker.update(p);
        if (!tracker.done()) {
          Stamped<State> s{est, t, t};
          const auto w0 = std::chrono::steady_clock::now();
          const Status st = optimizer.plan(s, tracker.goal(), &pending);
          plan_ms.push_back(
              std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0)
                  .count());
          if (st == Status::kOk) {
            pending.produced_ns = t + latency;
            pending_at = t + latency;
            have_pending = true;
            ++r.plans;
          }
        }
      }
    }

    if (have_pending && t >= pending_at) {
      active = pending;
      have_active = true;
      have_pending = false;
    }
    // Commander: the active plan's control for now; hover when there is no valid estimate or the
    // plan has run out (the real-time supervisor adds its deadline checks on top of this).
    Control next = hover;
    const bool plan_live =
        have_active && t - active.value.t0_ns < active.value.steps * active.value.dt_ns;
    if (plan_live && est_valid) {
      next = active.value.at(t);
    } else {
      ++r.hover_fallback_steps;
    }
    if (std::memcmp(&next, &cmd, sizeof cmd) != 0 || t == 0) estimator.on_command(t, next);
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
                   truth.contact()};
      row_open = true;
      for (double& v : cmd_sum) v = 0.0;
      cmd_time = 0;
      if (tracker.done()) {
        r.completed = truth.contact() == Contact::kNone;
        break;
      }
      const double pos[3] = {truth.state()[kPx], truth.state()[kPy], truth.state()[kPz]};
      if (trap.update(t, pos, g.position_m)) {
        r.trapped = true;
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

    if (truth.contact() != Contact::kNone) break;
    if (t >= t_end) {
      r.timed_out = true;
      break;
    }
  }
  close_row();
  r.contact = truth.contact();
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
  return r;
}

}  // namespace pi2rh
