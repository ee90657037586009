#include "apps/cli.h"

#include <exception>
#include <filesystem>
#include <iostream>

#include "apps/bench.h"
#include "apps/fly.h"
#include "apps/sim_vehicle.h"
#include "apps/train.h"
#include "control/cpu_optimizer.h"
#include "models/lwpr_dynamics_file.h"
#if defined(PI2RH_HAVE_CUDA_BACKEND)
#include "gpu/cuda_optimizer.h"
#endif

namespace pi2rh {

namespace {

// Backend::kCuda must be usable before any trial starts: a clear start-up error, never a crash.
void check_backend(Backend backend) {
  if (backend != Backend::kCuda) return;
#if defined(PI2RH_HAVE_CUDA_BACKEND)
  std::string why;
  if (!cuda_backend_available(&why)) throw ConfigError("--backend cuda: " + why);
#else
  throw ConfigError("--backend cuda: this build has no CUDA backend (nvcc was not found)");
#endif
}

template <class Model>
std::unique_ptr<Optimizer> make_optimizer(Backend backend, const OptimizerConfig& c, const Model& m,
                                          const Task& task, std::string* err) {
#if defined(PI2RH_HAVE_CUDA_BACKEND)
  if (backend == Backend::kCuda) return make_cuda_optimizer(c, m, task, err);
#else
  if (backend == Backend::kCuda) {
    if (err) *err = "this build has no CUDA backend";
    return nullptr;
  }
#endif
  return make_cpu_optimizer(c, m, task, err);
}

}  // namespace

Backend backend_flag(const std::string& name) {
  Backend b = Backend::kCpu;
  if (!parse_backend(name, &b))
    throw ConfigError("unknown --backend '" + name + "' (expected cpu or cuda)");
  return b;
}

Weighting weighting_flag(const std::string& name) {
  Weighting w = Weighting::kTotal;
  if (!parse_weighting(name, &w))
    throw ConfigError("unknown --weighting '" + name + "' (expected per_step or total)");
  return w;
}

SubrolloutVariance variance_flag(const std::string& name) {
  SubrolloutVariance v = SubrolloutVariance::kAuto;
  if (!parse_variance(name, &v))
    throw ConfigError("unknown --variance '" + name +
                      "' (expected auto, mean, mixture or confidence)");
  return v;
}

CudaKernel cuda_kernel_flag(const std::string& name) {
  CudaKernel k = CudaKernel::kAuto;
  if (!parse_cuda_kernel(name, &k))
    throw ConfigError("unknown --cuda-kernel '" + name + "' (expected auto, plain or fast)");
  return k;
}

void check_model_config(const std::string& model, const OptimizerConfig& cfg) {
  if (model != "analytic") return;
  if (cfg.subrollouts != 1 || cfg.samples_model())
    throw ConfigError("the analytic model is deterministic: --subrollouts must be 1 and "
                      "--variance auto or mean (got subrollouts " +
                      std::to_string(cfg.subrollouts) + ", variance " + to_string(cfg.variance) +
                      "); sub-rollouts sample a learned model, --model lwpr:FILE");
}

VarianceProbe model_variance_probe(const std::string& model, const QuadParams& params) {
  if (model.rfind("lwpr:", 0) != 0) return {};
  std::shared_ptr<LwprRolloutModel> learned;
  try {
    learned = std::make_shared<LwprRolloutModel>(
        make_lwpr_rollout_model(load_lwpr_dynamics(model.substr(5)), params));
  } catch (const std::exception& e) {
    throw ConfigError(std::string("--model ") + model + ": " + e.what());
  }
  return [learned](const float* x, const float* u, double mixture[3], double confidence[3]) {
    const auto probe = [&](auto m) {
      float xd[kStateDim];
      rigid_body_derivative<float>(x, u, u[kThrust], m.p.mass_kg, m.p.gravity_m_s2,
                                   m.p.rate_gain_per_s, nullptr, xd);
      const float prior[3] = {xd[kVx], xd[kVy], xd[kVz]};
      float mean[3], v[3];
      m.variance = LwprVariance::kMixture;
      m.acceleration(x, u, prior, mean, v);
      for (int o = 0; o < 3; ++o) mixture[o] = v[o];
      m.variance = LwprVariance::kConfidence;
      m.acceleration(x, u, prior, mean, v);
      for (int o = 0; o < 3; ++o) confidence[o] = v[o];
    };
    if (learned->wide)
      probe(learned->model8);
    else
      probe(learned->model4);
  };
}

OptimizerFactory model_factory(const std::string& model, const QuadParams& params, const Task& task,
                               Backend backend) {
  check_backend(backend);
  if (model == "analytic") {
    const AnalyticModel m{params};
    return [m, task, backend](const OptimizerConfig& c, std::string* err) {
      return make_optimizer(backend, c, m, task, err);
    };
  }
  if (model.rfind("lwpr:", 0) == 0) {
    std::shared_ptr<LwprRolloutModel> learned;
    try {
      learned = std::make_shared<LwprRolloutModel>(
          make_lwpr_rollout_model(load_lwpr_dynamics(model.substr(5)), params));
    } catch (const std::exception& e) {
      // Missing, truncated, corrupt, newer or oversized model files are all bad input.
      throw ConfigError(std::string("--model ") + model + ": " + e.what());
    }
    return [learned, task, backend](const OptimizerConfig& c, std::string* err) {
      return learned->wide ? make_optimizer(backend, c, learned->model8, task, err)
                           : make_optimizer(backend, c, learned->model4, task, err);
    };
  }
  throw ConfigError("unknown --model '" + model + "' (expected analytic or lwpr:FILE)");
}

void add_optimizer_flags(CLI::App* a, FlagLayer<OptimizerConfig>& o) {
  o.add(a, "--seed", &OptimizerConfig::seed,
        "base seed (trial i flies with a seed derived from it)");
  o.add(a, "--rollouts", &OptimizerConfig::rollouts, "rollouts K");
  o.add(a, "--horizon", &OptimizerConfig::horizon, "rollout steps T");
  o.add(a, "--iterations", &OptimizerConfig::iterations, "optimizer iterations per control step");
  o.add(a, "--lambda", &OptimizerConfig::lambda, "temperature");
  o.add(a, "--noise-hold", &OptimizerConfig::noise_hold_steps,
        "steps each sampled perturbation is held");
  o.add(a, "--threads", &OptimizerConfig::threads, "CPU threads for rollouts");
  const OptimizerConfig d;
  o.add_with<std::vector<float>>(
       a, "--noise-std", "exploration std: roll rate, pitch rate, yaw rate (rad/s), thrust (N)",
       std::vector<float>(d.noise_std, d.noise_std + kControlDim),
       [](OptimizerConfig& c, const std::vector<float>& v) {
         for (int i = 0; i < kControlDim; ++i) c.noise_std[i] = v[static_cast<size_t>(i)];
       })
      ->expected(kControlDim);
  o.add_with<std::string>(
      a, "--backend", "where rollouts run: cpu or cuda", "cpu",
      [](OptimizerConfig& c, const std::string& v) { c.backend = backend_flag(v); });
  o.add(a, "--subrollouts", &OptimizerConfig::subrollouts,
        "sub-rollouts M per rollout (learned models; the paper's §3.2)");
  o.add_with<std::string>(
      a, "--variance",
      "sigma^2 sub-rollouts draw from: auto (mean at M = 1, else mixture), mean, mixture (Eq. 1), "
      "confidence (LWPR's bound squared)",
      "auto", [](OptimizerConfig& c, const std::string& v) { c.variance = variance_flag(v); });
  o.add_with<std::string>(
      a, "--cuda-kernel", "CUDA rollout kernel: auto, fast or plain", "auto",
      [](OptimizerConfig& c, const std::string& v) { c.cuda_kernel = cuda_kernel_flag(v); });
  o.add_with<std::string>(
      a, "--weighting",
      "per_step (the paper's Eq. 2: cost-to-go per step) or total (MPPI: one weight a rollout)",
      to_string(d.weighting),
      [](OptimizerConfig& c, const std::string& v) { c.weighting = weighting_flag(v); });
  o.add(a, "--terminal-weight", &OptimizerConfig::terminal_weight,
        "terminal cost per metre of geodesic distance to the waypoint (0: the paper's none)");
  o.add(a, "--terminal-grid", &OptimizerConfig::terminal_grid_m,
        "grid spacing of the terminal cost's distance field, m");
  o.add(a, "--terminal-clearance", &OptimizerConfig::terminal_clearance_m,
        "the distance field grows each pole by the vehicle radius plus this, m");
  o.add(a, "--stall-time", &OptimizerConfig::stall_time_s,
        "more exploration after this long without progress to the waypoint, s (0: off)");
  o.add(a, "--stall-progress", &OptimizerConfig::stall_progress_m,
        "progress that resets the stall timer, m");
  o.add(a, "--stall-noise-scale", &OptimizerConfig::stall_noise_scale,
        "noise std factor while stalled");
  o.add(a, "--stall-terminal-scale", &OptimizerConfig::stall_terminal_scale,
        "terminal cost factor while stalled");
}

void ensure_parent_dir(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
}

int run_cli(int argc, const char* const* argv) {
  CLI::App app{"pi2rh: receding-horizon path-integral control for Crazyflie quadrotors"};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 ok, 1 runtime failure, 2 bad input or config.");
  const ExperimentCommand experiment(app);
  const TrainCommand train(app);
  const BenchCommand bench(app);
  const FlyCommand fly(app);
  const SimVehicleCommand sim_vehicle(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help
    std::cerr << "pi2rh: " << e.what() << " (see --help)\n";
    return kExitBadInput;
  }
  try {
    if (experiment.parsed()) return experiment.run();
    if (train.parsed()) return train.run();
    if (bench.parsed()) return bench.run();
    if (fly.parsed()) return fly.run();
    if (sim_vehicle.parsed()) return sim_vehicle.run();
    return kExitBadInput;  // require_subcommand(1) makes this unreachable
  } catch (const ConfigError& e) {
    std::cerr << "pi2rh: config error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "pi2rh: error: " << e.what() << "\n";
    return kExitFailure;
  }
}

}  // namespace pi2rh
