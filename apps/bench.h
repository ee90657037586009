// `pi2rh bench`: timing and accuracy tables (the optimizer per iteration; LWPR per call and on the
// cross benchmark). Benchmarks print tables and write JSON; nothing here asserts a time.
#pragma once

#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "apps/experiment.h"
#include "control/task.h"

namespace CLI {
class App;
}

namespace pi2rh {

struct BenchOptions {
  std::vector<int> rollouts = {250, 1000, 4000};
  std::vector<int> subrollouts = {1};                       // M; each K is timed with each M
  SubrolloutVariance variance = SubrolloutVariance::kAuto;  // M = 1: the mean model unless set
  CudaKernel cuda_kernel = CudaKernel::kAuto;
  std::vector<int> cuda_rpb = {0};  // fast CUDA kernel rollouts per block to time (0: automatic)
  int horizon = 50;
  int iterations = 300;  // timed optimizer iterations per row (>= 200)
  int threads = 2;
  Backend backend = Backend::kCpu;
  Weighting weighting = Weighting::kTotal;
  std::string json_path = "runs/bench_optimizer.json";
};

// Optimizer time per iteration (median, p99; one plan() with 1 iteration, so the state upload and
// plan download of a GPU backend are included) on the paper task's first leg, for the model and
// backend the factory builds, every K with every M; sub-rollout-steps/s = K M T / median.
void run_optimizer_bench(const BenchOptions& opt, const Task& task, const OptimizerFactory& factory,
                         const std::string& model_name, std::ostream& out);

// Writes a learned dynamics file (apps/train's format) with the paper's model sizes: LWPR on the
// paper's inputs (phi, theta, psi, F) trained on the analytic model's accelerations with noise
// (sigma 0.15 m/s^2) over the flight envelope, with 15 / 15 / 24 trustworthy receptive fields for
// x'', y'', z'' (Williams et al. 2014); the output scale of z'' is searched until its count is 24.
// Prints what it built; throws std::runtime_error when no setting hits the sizes.
void build_paper_model(const std::string& path, std::ostream& out);

// The `bench` subcommand and its `lwpr` and `lwpr-cross` subcommands.
class BenchCommand {
 public:
  explicit BenchCommand(CLI::App& root);
  BenchCommand(const BenchCommand&) = delete;
  BenchCommand& operator=(const BenchCommand&) = delete;
  ~BenchCommand();
  bool parsed() const;
  int run() const;  // an exit code (apps/cli.h); throws ConfigError for bad input

 private:
  struct Flags;
  std::unique_ptr<Flags> f_;
};

}  // namespace pi2rh
