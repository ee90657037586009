// `pi2rh experiment` and `pi2rh bench`: the lockstep experiment in the form of the paper's Table 3,
// and the optimizer timing table. Set-up and reporting code (allocates, prints, throws).
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "apps/lockstep.h"
#include "control/optimizer.h"

namespace pi2rh {

// Builds a fresh optimizer for a trial (the model is fixed by the caller).
using OptimizerFactory =
    std::function<std::unique_ptr<Optimizer>(const OptimizerConfig&, std::string* error)>;

struct ExperimentOptions {
  LockstepConfig lockstep;
  OptimizerConfig optimizer;
  std::string model_name = "analytic";
  std::string task_name = "paper";
  int trials = 5;
  std::uint64_t seed = 1;
  std::string out_dir;  // empty: runs/<time>_<model>
  bool plots = true;
};

// Runs the trials, writes the run folder (task.json, trial_NN.csv, summary.json, plots) and
// prints the table. Returns the results.
std::vector<TrialResult> run_experiment(const ExperimentOptions& opt,
                                        const OptimizerFactory& factory, std::ostream& out,
                                        std::ostream& progress);

// Prints Table 3 style rows and a summary; returns the same as JSON.
std::string format_results(const std::vector<TrialResult>& results, const std::string& model,
                           std::ostream& out);

struct BenchOptions {
  std::vector<int> rollouts = {250, 1000, 4000};
  int horizon = 50;
  int iterations = 300;  // timed optimizer iterations per row (>= 200)
  int threads = 2;
  std::string json_path;
};

// CPU optimizer time per iteration (median, p99) on the paper task's first leg, for the model
// the factory builds.
void run_optimizer_bench(const BenchOptions& opt, const Task& task, const OptimizerFactory& factory,
                         const std::string& model_name, std::ostream& out);

}  // namespace pi2rh
