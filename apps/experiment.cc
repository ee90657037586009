#include "apps/experiment.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/layout_runner.h"
#include "apps/spawn.h"

namespace pi2rh {
namespace {

// The cause of the last switch into kLanding ("landed: mocap_lost").
std::string landing_cause(const TrialResult& r) {
  for (auto it = r.events.rbegin(); it != r.events.rend(); ++it) {
    if (it->kind == EventKind::kTransition && it->to == Mode::kLanding) return to_string(it->cause);
  }
  return "?";
}

}  // namespace

std::string outcome(const TrialResult& r) {
  if (r.completed) return "completed";
  if (r.trapped) return "trapped";
  if (r.landed) return "landed: " + landing_cause(r);
  switch (r.contact) {
    case Contact::kObstacle: return "crashed: obstacle";
    case Contact::kFloor: return "crashed: floor";
    case Contact::kLeftArena: return "crashed: left arena";
    case Contact::kNone: break;
  }
  if (r.final_mode == Mode::kStopped) return "motors stopped";
  return r.timed_out ? "timed out" : "stopped";
}

namespace {

// "deadline 5, recovered 5": the switches by cause that happened.
std::string switches_line(const TrialResult& r) {
  std::string s;
  for (int c = 0; c < kNumCauses; ++c) {
    const long n = r.switches[static_cast<size_t>(c)];
    if (n == 0) continue;
    s += (s.empty() ? "" : ", ") + std::string(to_string(static_cast<Cause>(c))) + " " +
         std::to_string(n);
  }
  return s.empty() ? "none" : s;
}

std::string default_run_dir(const std::string& model) {
  const std::time_t now = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", std::localtime(&now));
  std::string m = model;
  for (char& c : m) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return "runs/" + std::string(buf) + "_" + m;
}

}  // namespace

TrialVariance trajectory_variance(const FlightLog& flight, const VarianceProbe& probe) {
  TrialVariance v;
  for (size_t i = 0; i < flight.x.size(); ++i) {
    float x[kStateDim], u[kControlDim];
    for (int j = 0; j < kStateDim; ++j) x[j] = static_cast<float>(flight.x[i][j]);
    for (int c = 0; c < kControlDim; ++c) u[c] = flight.u[i][c];
    double mix[3], conf[3];
    probe(x, u, mix, conf);
    for (int o = 0; o < 3; ++o) {
      v.mixture[o] += mix[o];
      v.confidence[o] += conf[o];
    }
    ++v.steps;
  }
  for (int o = 0; o < 3 && v.steps > 0; ++o) {
    v.mixture[o] /= static_cast<double>(v.steps);
    v.confidence[o] /= static_cast<double>(v.steps);
  }
  return v;
}

std::string format_results(const std::vector<TrialResult>& results, const std::string& model,
                           std::ostream& out, const OptimizerConfig& settings,
                           const std::vector<TrialVariance>* variance) {
  std::ostringstream js;
  js << std::fixed << std::setprecision(4) << "{\"model\": \"" << model
     << "\", \"settings\": {\"rollouts\": " << settings.rollouts
     << ", \"iterations\": " << settings.iterations << ", \"subrollouts\": " << settings.subrollouts
     << ", \"variance\": \"" << to_string(settings.effective_variance()) << "\", \"backend\": \""
     << to_string(settings.backend) << "\", \"horizon\": " << settings.horizon
     << ", \"lambda\": " << settings.lambda << "}, \"trials\": [";
  out << "\n"
      << std::left << std::setw(6) << "trial" << std::setw(30) << "outcome" << std::right
      << std::setw(6) << "laps" << std::setw(10) << "time s" << std::setw(12) << "total cost"
      << std::setw(10) << "cost/s" << std::setw(12) << "8 closest m" << std::setw(12)
      << "plan ms p50" << std::setw(9) << "p99" << std::setw(8) << "stalls" << std::setw(8)
      << "hovers"
      << "\n";
  long stalls = 0, hovers = 0;
  int done = 0, obstacle = 0, floor = 0, left = 0, timeout = 0, trapped = 0, landed = 0;
  double t = 0, c = 0, cps = 0, cp = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    const TrialResult& r = results[i];
    out << std::left << std::setw(6) << r.trial << std::setw(30) << outcome(r) << std::right
        << std::setw(6) << r.laps_done << std::fixed << std::setprecision(2) << std::setw(10)
        << r.time_s << std::setw(12) << std::setprecision(0) << r.total_cost << std::setw(10)
        << std::setprecision(1) << r.cost_per_s << std::setw(12) << std::setprecision(3)
        << r.closest_passes_mean_m << std::setw(12) << r.plan_ms_median << std::setw(9)
        << r.plan_ms_p99 << std::setw(8) << r.stalls << std::setw(8) << r.hover_engagements << "\n"
        << "      switches: " << switches_line(r) << "\n";
    stalls += r.stalls;
    hovers += r.hover_engagements;
    js << (i ? ", " : "") << "{\"trial\": " << r.trial
       << ", \"completed\": " << (r.completed ? "true" : "false") << ", \"contact\": \""
       << contact_id(r.contact) << "\", \"timed_out\": " << (r.timed_out ? "true" : "false")
       << ", \"trapped\": " << (r.trapped ? "true" : "false") << ", \"laps\": " << r.laps_done
       << ", \"time_s\": " << r.time_s << ", \"total_cost\": " << r.total_cost
       << ", \"cost_per_s\": " << r.cost_per_s
       << ", \"closest_passes_mean_m\": " << r.closest_passes_mean_m << ", \"passes\": " << r.passes
       << ", \"plans\": " << r.plans << ", \"hover_fallback_steps\": " << r.hover_fallback_steps
       << ", \"plan_ms_median\": " << r.plan_ms_median << ", \"plan_ms_p99\": " << r.plan_ms_p99
       << ", \"outcome\": \"" << outcome(r) << "\", \"final_mode\": \"" << to_string(r.final_mode)
       << "\", \"landed\": " << (r.landed ? "true" : "false") << ", \"stalls\": " << r.stalls
       << ", \"hover_engagements\": " << r.hover_engagements
       << ", \"link_losses\": " << r.link_losses << ", \"plans_late\": " << r.plans_late
       << ", \"plans_rejected\": " << r.plans_rejected
       << ", \"fallback_used\": " << (r.fallback_used ? "true" : "false")
       << ", \"blind_steps\": " << r.blind_steps << ", \"level_outs\": " << r.level_outs
       << ", \"vehicle_locked\": " << (r.vehicle_locked ? "true" : "false")
       << ", \"max_outside_fence_m\": " << r.max_outside_fence_m
       << ", \"max_hold_deviation_m\": " << max_hold_deviation(r) << ", \"switches\": {";
    for (int k = 0, n = 0; k < kNumCauses; ++k) {
      if (r.switches[static_cast<size_t>(k)] == 0) continue;
      js << (n++ ? ", " : "") << "\"" << to_string(static_cast<Cause>(k))
         << "\": " << r.switches[static_cast<size_t>(k)];
    }
    js << "}}";
    if (r.completed) {
      ++done;
      t += r.time_s;
      c += r.total_cost;
      cps += r.cost_per_s;
      cp += r.closest_passes_mean_m;
    } else if (r.contact == Contact::kObstacle) {
      ++obstacle;
    } else if (r.contact == Contact::kFloor) {
      ++floor;
    } else if (r.contact == Contact::kLeftArena) {
      ++left;
    } else if (r.trapped) {
      ++trapped;
    } else if (r.landed) {
      ++landed;
    } else {
      ++timeout;
    }
  }
  const double n = done > 0 ? done : 1;
  out << "\nTable 3 (" << model << "): completed " << done << "/" << results.size()
      << "; crashed: obstacle " << obstacle << ", floor " << floor << ", left arena " << left
      << "; timed out " << timeout << "; trapped " << trapped << "; landed " << landed << "\n";
  out << "  over completed trials: time " << std::setprecision(2) << t / n << " s, total cost "
      << std::setprecision(0) << c / n << ", cost/s " << std::setprecision(1) << cps / n
      << ", mean of 8 closest passes " << std::setprecision(3) << cp / n << " m\n";
  out << "  paper (analytic): 37.05 s, 6943, 186.9, 0.23 m\n";
  out << "  supervisor: " << stalls << " optimizer stalls, " << hovers << " hover engagements\n";
  js << "], \"summary\": {\"completed\": " << done << ", \"trials\": " << results.size()
     << ", \"crashed_obstacle\": " << obstacle << ", \"crashed_floor\": " << floor
     << ", \"left_arena\": " << left << ", \"timed_out\": " << timeout
     << ", \"trapped\": " << trapped << ", \"landed\": " << landed << ", \"time_s\": " << t / n
     << ", \"total_cost\": " << c / n << ", \"cost_per_s\": " << cps / n
     << ", \"closest_passes_mean_m\": " << cp / n << ", \"stalls\": " << stalls
     << ", \"hover_engagements\": " << hovers << "}";
  if (variance && !variance->empty()) {
    // Table 4: every trial's trajectory mean, then the mean over all trials (crashed ones too:
    // the variance along where the optimizer chose to fly).
    double mix[3] = {0, 0, 0}, conf[3] = {0, 0, 0};
    js << std::setprecision(5) << ", \"table4\": {\"per_trial\": [";
    for (size_t i = 0; i < variance->size(); ++i) {
      const TrialVariance& v = (*variance)[i];
      js << (i ? ", " : "") << "{\"mixture\": [" << v.mixture[0] << ", " << v.mixture[1] << ", "
         << v.mixture[2] << "], \"confidence\": [" << v.confidence[0] << ", " << v.confidence[1]
         << ", " << v.confidence[2] << "], \"steps\": " << v.steps << "}";
      for (int o = 0; o < 3; ++o) {
        mix[o] += v.mixture[o] / static_cast<double>(variance->size());
        conf[o] += v.confidence[o] / static_cast<double>(variance->size());
      }
    }
    js << "], \"mixture\": [" << mix[0] << ", " << mix[1] << ", " << mix[2]
       << "], \"confidence\": [" << conf[0] << ", " << conf[1] << ", " << conf[2] << "]}";
    out << "\nTable 4 (" << model << ", M = " << settings.subrollouts
        << "): mean predicted variance of x'', y'', z'' along the flown trajectories, (m/s^2)^2\n"
        << std::setprecision(3) << "  Eq. 1 mixture variance: " << mix[0] << " / " << mix[1]
        << " / " << mix[2] << "\n  confidence bound^2:     " << conf[0] << " / " << conf[1] << " / "
        << conf[2] << "\n  paper (M = 1 .. 32): .27/.39/1.39 .. .20/.32/1.14\n";
  }
  js << "}\n";
  return js.str();
}

std::vector<TrialResult> run_experiment(const ExperimentOptions& opt,
                                        const OptimizerFactory& factory, std::ostream& out,
                                        std::ostream& progress,
                                        const OptimizerFactory* fallback_factory,
                                        const VarianceProbe& probe) {
  namespace fs = std::filesystem;
  const std::string dir = opt.out_dir.empty() ? default_run_dir(opt.model_name) : opt.out_dir;
  fs::create_directories(dir);
  {
    std::ofstream tj(dir + "/task.json");
    tj << task_to_json(opt.lockstep.task, opt.task_name);
    if (!tj) throw std::runtime_error("cannot write " + dir + "/task.json");
  }
  out << "pi2rh experiment: task " << opt.task_name << ", model " << opt.model_name << ", "
      << opt.trials << " trials, K = " << opt.optimizer.rollouts
      << ", T = " << opt.optimizer.horizon << ", " << opt.optimizer.iterations
      << " iterations/step, M = " << opt.optimizer.subrollouts << " sub-rollouts (variance "
      << to_string(opt.optimizer.effective_variance()) << "), lambda " << opt.optimizer.lambda
      << ", weighting " << to_string(opt.optimizer.weighting) << ", backend "
      << to_string(opt.optimizer.backend) << ", compute latency " << opt.lockstep.compute_latency_ms
      << " ms\n  run folder: " << dir << "\n";
  std::vector<TrialResult> results;
  std::vector<FlightLog> flights;
  std::vector<TrialVariance> variance;
  for (int trial = 0; trial < opt.trials; ++trial) {
    OptimizerConfig oc = opt.optimizer;
    oc.seed = trial_seed(opt.optimizer.seed, trial);
    std::string err;
    std::unique_ptr<Optimizer> optimizer = factory(oc, &err);
    if (!optimizer) throw std::runtime_error("cannot build the optimizer: " + err);
    std::unique_ptr<Optimizer> fallback;
    if (fallback_factory != nullptr && opt.lockstep.safety.fallback_backend) {
      OptimizerConfig fc = oc;
      fc.backend = Backend::kCpu;
      fallback = (*fallback_factory)(fc, &err);
      if (!fallback) throw std::runtime_error("cannot build the fallback optimizer: " + err);
    }
    char name[64];
    std::snprintf(name, sizeof name, "%s/trial_%02d.csv", dir.c_str(), trial);
    std::ofstream csv(name);
    if (!csv) throw std::runtime_error(std::string("cannot write ") + name);
    csv.precision(7);
    std::snprintf(name, sizeof name, "%s/trial_%02d_events.csv", dir.c_str(), trial);
    std::ofstream ev(name);
    if (!ev) throw std::runtime_error(std::string("cannot write ") + name);
    ev.precision(9);
    const auto w0 = std::chrono::steady_clock::now();
    auto prog = [&](int tr, double t_s, int laps) {
      progress << "\r  trial " << tr + 1 << "/" << opt.trials << ": t = " << std::fixed
               << std::setprecision(1) << t_s << " s, lap " << laps + 1 << "/"
               << opt.lockstep.task.laps << "   " << std::flush;
    };
    flights.emplace_back();
    TrialResult r = run_trial(opt.lockstep, *optimizer, trial, oc.seed, &csv, prog, &flights.back(),
                              fallback.get(), &ev);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    progress << "\r  trial " << trial + 1 << "/" << opt.trials << ": " << outcome(r) << " after "
             << std::fixed << std::setprecision(1) << r.time_s << " s (" << r.laps_done
             << " laps), " << wall << " s wall            \n"
             << std::flush;
    results.push_back(r);
    if (probe) variance.push_back(trajectory_variance(flights.back(), probe));
  }
  const std::string js =
      format_results(results, opt.model_name, out, opt.optimizer, probe ? &variance : nullptr);
  {
    std::ofstream sj(dir + "/summary.json");
    sj << js;
  }
  out << "  wrote " << dir << "/summary.json, task.json, trial_NN.csv and trial_NN_events.csv\n";
  // The analytic model's 1-second Euler propagation error on these flights (the paper's Table 1).
  PropagationErrorTable table;
  table.names.push_back("analytic vs truth sim");
  table.columns.push_back(propagation_error(flights, analytic_stepper(opt.lockstep.model_params)));
  out << "\n1-second Euler propagation error of the analytic model on the flown trajectories:\n";
  print_table1(out, table);
  if (opt.plots) {
    std::string err;
    const int rc =
        run_program({"/usr/bin/python3", "tools/plot_trial.py", dir}, dir + "/plots.log", &err);
    if (rc == 0) {
      out << "  plots: " << dir << "/trial_NN.png, " << dir << "/trials.png\n";
    } else {
      out << "  plots: not drawn (" << (rc < 0 ? err : "see " + dir + "/plots.log")
          << "; needs /usr/bin/python3 with matplotlib)\n";
    }
  }
  return results;
}

std::uint64_t trial_seed(std::uint64_t base, int trial) {
  return base * 1000003ULL + static_cast<std::uint64_t>(trial);
}

std::string ExperimentOptions::validate() const {
  std::vector<std::string> e;
  if (trials < 1 || trials > 100) e.push_back("trials must be in [1, 100]");
  if (layouts < 0 || layouts > 1000) e.push_back("layouts must be in [0, 1000]");
  if (std::string s = optimizer.validate(); !s.empty()) e.push_back(s);
  if (std::string s = lockstep.validate(); !s.empty()) e.push_back(s);
  if (e.empty()) {
    // The warm start is shifted by whole rollout steps per control period: a step that does not
    // divide the period makes the plan drift against the clock.
    const double steps = lockstep.control_period_ms * 1e-3 / optimizer.dt_s;
    if (std::abs(steps - std::round(steps)) > 1e-4)
      e.push_back("dt_s (" + std::to_string(optimizer.dt_s) +
                  " s) must divide the control period (" +
                  std::to_string(lockstep.control_period_ms) + " ms)");
    // A plan must still hold commands when the next one takes effect, or every cycle ends in
    // hover.
    const double horizon_ms = optimizer.horizon * optimizer.dt_s * 1e3;
    if (horizon_ms <= lockstep.control_period_ms + lockstep.compute_latency_ms)
      e.push_back("the horizon (" + std::to_string(horizon_ms) +
                  " ms) must outlast the control period plus the compute latency");
  }
  std::string out;
  for (const std::string& s : e) out += (out.empty() ? "" : "; ") + s;
  return out;
}

struct ExperimentCommand::Flags {
  CLI::App* app = nullptr;
  std::string task_path = "configs/tasks/paper.yaml";
  std::string model = "analytic";
  std::string controller_path, sim_path, safety_path, out_dir;
  int trials = ExperimentOptions{}.trials;
  bool no_plots = false;
  std::string fallback;
  // Fault flags (comma lists; empty: not given).
  std::vector<double> stall, optimizer_error, link_loss, land_at, mocap_dropout, mocap_freeze,
      mocap_delay, mocap_noise, gust;
  std::string layouts;
  std::uint64_t layout_seed = ExperimentOptions{}.layout_seed;
  FlagLayer<OptimizerConfig> optimizer;
  FlagLayer<LockstepConfig> lockstep;
};

namespace {

// Window flags: START_S,DURATION_S (+ extra values) onto the faults they name. Ranges are checked
// by the configs' validate() in resolve().
void apply_fault_flags(const ExperimentCommand::Flags& f, LockstepConfig* c) {
  LockstepFaults& lf = c->faults;
  MocapFaults& mf = c->mocap.faults;
  if (!f.stall.empty()) {
    lf.stall.start_s = f.stall[0];
    lf.stall.duration_ms = f.stall[1];
    lf.stall.period_s = f.stall.size() > 2 ? f.stall[2] : 0.0;
  }
  auto window = [](const std::vector<double>& v, auto* w) {
    if (v.empty()) return;
    w->start_s = v[0];
    w->duration_s = v[1];
  };
  window(f.optimizer_error, &lf.optimizer_error);
  window(f.link_loss, &lf.link_loss);
  if (!f.land_at.empty()) {
    lf.land_request_s[0] = f.land_at[0];
    lf.land_request_s[1] = f.land_at.size() > 1 ? f.land_at[1] : -1.0;
  }
  window(f.mocap_dropout, &mf.dropout);
  window(f.mocap_freeze, &mf.freeze);
  window(f.mocap_delay, &mf.delay);
  if (!f.mocap_delay.empty()) mf.delay_ms = f.mocap_delay[2];
  window(f.mocap_noise, &mf.noise);
  if (!f.mocap_noise.empty()) mf.noise_position_m = f.mocap_noise[2];
  if (!f.gust.empty()) {
    TruthGust& g = c->truth.gust;
    g.start_s = f.gust[0];
    g.duration_s = f.gust[1];
    for (int i = 0; i < 3; ++i) g.force_n[i] = f.gust[static_cast<size_t>(2 + i)];
  }
}

// A mocap delay fault needs room for its frames in flight (MocapSimConfig::validate).
void size_mocap_queue(MocapSimConfig* m) {
  if (!(m->faults.delay.duration_s > 0.0)) return;
  const double need = m->rate_hz * (m->latency_ms + m->jitter_ms + m->faults.delay_ms) * 1e-3 + 2.0;
  if (std::isfinite(need) && m->queue_capacity < need)
    m->queue_capacity = static_cast<int>(std::min(65536.0, std::ceil(need)));
}

}  // namespace

ExperimentCommand::ExperimentCommand(CLI::App& root) : f_(std::make_unique<Flags>()) {
  Flags& f = *f_;
  CLI::App* a = root.add_subcommand(
      "experiment", "Fly a task in lockstep simulation and print the paper's Table 3");
  f.app = a;
  a->add_option("--task", f.task_path, "task file (YAML)")->capture_default_str();
  a->add_option("--model", f.model,
                "dynamics model the controller uses: analytic, or lwpr:FILE (from pi2rh train)")
      ->capture_default_str();
  a->add_option("--trials", f.trials, "number of trials")->capture_default_str();
  a->add_option("--controller", f.controller_path,
                "controller file (YAML) with OptimizerConfig keys; flags given here win over it");
  a->add_option("--sim", f.sim_path, "simulator file (YAML): truth / mocap / estimator overrides");
  a->add_option("--out", f.out_dir, "run folder (default runs/<time>_<model>)");
  a->add_flag("--no-plots", f.no_plots, "do not draw the PNG plots");
  add_optimizer_flags(a, f.optimizer);
  f.lockstep.add(a, "--latency-ms", &LockstepConfig::compute_latency_ms,
                 "compute latency: a plan takes effect this long after its state");
  a->add_option("--safety", f.safety_path,
                "safety file (YAML): supervisor, geofence, hover controller keys");
  a->add_option("--fallback", f.fallback,
                "on an optimizer error: cpu (switch to the CPU backend) or none (hover, then land)")
      ->check(CLI::IsMember({"cpu", "none"}));
  auto fault = [&](const char* name, std::vector<double>* v, int lo, int hi, const char* help) {
    a->add_option(name, *v, help)->expected(lo, hi)->delimiter(',')->group("Fault injection");
  };
  fault("--stall", &f.stall, 2, 3,
        "START_S,DURATION_MS[,PERIOD_S]: delay the optimizer (once, or every PERIOD_S)");
  fault("--optimizer-error", &f.optimizer_error, 2, 2,
        "START_S,DURATION_S: the primary backend's plan() fails");
  fault("--link-loss", &f.link_loss, 2, 2,
        "START_S,DURATION_S: setpoints do not reach the vehicle");
  fault("--land-at", &f.land_at, 1, 2, "T1[,T2]: a land request (SIGINT) at T1, a second at T2");
  fault("--mocap-dropout", &f.mocap_dropout, 2, 2, "START_S,DURATION_S: no mocap frames");
  fault("--mocap-freeze", &f.mocap_freeze, 2, 2, "START_S,DURATION_S: mocap repeats a frame");
  fault("--mocap-delay", &f.mocap_delay, 3, 3, "START_S,DURATION_S,DELAY_MS: mocap arrives late");
  fault("--mocap-noise", &f.mocap_noise, 3, 3,
        "START_S,DURATION_S,STD_M: extra mocap position noise");
  fault("--gust", &f.gust, 5, 5, "START_S,DURATION_S,FX,FY,FZ: a force pulse (N) on the vehicle");
  f.lockstep.add_with<double>(
      a, "--trap-time", "a trial ends as trapped after this long without progress, s (0: off)",
      CommanderConfig{}.trap_time_s,
      [](LockstepConfig& c, const double& v) { c.safety.trap_time_s = v; });
  f.lockstep.add_with<double>(
      a, "--trap-progress", "progress towards the waypoint that resets the trapped timer, m",
      CommanderConfig{}.trap_progress_m,
      [](LockstepConfig& c, const double& v) { c.safety.trap_progress_m = v; });
  a->add_option("--layouts", f.layouts,
                "random:N: fly one trial on each of N generated layouts (arena and costs from "
                "--task)");
  a->add_option("--layout-seed", f.layout_seed, "seed of the generated layouts")
      ->capture_default_str();
}

ExperimentCommand::~ExperimentCommand() = default;

bool ExperimentCommand::parsed() const { return f_->app->parsed(); }

ExperimentOptions ExperimentCommand::resolve() const {
  const Flags& f = *f_;
  ExperimentOptions ex;
  ex.lockstep.task = load_task(f.task_path);
  ex.task_name = f.task_path;
  if (!f.controller_path.empty()) load_optimizer_config(f.controller_path, &ex.optimizer);
  if (!f.sim_path.empty()) {
    SimConfigRefs refs{&ex.lockstep.truth, &ex.lockstep.mocap, &ex.lockstep.estimator,
                       &ex.lockstep.firmware, &ex.lockstep.faults};
    load_sim_config(f.sim_path, refs);
  }
  if (!f.safety_path.empty()) load_safety_config(f.safety_path, &ex.lockstep.safety);
  f.optimizer.apply(&ex.optimizer);
  f.lockstep.apply(&ex.lockstep);
  apply_fault_flags(f, &ex.lockstep);
  size_mocap_queue(&ex.lockstep.mocap);
  if (!f.fallback.empty()) ex.lockstep.safety.fallback_backend = f.fallback == "cpu";
  ex.trials = f.trials;
  if (!f.layouts.empty()) ex.layouts = parse_layouts_flag(f.layouts);
  ex.layout_seed = f.layout_seed;
  ex.out_dir = f.out_dir;
  ex.plots = !f.no_plots;
  ex.model_name = f.model;
  if (std::string e = ex.validate(); !e.empty()) throw ConfigError(e);
  check_model_config(ex.model_name, ex.optimizer);
  return ex;
}

int ExperimentCommand::run() const {
  const ExperimentOptions ex = resolve();
  if (ex.layouts > 0) {
    // Each layout's optimizer plans inside its geofence (run_layouts passes planning_task).
    const LayoutFactory lf = [&ex](const Task& task, Backend backend) {
      return model_factory(ex.model_name, ex.lockstep.model_params, task, backend);
    };
    const auto runs = run_layouts(ex, lf, std::cout, std::cerr);
    int failed = 0;
    for (const auto& r : runs) failed += r.result.completed ? 0 : 1;
    if (failed > 0) {
      std::cerr << "pi2rh: " << failed << " of " << runs.size() << " layouts did not complete\n";
      return kExitFailure;
    }
    return kExitOk;
  }
  // The optimizer plans inside the geofence (planning_task); the truth simulator flies the arena.
  const Task plan_task = planning_task(ex.lockstep);
  const OptimizerFactory factory =
      model_factory(ex.model_name, ex.lockstep.model_params, plan_task, ex.optimizer.backend);
  const OptimizerFactory fallback =
      model_factory(ex.model_name, ex.lockstep.model_params, plan_task, Backend::kCpu);
  const auto results =
      run_experiment(ex, factory, std::cout, std::cerr, &fallback,
                     model_variance_probe(ex.model_name, ex.lockstep.model_params));
  int failed = 0;
  for (const auto& r : results) failed += r.completed ? 0 : 1;
  if (failed > 0) {
    std::cerr << "pi2rh: " << failed << " of " << results.size() << " trials did not complete\n";
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace pi2rh
