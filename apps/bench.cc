#include "apps/bench.h"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/bench_lwpr.h"
#include "apps/bench_pipeline.h"

namespace pi2rh {

void run_optimizer_bench(const BenchOptions& opt, const Task& task, const OptimizerFactory& factory,
                         const std::string& model_name, std::ostream& out) {
  std::ostringstream js;
  const char* backend = to_string(opt.backend);
  js << std::fixed << std::setprecision(5) << "{\"benchmark\": \"" << backend
     << " optimizer\", \"backend\": \"" << backend << "\", \"model\": \"" << model_name
     << "\", \"horizon\": " << opt.horizon << ", \"threads\": " << opt.threads << ", \"rows\": [";
  out << backend << " PI2-RH optimizer, " << model_name << " model, T = " << opt.horizon << ", "
      << (opt.backend == Backend::kCpu ? std::to_string(opt.threads) + " threads, " : "")
      << opt.iterations
      << " timed iterations per row (one plan() with 1 iteration each, upload and download "
         "included)\n";
  out << std::setw(8) << "K" << std::setw(14) << "median ms" << std::setw(12) << "p99 ms"
      << std::setw(22) << "rollout-steps/s\n";
  for (size_t row = 0; row < opt.rollouts.size(); ++row) {
    OptimizerConfig cfg;
    cfg.rollouts = opt.rollouts[row];
    cfg.horizon = opt.horizon;
    cfg.iterations = 1;
    cfg.threads = opt.threads;
    cfg.backend = opt.backend;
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

struct BenchCommand::Flags {
  CLI::App* app = nullptr;
  CLI::App* lwpr = nullptr;
  CLI::App* cross = nullptr;
  CLI::App* pipeline = nullptr;
  PipelineBenchOptions pipe;
  BenchOptions bench;
  std::string model = "analytic";
  std::string backend = "cpu";
  std::string lwpr_json = "runs/bench_lwpr.json";
  std::string cross_json = "runs/bench_lwpr_cross.json";
  std::uint64_t cross_seed = 1;
};

BenchCommand::BenchCommand(CLI::App& root) : f_(std::make_unique<Flags>()) {
  Flags& f = *f_;
  CLI::App* b = root.add_subcommand("bench", "Print the optimizer timing table (CPU or CUDA)");
  f.app = b;
  b->add_option("--json", f.bench.json_path, "also write the table as JSON here")
      ->capture_default_str();
  b->add_option("--iterations", f.bench.iterations, "timed iterations per row (>= 200)")
      ->capture_default_str();
  b->add_option("--threads", f.bench.threads, "CPU threads")->capture_default_str();
  b->add_option("--rollouts", f.bench.rollouts, "rollout counts to time")->capture_default_str();
  b->add_option("--model", f.model, "dynamics model: analytic or lwpr:FILE")->capture_default_str();
  b->add_option("--backend", f.backend, "where rollouts run: cpu or cuda")->capture_default_str();
  f.lwpr = b->add_subcommand(
      "lwpr", "LWPR update and prediction time per call (cross and quadrotor models)");
  f.lwpr->add_option("--json", f.lwpr_json, "also write the table as JSON here")
      ->capture_default_str();
  f.cross = b->add_subcommand("lwpr-cross",
                              "LWPR accuracy on the 2-D cross benchmark (nMSE, receptive fields)");
  f.cross->add_option("--json", f.cross_json, "also write the table as JSON here")
      ->capture_default_str();
  f.cross->add_option("--seed", f.cross_seed, "sample seed")->capture_default_str();
  f.pipeline = b->add_subcommand(
      "pipeline", "The flight pipeline's own overhead (everything except plan()), in-process");
  f.pipeline->add_option("--seconds", f.pipe.seconds, "flying time measured")->capture_default_str();
  f.pipeline->add_option("--mocap-rate", f.pipe.mocap_rate_hz, "mocap frames per second")
      ->capture_default_str();
  f.pipeline->add_option("--rollouts", f.pipe.rollouts, "rollouts K of the optimizer")
      ->capture_default_str();
  f.pipeline->add_option("--model", f.pipe.model, "dynamics model: analytic or lwpr:FILE")
      ->capture_default_str();
  f.pipeline->add_option("--station", f.pipe.station_path, "station file: threads and timing")
      ->capture_default_str();
  f.pipeline->add_option("--json", f.pipe.json_path, "also write the results as JSON here")
      ->capture_default_str();
}

BenchCommand::~BenchCommand() = default;

bool BenchCommand::parsed() const { return f_->app->parsed(); }

int BenchCommand::run() const {
  const Flags& f = *f_;
  if (f.lwpr->parsed()) {
    ensure_parent_dir(f.lwpr_json);
    return run_lwpr_speed_bench(std::cout, f.lwpr_json);
  }
  if (f.pipeline->parsed()) return run_pipeline_bench(f.pipe, std::cout);
  if (f.cross->parsed()) {
    ensure_parent_dir(f.cross_json);
    return run_lwpr_cross_benchmark(std::cout, f.cross_json, f.cross_seed);
  }
  BenchOptions b = f.bench;
  b.backend = backend_flag(f.backend);
  if (b.iterations < 200 || b.iterations > 100000)
    throw ConfigError("--iterations must be in [200, 100000]");
  if (b.rollouts.empty()) throw ConfigError("--rollouts needs at least one count");
  OptimizerConfig probe;
  probe.horizon = b.horizon;
  probe.threads = b.threads;
  for (int k : b.rollouts) {
    probe.rollouts = k;
    if (std::string e = probe.validate(); !e.empty()) throw ConfigError(e);
  }
  const Task task = load_task("configs/tasks/paper.yaml");
  const OptimizerFactory factory = model_factory(f.model, QuadParams{}, task, b.backend);
  ensure_parent_dir(b.json_path);
  run_optimizer_bench(b, task, factory, f.model, std::cout);
  return kExitOk;
}

}  // namespace pi2rh
