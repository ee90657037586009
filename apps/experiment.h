// `pi2rh experiment`: lockstep flights of a task, reported in the form of the paper's Table 3.
// Set-up and reporting code (allocates, prints, throws).
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "apps/lockstep.h"
#include "control/optimizer.h"

namespace CLI {
class App;
}

namespace pi2rh {

// Builds a fresh optimizer for a trial (the model is fixed by the caller).
using OptimizerFactory =
    std::function<std::unique_ptr<Optimizer>(const OptimizerConfig&, std::string* error)>;

// sigma^2 of the learned model's accelerations x'', y'', z'' at (x, u): the Eq. 1 mixture variance
// and the confidence bound squared (models/lwpr_accel.h), (m/s^2)^2.
using VarianceProbe =
    std::function<void(const float* x, const float* u, double mixture[3], double confidence[3])>;

// The paper's Table 4 for one trial: the mean predicted variance of x'', y'', z'' along the flown
// trajectory (every logged control step: true state, applied command).
struct TrialVariance {
  double mixture[3] = {0, 0, 0};
  double confidence[3] = {0, 0, 0};
  long steps = 0;
};
TrialVariance trajectory_variance(const FlightLog& flight, const VarianceProbe& probe);

struct ExperimentOptions {
  LockstepConfig lockstep;
  // optimizer.seed is the base seed: trial i flies with a seed derived from it and i.
  OptimizerConfig optimizer;
  std::string model_name = "analytic";
  std::string task_name = "paper";
  int trials = 5;
  std::string out_dir;  // empty: runs/<time>_<model>
  bool plots = true;
  // > 0: fly one trial on each of this many generated layouts instead of `trials` on the task
  // (apps/layout_runner.h); the task is then the base the layouts take their arena and costs from.
  int layouts = 0;
  std::uint64_t layout_seed = 1;
  // Every part valid on its own, and the parts consistent with each other (the rollout step
  // divides the control period; a plan outlasts the wait for the next one). Empty when valid.
  std::string validate() const;
};

// "completed", "trapped", "landed: CAUSE" (the commander landed it, for that cause), "crashed:
// obstacle" (floor, left arena), "motors stopped", "timed out" or "stopped".
std::string outcome(const TrialResult& r);

// The seed trial i flies with, from the base seed.
std::uint64_t trial_seed(std::uint64_t base, int trial);

// Runs the trials, writes the run folder (task.json, trial_NN.csv, trial_NN_events.csv,
// summary.json, plots) and prints the table; with a variance probe (a learned model) also Table 4.
// fallback_factory (may be null) builds the CPU optimizer a trial switches to when the supervisor
// asks for its fallback backend. Returns the results.
std::vector<TrialResult> run_experiment(const ExperimentOptions& opt,
                                        const OptimizerFactory& factory, std::ostream& out,
                                        std::ostream& progress,
                                        const OptimizerFactory* fallback_factory = nullptr,
                                        const VarianceProbe& probe = {});

// Prints Table 3 style rows and a summary, and Table 4 when variance is given (one entry per
// trial); returns the same as JSON, with the optimizer settings.
std::string format_results(const std::vector<TrialResult>& results, const std::string& model,
                           std::ostream& out, const OptimizerConfig& settings = {},
                           const std::vector<TrialVariance>* variance = nullptr);

// The `experiment` subcommand's flags. resolve() builds the options in the one order every command
// follows: defaults, then the --controller and --sim files, then the flags given; then validates.
class ExperimentCommand {
 public:
  explicit ExperimentCommand(CLI::App& root);
  ExperimentCommand(const ExperimentCommand&) = delete;
  ExperimentCommand& operator=(const ExperimentCommand&) = delete;
  ~ExperimentCommand();
  bool parsed() const;
  ExperimentOptions resolve() const;  // throws ConfigError
  int run() const;                    // an exit code (apps/cli.h)
  struct Flags;                       // the parsed flags (experiment.cc)

 private:
  std::unique_ptr<Flags> f_;
};

}  // namespace pi2rh
