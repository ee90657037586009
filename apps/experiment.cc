#include "apps/experiment.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "apps/config_io.h"
#include "control/cpu_optimizer.h"

namespace pi2rh {
namespace {

const char* outcome(const TrialResult& r) {
  if (r.completed) return "completed";
  switch (r.contact) {
    case Contact::kObstacle: return "crashed: obstacle";
    case Contact::kFloor: return "crashed: floor";
    case Contact::kLeftArena: return "crashed: left arena";
    case Contact::kNone: break;
  }
  return r.timed_out ? "timed out" : "stopped";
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

std::string format_results(const std::vector<TrialResult>& results, const std::string& model,
                           std::ostream& out) {
  std::ostringstream js;
  js << std::fixed << std::setprecision(4) << "{\"model\": \"" << model << "\", \"trials\": [";
  out << "\n"
      << std::left << std::setw(6) << "trial" << std::setw(22) << "outcome" << std::right
      << std::setw(6) << "laps" << std::setw(10) << "time s" << std::setw(12) << "total cost"
      << std::setw(10) << "cost/s" << std::setw(12) << "8 closest m" << std::setw(12)
      << "plan ms p50" << std::setw(9) << "p99"
      << "\n";
  int done = 0, obstacle = 0, floor = 0, left = 0, timeout = 0;
  double t = 0, c = 0, cps = 0, cp = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    const TrialResult& r = results[i];
    out << std::left << std::setw(6) << r.trial << std::setw(22) << outcome(r) << std::right
        << std::setw(6) << r.laps_done << std::fixed << std::setprecision(2) << std::setw(10)
        << r.time_s << std::setw(12) << std::setprecision(0) << r.total_cost << std::setw(10)
        << std::setprecision(1) << r.cost_per_s << std::setw(12) << std::setprecision(3)
        << r.closest_passes_mean_m << std::setw(12) << r.plan_ms_median << std::setw(9)
        << r.plan_ms_p99 << "\n";
    js << (i ? ", " : "") << "{\"trial\": " << r.trial
       << ", \"completed\": " << (r.completed ? "true" : "false") << ", \"contact\": \""
       << contact_id(r.contact) << "\", \"timed_out\": " << (r.timed_out ? "true" : "false")
       << ", \"laps\": " << r.laps_done << ", \"time_s\": " << r.time_s
       << ", \"total_cost\": " << r.total_cost << ", \"cost_per_s\": " << r.cost_per_s
       << ", \"closest_passes_mean_m\": " << r.closest_passes_mean_m << ", \"passes\": " << r.passes
       << ", \"plans\": " << r.plans << ", \"hover_fallback_steps\": " << r.hover_fallback_steps
       << ", \"plan_ms_median\": " << r.plan_ms_median << ", \"plan_ms_p99\": " << r.plan_ms_p99
       << "}";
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
    } else {
      ++timeout;
    }
  }
  const double n = done > 0 ? done : 1;
  out << "\nTable 3 (" << model << "): completed " << done << "/" << results.size()
      << "; crashed: obstacle " << obstacle << ", floor " << floor << ", left arena " << left
      << "; timed out " << timeout << "\n";
  out << "  over completed trials: time " << std::setprecision(2) << t / n << " s, total cost "
      << std::setprecision(0) << c / n << ", cost/s " << std::setprecision(1) << cps / n
      << ", mean of 8 closest passes " << std::setprecision(3) << cp / n << " m\n";
  out << "  paper (analytic): 37.05 s, 6943, 186.9, 0.23 m\n";
  js << "], \"summary\": {\"completed\": " << done << ", \"trials\": " << results.size()
     << ", \"crashed_obstacle\": " << obstacle << ", \"crashed_floor\": " << floor
     << ", \"left_arena\": " << left << ", \"timed_out\": " << timeout << ", \"time_s\": " << t / n
     << ", \"total_cost\": " << c / n << ", \"cost_per_s\": " << cps / n
     << ", \"closest_passes_mean_m\": " << cp / n << "}}\n";
  return js.str();
}

std::vector<TrialResult> run_experiment(const ExperimentOptions& opt,
                                        const OptimizerFactory& factory, std::ostream& out,
                                        std::ostream& progress) {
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
      << " iterations/step, lambda " << opt.optimizer.lambda << ", compute latency "
      << opt.lockstep.compute_latency_ms << " ms\n  run folder: " << dir << "\n";
  std::vector<TrialResult> results;
  std::vector<FlightLog> flights;
  for (int trial = 0; trial < opt.trials; ++trial) {
    OptimizerConfig oc = opt.optimizer;
    oc.seed = opt.seed * 1000003ULL + static_cast<std::uint64_t>(trial);
    std::string err;
    std::unique_ptr<Optimizer> optimizer = factory(oc, &err);
    if (!optimizer) throw std::runtime_error("cannot build the optimizer: " + err);
    char name[64];
    std::snprintf(name, sizeof name, "%s/trial_%02d.csv", dir.c_str(), trial);
    std::ofstream csv(name);
    if (!csv) throw std::runtime_error(std::string("cannot write ") + name);
    csv.precision(7);
    const auto w0 = std::chrono::steady_clock::now();
    auto prog = [&](int tr, double t_s, int laps) {
      progress << "\r  trial " << tr + 1 << "/" << opt.trials << ": t = " << std::fixed
               << std::setprecision(1) << t_s << " s, lap " << laps + 1 << "/"
               << opt.lockstep.task.laps << "   " << std::flush;
    };
    flights.emplace_back();
    TrialResult r =
        run_trial(opt.lockstep, *optimizer, trial, oc.seed, &csv, prog, &flights.back());
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    progress << "\r  trial " << trial + 1 << "/" << opt.trials << ": " << outcome(r) << " after "
             << std::fixed << std::setprecision(1) << r.time_s << " s (" << r.laps_done
             << " laps), " << wall << " s wall            \n"
             << std::flush;
    results.push_back(r);
  }
  const std::string js = format_results(results, opt.model_name, out);
  {
    std::ofstream sj(dir + "/summary.json");
    sj << js;
  }
  out << "  wrote " << dir << "/summary.json, task.json and trial_NN.csv\n";
  // The analytic model's 1-second Euler propagation error on these flights (the paper's Table 1).
  PropagationErrorTable table;
  table.names.push_back("analytic vs truth sim");
  table.columns.push_back(propagation_error(flights, analytic_stepper(opt.lockstep.model_params)));
  out << "\n1-second Euler propagation error of the analytic model on the flown trajectories:\n";
  print_table1(out, table);
  if (opt.plots) {
    const std::string cmd =
        "/usr/bin/python3 tools/plot_trial.py '" + dir + "' > '" + dir + "/plots.log' 2>&1";
    if (std::system(cmd.c_str()) == 0) {
      out << "  plots: " << dir << "/trial_NN.png, " << dir << "/trials.png\n";
    } else {
      out << "  plots: not drawn (see " << dir
          << "/plots.log; needs /usr/bin/python3 with matplotlib)\n";
    }
  }
  return results;
}

void run_optimizer_bench(const BenchOptions& opt, const Task& task, const OptimizerFactory& factory,
                         const std::string& model_name, std::ostream& out) {
  std::ostringstream js;
  js << std::fixed << std::setprecision(5) << "{\"benchmark\": \"cpu optimizer\", \"model\": \""
     << model_name << "\", \"horizon\": " << opt.horizon << ", \"threads\": " << opt.threads
     << ", \"rows\": [";
  out << "CPU PI2-RH optimizer, " << model_name << " model, T = " << opt.horizon << ", "
      << opt.threads << " threads, " << opt.iterations
      << " timed iterations per row (one plan() with 1 iteration each)\n";
  out << std::setw(8) << "K" << std::setw(14) << "median ms" << std::setw(12) << "p99 ms"
      << std::setw(22) << "rollout-steps/s\n";
  for (size_t row = 0; row < opt.rollouts.size(); ++row) {
    OptimizerConfig cfg;
    cfg.rollouts = opt.rollouts[row];
    cfg.horizon = opt.horizon;
    cfg.iterations = 1;
    cfg.threads = opt.threads;
    std::string err;
    auto o = factory(cfg, &err);
    if (!o) throw std::runtime_error(err);
    Stamped<State> s;
    for (int i = 0; i < 3; ++i) s.value[kPx + i] = task.waypoints_m[0][i];
    Goal g;
    for (int i = 0; i < 3; ++i) g.position_m[i] = task.waypoints_m[1][i];
    Stamped<Plan> p;
    std::vector<double> ms;
    for (int i = 0; i < opt.iterations + 20; ++i) {
      s.measured_ns += s_to_ns(cfg.dt_s);
      const auto t0 = std::chrono::steady_clock::now();
      if (o->plan(s, g, &p) != Status::kOk) throw std::runtime_error("plan failed");
      const double d =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i >= 20) ms.push_back(d);  // the first calls warm caches and threads
    }
    std::sort(ms.begin(), ms.end());
    const double med = ms[ms.size() / 2], p99 = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
    const double rate = static_cast<double>(cfg.rollouts) * cfg.horizon / (med * 1e-3);
    out << std::setw(8) << cfg.rollouts << std::setw(14) << std::fixed << std::setprecision(3)
        << med << std::setw(12) << p99 << std::setw(20) << std::scientific << std::setprecision(3)
        << rate << std::defaultfloat << "\n";
    js << (row ? ", " : "") << "{\"rollouts\": " << cfg.rollouts << ", \"median_ms\": " << med
       << ", \"p99_ms\": " << p99 << ", \"rollout_steps_per_s\": " << rate << "}";
  }
  js << "]}\n";
  if (!opt.json_path.empty()) {
    std::ofstream f(opt.json_path);
    f << js.str();
    if (!f) throw std::runtime_error("cannot write " + opt.json_path);
    out << "wrote " << opt.json_path << "\n";
  }
}

}  // namespace pi2rh
