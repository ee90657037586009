// The pi2rh command line: experiment (lockstep flights of a task), bench (optimizer timing).
#include <exception>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "apps/bench_lwpr.h"
#include "apps/config_io.h"
#include "apps/experiment.h"
#include "apps/train.h"
#include "control/cpu_optimizer.h"
#include "models/lwpr_dynamics_file.h"

namespace {

// The optimizer factory for --model analytic | lwpr:FILE.
pi2rh::OptimizerFactory model_factory(const std::string& model, const pi2rh::QuadParams& params,
                                      const pi2rh::Task& task) {
  using namespace pi2rh;
  if (model == "analytic") {
    const AnalyticModel m{params};
    return [m, task](const OptimizerConfig& c, std::string* err) {
      return make_cpu_optimizer(c, m, task, err);
    };
  }
  if (model.rfind("lwpr:", 0) == 0) {
    auto learned = std::make_shared<LwprRolloutModel>(
        make_lwpr_rollout_model(load_lwpr_dynamics(model.substr(5)), params));
    return [learned, task](const OptimizerConfig& c, std::string* err) {
      return learned->wide ? make_cpu_optimizer(c, learned->model8, task, err)
                           : make_cpu_optimizer(c, learned->model4, task, err);
    };
  }
  throw ConfigError("unknown --model '" + model + "' (expected analytic or lwpr:FILE)");
}

int run(int argc, char** argv) {
  using namespace pi2rh;
  CLI::App app{"pi2rh: receding-horizon path-integral control for Crazyflie quadrotors"};
  app.require_subcommand(1);

  ExperimentOptions ex;
  std::string task_path = "configs/tasks/paper.yaml", model = "analytic", controller_path, sim_path;
  auto* exp = app.add_subcommand("experiment",
                                 "Fly a task in lockstep simulation and print the paper's Table 3");
  exp->add_option("--task", task_path, "task file (YAML)")->capture_default_str();
  exp->add_option("--model", model,
                  "dynamics model the controller uses: analytic, or lwpr:FILE (from pi2rh train)")
      ->capture_default_str();
  exp->add_option("--trials", ex.trials, "number of trials")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  exp->add_option("--seed", ex.seed, "base seed (trial i uses a seed derived from it)")
      ->capture_default_str();
  exp->add_option("--rollouts", ex.optimizer.rollouts, "rollouts K")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  exp->add_option("--iterations", ex.optimizer.iterations, "optimizer iterations per control step")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  exp->add_option("--lambda", ex.optimizer.lambda, "temperature")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  exp->add_option("--noise-hold", ex.optimizer.noise_hold_steps,
                  "steps each sampled perturbation is held")
      ->check(CLI::Range(1, 128))
      ->capture_default_str();
  std::vector<float> noise_std;
  exp->add_option("--noise-std", noise_std,
                  "exploration std: roll rate, pitch rate, yaw rate (rad/s), thrust (N)")
      ->expected(4);
  exp->add_option("--threads", ex.optimizer.threads, "CPU threads for rollouts")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  exp->add_option("--latency-ms", ex.lockstep.compute_latency_ms,
                  "compute latency: a plan takes effect this long after its state")
      ->check(CLI::Range(0.0, 200.0))
      ->capture_default_str();
  exp->add_option("--controller", controller_path,
                  "controller file (YAML) with OptimizerConfig keys");
  exp->add_option("--sim", sim_path, "simulator file (YAML): truth / mocap / estimator overrides");
  exp->add_option("--out", ex.out_dir, "run folder (default runs/<time>_<model>)");
  bool no_plots = false;
  exp->add_flag("--no-plots", no_plots, "do not draw the PNG plots");

  BenchOptions bench;
  auto* ben = app.add_subcommand("bench", "Print the CPU optimizer timing table");
  bench.json_path = "runs/bench_optimizer.json";
  ben->add_option("--json", bench.json_path, "also write the table as JSON here")
      ->capture_default_str();
  ben->add_option("--iterations", bench.iterations, "timed iterations per row")
      ->check(CLI::Range(200, 100000))
      ->capture_default_str();
  ben->add_option("--threads", bench.threads, "CPU threads")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  ben->add_option("--rollouts", bench.rollouts, "rollout counts to time")->capture_default_str();
  std::string bench_model = "analytic";
  ben->add_option("--model", bench_model, "dynamics model: analytic or lwpr:FILE")
      ->capture_default_str();
  std::string lwpr_json = "runs/bench_lwpr.json", cross_json = "runs/bench_lwpr_cross.json";
  std::uint64_t cross_seed = 1;
  auto* ben_lwpr = ben->add_subcommand(
      "lwpr", "LWPR update and prediction time per call (cross and quadrotor models)");
  ben_lwpr->add_option("--json", lwpr_json, "also write the table as JSON here")
      ->capture_default_str();
  auto* ben_cross = ben->add_subcommand(
      "lwpr-cross", "LWPR accuracy on the 2-D cross benchmark (nMSE, receptive fields)");
  ben_cross->add_option("--json", cross_json, "also write the table as JSON here")
      ->capture_default_str();
  ben_cross->add_option("--seed", cross_seed, "sample seed")->capture_default_str();

  TrainOptions tr;
  auto* trn =
      app.add_subcommand("train", "Learn LWPR dynamics from experiment logs; print Table 1");
  trn->add_option("--logs", tr.log_dirs, "run folders with trial_NN.csv logs")
      ->required()
      ->expected(1, 1000);
  trn->add_option("--out", tr.out_path, "model file to write")->required();
  trn->add_option("--inputs", tr.inputs, "LWPR inputs: roll,pitch,yaw,thrust[,vx,vy,vz]")
      ->capture_default_str();
  trn->add_option("--epochs", tr.epochs, "passes over the training samples")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  trn->add_option("--holdout", tr.holdout_fraction, "share of flights held out")
      ->check(CLI::Range(0.0, 0.9))
      ->capture_default_str();
  trn->add_option("--init-d", tr.init_d, "LWPR initial distance metric (spherical)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  trn->add_option("--init-alpha", tr.init_alpha, "LWPR distance-metric learning rate")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  trn->add_option("--w-gen", tr.w_gen, "LWPR activation threshold for a new receptive field")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  trn->add_option("--penalty", tr.penalty, "LWPR smoothness penalty")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  trn->add_option("--w-prune", tr.w_prune,
                  "LWPR pruning threshold on the second-highest activation (>= 1: never prune)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  std::string prune_rule = prune_rule_name(tr.prune_rule);
  trn->add_option("--prune-rule", prune_rule,
                  "which of two overlapping receptive fields pruning removes: narrower | wider")
      ->check(CLI::IsMember({"narrower", "wider"}))
      ->capture_default_str();
  trn->add_option("--seed", tr.seed, "shuffle seed")->capture_default_str();
  bool train_no_plots = false;
  trn->add_flag("--no-plots", train_no_plots, "do not draw the learning-curve PNG");

  CLI11_PARSE(app, argc, argv);

  if (trn->parsed()) {
    tr.plots = !train_no_plots;
    tr.prune_rule = parse_prune_rule(prune_rule);
    train_lwpr_dynamics(tr, std::cout, std::cerr);
    return 0;
  }

  if (exp->parsed()) {
    ex.lockstep.task = load_task(task_path);
    ex.task_name = task_path;
    if (!controller_path.empty()) load_optimizer_config(controller_path, &ex.optimizer);
    if (!sim_path.empty())
      load_sim_config(sim_path, &ex.lockstep.truth, &ex.lockstep.mocap, &ex.lockstep.estimator);
    for (size_t c = 0; c < noise_std.size(); ++c) ex.optimizer.noise_std[c] = noise_std[c];
    if (std::string e = ex.optimizer.validate(); !e.empty()) throw ConfigError(e);
    ex.plots = !no_plots;
    ex.model_name = model;
    const OptimizerFactory factory =
        model_factory(model, ex.lockstep.model_params, ex.lockstep.task);
    const auto results = run_experiment(ex, factory, std::cout, std::cerr);
    for (const auto& r : results) {
      if (!r.completed) return 3;  // the table is printed; a failed trial is a non-zero exit
    }
    return 0;
  }
  // The JSON goes beside the table; make its folder first.
  auto ensure_parent = [](const std::string& path) {
    const std::filesystem::path parent = std::filesystem::path(path).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent);
  };
  if (ben_lwpr->parsed()) {
    ensure_parent(lwpr_json);
    return run_lwpr_speed_bench(std::cout, lwpr_json);
  }
  if (ben_cross->parsed()) {
    ensure_parent(cross_json);
    return run_lwpr_cross_benchmark(std::cout, cross_json, cross_seed);
  }
  if (ben->parsed()) {
    const Task task = load_task("configs/tasks/paper.yaml");
    ensure_parent(bench.json_path);
    run_optimizer_bench(bench, task, model_factory(bench_model, QuadParams{}, task), bench_model,
                        std::cout);
    return 0;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const pi2rh::ConfigError& e) {
    std::cerr << "pi2rh: config error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "pi2rh: error: " << e.what() << "\n";
    return 1;
  }
}
