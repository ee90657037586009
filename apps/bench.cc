#include "apps/bench.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <ostream>
#include <span>
#include <sstream>
#include <stdexcept>

#include "apps/bench_lwpr.h"
#include "apps/bench_pipeline.h"
#include "apps/cli.h"
#include "apps/config_io.h"
#include "control/noise.h"
#include "models/analytic_model.h"
#include "models/lwpr_dynamics_file.h"
#if defined(PI2RH_HAVE_CUDA_BACKEND)
#include "gpu/cuda_optimizer.h"
#endif

namespace pi2rh {

namespace {

struct BenchRow {
  double median_ms = 0.0, p99_ms = 0.0;
  std::string kernel = "-";  // the CUDA kernel (and the fast kernel's rollouts per block)
};

// Times opt.iterations plan() calls (after 20 warm-up calls) of the optimizer the factory builds
// for cfg, on the task's first leg.
BenchRow time_plans(const OptimizerConfig& cfg, int requested_rpb, int iterations, const Task& task,
                    const OptimizerFactory& factory) {
  std::string err;
  auto o = factory(cfg, &err);
  if (!o) throw std::runtime_error(err);
  BenchRow row;
#if defined(PI2RH_HAVE_CUDA_BACKEND)
  if (const auto* c = dynamic_cast<const CudaOptimizer*>(o.get())) {
    row.kernel = c->kernel_name();
    if (c->rollouts_per_block() > 0) {
      row.kernel.append("/").append(std::to_string(c->rollouts_per_block()));
      if (requested_rpb == 0) row.kernel.append(" auto");
    }
  }
#else
  (void)requested_rpb;
#endif
  Stamped<State> s;
  for (int i = 0; i < 3; ++i) s.value[kPx + i] = task.waypoints_m[0][i];
  Goal g;
  for (int i = 0; i < 3; ++i) g.position_m[i] = task.waypoints_m[1][i];
  Stamped<Plan> p;
  std::vector<double> ms;
  for (int i = 0; i < iterations + 20; ++i) {
    s.measured_ns += s_to_ns(cfg.dt_s);
    const auto t0 = std::chrono::steady_clock::now();
    if (o->plan(s, g, &p) != Status::kOk) throw std::runtime_error("plan failed");
    const double d =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (i >= 20) ms.push_back(d);  // the first calls warm caches and threads
  }
  std::sort(ms.begin(), ms.end());
  row.median_ms = ms[ms.size() / 2];
  row.p99_ms = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  return row;
}

}  // namespace

void run_optimizer_bench(const BenchOptions& opt, const Task& task, const OptimizerFactory& factory,
                         const std::string& model_name, std::ostream& out) {
  std::ostringstream js;
  const char* backend = to_string(opt.backend);
  js << std::fixed << std::setprecision(5) << "{\"benchmark\": \"" << backend
     << " optimizer\", \"backend\": \"" << backend << "\", \"model\": \"" << model_name
     << "\", \"horizon\": " << opt.horizon << ", \"weighting\": \"" << to_string(opt.weighting)
     << "\", \"threads\": " << opt.threads << ", \"variance\": \"" << to_string(opt.variance)
     << "\", \"rows\": [";
  out << backend << " PI2-RH optimizer, " << model_name << " model, T = " << opt.horizon << ", "
      << to_string(opt.weighting) << " weighting, "
      << (opt.backend == Backend::kCpu ? std::to_string(opt.threads) + " threads, " : "")
      << opt.iterations
      << " timed iterations per row (one plan() with 1 iteration each, upload and download "
         "included); variance "
      << to_string(opt.variance) << " (auto: the mean model at M = 1)\n";
  out << std::setw(8) << "K" << std::setw(5) << "M" << std::setw(12) << "median ms" << std::setw(10)
      << "p99 ms" << std::setw(22) << "sub-rollout-steps/s" << std::setw(14) << "kernel"
      << "\n";
  bool first = true;
  for (const int k : opt.rollouts) {
    for (const int m : opt.subrollouts) {
      for (const int rpb : opt.cuda_rpb) {
        OptimizerConfig cfg;
        cfg.cuda_rollouts_per_block = rpb;
        cfg.rollouts = k;
        cfg.subrollouts = m;
        cfg.variance = opt.variance;
        cfg.cuda_kernel = opt.cuda_kernel;
        cfg.horizon = opt.horizon;
        cfg.iterations = 1;
        cfg.threads = opt.threads;
        cfg.backend = opt.backend;
        cfg.weighting = opt.weighting;
        const BenchRow r = time_plans(cfg, rpb, opt.iterations, task, factory);
        const double rate = static_cast<double>(k) * m * cfg.horizon / (r.median_ms * 1e-3);
        out << std::setw(8) << k << std::setw(5) << m << std::setw(12) << std::fixed
            << std::setprecision(3) << r.median_ms << std::setw(10) << r.p99_ms << std::setw(22)
            << std::scientific << std::setprecision(3) << rate << std::defaultfloat << std::setw(14)
            << r.kernel << "\n";
        js << (first ? "" : ", ") << "{\"rollouts\": " << k << ", \"subrollouts\": " << m
           << ", \"kernel\": \"" << r.kernel << "\", \"median_ms\": " << r.median_ms
           << ", \"p99_ms\": " << r.p99_ms << ", \"sub_rollout_steps_per_s\": " << rate << "}";
        first = false;
      }
    }
  }
  js << "]}\n";
  if (!opt.json_path.empty()) {
    std::ofstream f(opt.json_path);
    f << js.str();
    if (!f) throw std::runtime_error("cannot write " + opt.json_path);
    out << "wrote " << opt.json_path << "\n";
  }
}

namespace {

// Deterministic uniforms and normals from the rollout noise's counter-based hash (the same on
// every build, unlike std:: distributions).
float paper_uniform(std::uint32_t i, float lo, float hi) {
  return lo + (hi - lo) * static_cast<float>(hash32(i * 0x9e3779b9U + 0x7f4a7c15U) >> 8) *
                  5.9604644775390625e-8f;
}

// One LWPR model of the analytic accelerations; z_scale is norm_out of z''.
LwprDynamics train_paper_model(double z_scale) {
  LwprDynamics d;  // inputs: the paper's (phi, theta, psi, F)
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.init_D_spherical = 0.5;
  c.penalty = 1e-3;
  c.w_gen = 0.1;
  c.init_alpha = 50.0;
  c.norm_in = {0.5, 0.5, 0.5, 0.2};
  c.norm_out = {1.0, 1.0, z_scale};
  if (d.model.configure(c) != Status::kOk) throw std::runtime_error("paper model: bad config");
  const AnalyticModel a;
  const std::uint32_t stream = noise_stream(2014, 0);
  for (std::uint32_t i = 0; i < 20000; ++i) {
    float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim];
    x[kRoll] = paper_uniform(4 * i, -0.35f, 0.35f);
    x[kPitch] = paper_uniform(4 * i + 1, -0.35f, 0.35f);
    x[kYaw] = paper_uniform(4 * i + 2, -0.3f, 0.3f);
    u[kThrust] = paper_uniform(4 * i + 3, 0.2f, 0.42f);
    a.derivative(x, u, xd);
    float g[4];
    gaussian_pair(stream, 2 * i, &g[0], &g[1]);
    gaussian_pair(stream, 2 * i + 1, &g[2], &g[3]);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    const double y[3] = {xd[kVx] + 0.15 * g[0], xd[kVy] + 0.15 * g[1], xd[kVz] + 0.15 * g[2]};
    if (d.model.update(std::span<const double>(in, 4), y) != Status::kOk)
      throw std::runtime_error("paper model: update failed");
  }
  return d;
}

}  // namespace

void build_paper_model(const std::string& path, std::ostream& out) {
  const int target[3] = {15, 15, 24};
  int best_err = 1 << 30;
  for (int step = 0; step <= 40; ++step) {
    const double z_scale = 0.40 + 0.0025 * step;
    LwprDynamics d = train_paper_model(z_scale);
    const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
    int err = 0;
    for (int o = 0; o < 3; ++o) err += std::abs(r.flat4->n_rf[o] - target[o]);
    best_err = std::min(best_err, err);
    if (err != 0) continue;
    ensure_parent_dir(path);
    save_lwpr_dynamics(path, d);
    out << "built " << path << ": LWPR on (phi, theta, psi, F), 15 / 15 / 24 trustworthy "
        << "receptive fields (norm_out of z'' " << z_scale << ")\n";
    return;
  }
  throw std::runtime_error("paper model: no setting gave 15 / 15 / 24 receptive fields (closest " +
                           std::to_string(best_err) + " off)");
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
  std::string weighting = "total";
  std::string variance = "auto";
  std::string cuda_kernel = "auto";
  std::string paper_model;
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
  b->add_option("--weighting", f.weighting, "per_step (the paper's Eq. 2) or total (MPPI)")
      ->capture_default_str();
  b->add_option("--subrollouts", f.bench.subrollouts,
                "sub-rollout counts M to time with every K (learned models)")
      ->capture_default_str();
  b->add_option("--variance", f.variance,
                "sigma^2 of sampled sub-rollouts: auto (mean at M = 1), mean, mixture, confidence")
      ->capture_default_str();
  b->add_option("--cuda-kernel", f.cuda_kernel, "CUDA rollout kernel: auto, fast or plain")
      ->capture_default_str();
  b->add_option("--cuda-rpb", f.bench.cuda_rpb,
                "rollouts per block of the fast CUDA kernel to time with every K and M (0: "
                "automatic)")
      ->capture_default_str();
  b->add_option("--paper-model", f.paper_model,
                "time the LWPR model in FILE, building one with the paper's sizes (15/15/24 "
                "receptive fields) first if FILE does not exist; overrides --model");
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
  f.pipeline->add_option("--seconds", f.pipe.seconds, "flying time measured")
      ->capture_default_str();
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
  b.weighting = weighting_flag(f.weighting);
  b.variance = variance_flag(f.variance);
  b.cuda_kernel = cuda_kernel_flag(f.cuda_kernel);
  std::string model = f.model;
  if (!f.paper_model.empty()) {
    if (!std::filesystem::exists(f.paper_model)) build_paper_model(f.paper_model, std::cout);
    model = "lwpr:" + f.paper_model;
  }
  if (b.subrollouts.empty()) throw ConfigError("--subrollouts needs at least one count");
  if (b.iterations < 200 || b.iterations > 100000)
    throw ConfigError("--iterations must be in [200, 100000]");
  if (b.rollouts.empty()) throw ConfigError("--rollouts needs at least one count");
  if (b.cuda_rpb.empty()) throw ConfigError("--cuda-rpb needs at least one count");
  for (const int r : b.cuda_rpb)
    if (r < 0 || r > 64) throw ConfigError("--cuda-rpb counts must be in [0, 64] (0: automatic)");
  OptimizerConfig probe;
  probe.horizon = b.horizon;
  probe.threads = b.threads;
  probe.backend = b.backend;
  probe.weighting = b.weighting;
  probe.variance = b.variance;
  probe.cuda_kernel = b.cuda_kernel;
  for (int k : b.rollouts) {
    for (int m : b.subrollouts) {
      probe.rollouts = k;
      probe.subrollouts = m;
      if (std::string e = probe.validate(); !e.empty()) throw ConfigError(e);
      check_model_config(model, probe);
    }
  }
  const Task task = load_task("configs/tasks/paper.yaml");
  const OptimizerFactory factory = model_factory(model, QuadParams{}, task, b.backend);
  ensure_parent_dir(b.json_path);
  run_optimizer_bench(b, task, factory, model, std::cout);
  return kExitOk;
}

}  // namespace pi2rh
