#include "apps/layout_runner.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "apps/config_io.h"
#include "apps/spawn.h"

namespace pi2rh {
namespace {

// Outcome as an identifier for the CSV/JSON: completed, trapped, landed, obstacle, floor,
// left_arena, motors_stopped, timed_out, stopped.
const char* outcome_id(const TrialResult& r) {
  if (r.completed) return "completed";
  if (r.trapped) return "trapped";
  if (r.landed) return "landed";
  if (r.contact != Contact::kNone) return contact_id(r.contact);
  if (r.final_mode == Mode::kStopped) return "motors_stopped";
  return r.timed_out ? "timed_out" : "stopped";
}

}  // namespace

int parse_layouts_flag(const std::string& value) {
  const std::string prefix = "random:";
  if (value.rfind(prefix, 0) != 0)
    throw ConfigError("--layouts must be random:N (got '" + value + "')");
  const std::string n = value.substr(prefix.size());
  int v = 0;
  try {
    size_t used = 0;
    v = std::stoi(n, &used);
    if (used != n.size()) throw std::invalid_argument(n);
  } catch (const std::exception&) {
    throw ConfigError("--layouts random:N needs a whole number N (got '" + n + "')");
  }
  if (v < 1 || v > 1000) throw ConfigError("--layouts random:N needs N in [1, 1000]");
  return v;
}

std::string format_layout_results(const std::vector<LayoutRun>& runs, const std::string& label,
                                  std::ostream& out) {
  std::ostringstream js;
  js << std::fixed << std::setprecision(4) << "{\"label\": \"" << label << "\", \"layouts\": [";
  out << "\n"
      << std::left << std::setw(7) << "layout" << std::setw(16) << "pattern" << std::setw(6)
      << "legs" << std::right << std::setw(9) << "gate m" << "  " << std::left << std::setw(20)
      << "outcome" << std::right << std::setw(5) << "laps" << std::setw(9) << "time s"
      << std::setw(10) << "cost" << std::setw(12) << "8 closest m"
      << "\n";
  int done = 0, obstacle = 0, floor = 0, left = 0, timeout = 0, trapped = 0, landed = 0;
  double t = 0, c = 0, cp = 0;
  for (size_t i = 0; i < runs.size(); ++i) {
    const Layout& l = runs[i].layout;
    const TrialResult& r = runs[i].result;
    const std::string legs = leg_obstructions(l.task);
    out << std::left << std::setw(7) << l.index << std::setw(16) << to_string(l.pattern)
        << std::setw(6) << legs << std::right << std::fixed << std::setprecision(2)
        << std::setw(9) << l.min_gate_gap_m << "  " << std::left << std::setw(20) << outcome(r)
        << std::right << std::setw(5) << r.laps_done << std::setw(9) << r.time_s
        << std::setw(10) << std::setprecision(0) << r.total_cost << std::setw(12)
        << std::setprecision(3) << r.closest_passes_mean_m << "\n";
    js << (i ? ", " : "") << "{\"layout\": " << l.index << ", \"pattern\": \""
       << to_string(l.pattern) << "\", \"legs\": \"" << legs
       << "\", \"min_gate_gap_m\": " << l.min_gate_gap_m << ", \"outcome\": \"" << outcome_id(r)
       << "\", \"completed\": " << (r.completed ? "true" : "false")
       << ", \"trapped\": " << (r.trapped ? "true" : "false") << ", \"contact\": \""
       << contact_id(r.contact) << "\", \"timed_out\": " << (r.timed_out ? "true" : "false")
       << ", \"laps\": " << r.laps_done << ", \"time_s\": " << r.time_s
       << ", \"total_cost\": " << r.total_cost << ", \"cost_per_s\": " << r.cost_per_s
       << ", \"closest_passes_mean_m\": " << r.closest_passes_mean_m
       << ", \"passes\": " << r.passes << ", \"plan_ms_median\": " << r.plan_ms_median << "}";
    if (r.completed) {
      ++done;
      t += r.time_s;
      c += r.total_cost;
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
  out << "\nLayouts (" << label << "): completed " << done << "/" << runs.size()
      << "; crashed: obstacle " << obstacle << ", floor " << floor << ", left arena " << left
      << "; timed out " << timeout << "; trapped " << trapped << "; landed " << landed << "\n"
      << "  over completed layouts: time " << std::setprecision(2) << t / n << " s, total cost "
      << std::setprecision(0) << c / n << ", mean of 8 closest passes " << std::setprecision(3)
      << cp / n << " m\n";
  js << "], \"summary\": {\"layouts\": " << runs.size() << ", \"completed\": " << done
     << ", \"crashed_obstacle\": " << obstacle << ", \"crashed_floor\": " << floor
     << ", \"left_arena\": " << left << ", \"timed_out\": " << timeout
     << ", \"trapped\": " << trapped << ", \"landed\": " << landed << ", \"time_s\": " << t / n
     << ", \"total_cost\": " << c / n << ", \"closest_passes_mean_m\": " << cp / n << "}}\n";
  return js.str();
}

std::vector<LayoutRun> run_layouts(const ExperimentOptions& opt, const LayoutFactory& factory,
                                   std::ostream& out, std::ostream& progress) {
  namespace fs = std::filesystem;
  const std::string dir = opt.out_dir.empty() ? "runs/layouts" : opt.out_dir;
  fs::create_directories(dir);
  const OptimizerConfig& oc0 = opt.optimizer;
  std::ostringstream label;
  label << opt.model_name << ", K " << oc0.rollouts << ", T " << oc0.horizon << ", "
        << to_string(oc0.weighting) << ", terminal " << oc0.terminal_weight << "/m, stall ";
  if (oc0.stall_time_s > 0.f) {
    label << oc0.stall_time_s << " s (noise x" << oc0.stall_noise_scale << ", terminal x"
          << oc0.stall_terminal_scale << ")";
  } else {
    label << "off";
  }
  out << "pi2rh experiment: " << opt.layouts << " random layouts (seed " << opt.layout_seed
      << ") from " << opt.task_name << ", " << label.str() << ", " << oc0.iterations
      << " iterations/step, lambda " << oc0.lambda << ", trapped after "
      << opt.lockstep.safety.trap_time_s << " s without " << opt.lockstep.safety.trap_progress_m
      << " m of progress\n  run folder: " << dir << "\n";
  std::vector<LayoutRun> runs;
  for (int i = 0; i < opt.layouts; ++i) {
    LayoutRun run;
    run.layout = generate_layout(opt.lockstep.task, opt.layout_seed, i);
    char name[64];
    std::snprintf(name, sizeof name, "%s/layout_%02d", dir.c_str(), i);
    {
      std::ofstream tj(std::string(name) + ".json");
      tj << task_to_json(run.layout.task, "layout " + std::to_string(i));
      if (!tj) throw std::runtime_error(std::string("cannot write ") + name + ".json");
    }
    LockstepConfig lc = opt.lockstep;
    lc.task = run.layout.task;
    OptimizerConfig oc = oc0;
    oc.seed = trial_seed(oc0.seed, i);
    const Task plan_task = planning_task(lc);
    std::string err;
    std::unique_ptr<Optimizer> optimizer = factory(plan_task, oc.backend)(oc, &err);
    if (!optimizer) throw std::runtime_error("cannot build the optimizer: " + err);
    std::unique_ptr<Optimizer> fallback;
    if (lc.safety.fallback_backend) {
      OptimizerConfig fc = oc;
      fc.backend = Backend::kCpu;
      fallback = factory(plan_task, Backend::kCpu)(fc, &err);
      if (!fallback) throw std::runtime_error("cannot build the fallback optimizer: " + err);
    }
    std::ofstream csv(std::string(name) + ".csv");
    if (!csv) throw std::runtime_error(std::string("cannot write ") + name + ".csv");
    csv.precision(7);
    std::ofstream ev(std::string(name) + "_events.csv");
    if (!ev) throw std::runtime_error(std::string("cannot write ") + name + "_events.csv");
    ev.precision(9);
    const auto w0 = std::chrono::steady_clock::now();
    auto prog = [&](int, double t_s, int laps) {
      progress << "\r  layout " << i + 1 << "/" << opt.layouts << ": t = " << std::fixed
               << std::setprecision(1) << t_s << " s, lap " << laps + 1 << "   " << std::flush;
    };
    run.result = run_trial(lc, *optimizer, i, oc.seed, &csv, prog, nullptr, fallback.get(), &ev);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    progress << "\r  layout " << i + 1 << "/" << opt.layouts << " (" << to_string(run.layout.pattern)
             << "): " << outcome(run.result) << " after " << std::fixed << std::setprecision(1)
             << run.result.time_s << " s, " << wall << " s wall            \n"
             << std::flush;
    runs.push_back(run);
  }
  const std::string js = format_layout_results(runs, label.str(), out);
  {
    std::ofstream f(dir + "/layouts.json");
    f << js;
    if (!f) throw std::runtime_error("cannot write " + dir + "/layouts.json");
  }
  {
    std::ofstream f(dir + "/layouts.csv");
    f << "layout,pattern,legs,min_gate_gap_m,outcome,laps,time_s,total_cost,"
         "closest_passes_mean_m\n";
    f << std::fixed << std::setprecision(4);
    for (const LayoutRun& r : runs) {
      f << r.layout.index << "," << to_string(r.layout.pattern) << ","
        << leg_obstructions(r.layout.task) << "," << r.layout.min_gate_gap_m << ","
        << outcome_id(r.result) << "," << r.result.laps_done << "," << r.result.time_s << ","
        << r.result.total_cost << "," << r.result.closest_passes_mean_m << "\n";
    }
    if (!f) throw std::runtime_error("cannot write " + dir + "/layouts.csv");
  }
  out << "  wrote " << dir
      << "/layouts.json, layouts.csv, layout_NN.json, layout_NN.csv and layout_NN_events.csv\n";
  if (opt.plots) {
    std::string err;
    const int rc =
        run_program({"/usr/bin/python3", "tools/plot_layouts.py", dir}, dir + "/plots.log", &err);
    if (rc == 0) {
      out << "  plots: " << dir << "/layouts.png\n";
    } else {
      out << "  plots: not drawn (" << (rc < 0 ? err : "see " + dir + "/plots.log")
          << "; needs /usr/bin/python3 with matplotlib)\n";
    }
  }
  return runs;
}

}  // namespace pi2rh
