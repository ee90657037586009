// Shared command-line plumbing for every pi2rh subcommand (experiment, train, bench, and the
// commands that later plan in real time):
// - exit codes: 0 ok, 1 runtime failure, 2 bad input or config (a message on stderr either way);
// - one layering rule for values that a flag and a config file can both set: an explicit flag wins
//   over the file, the file over the default (FlagLayer);
// - the --model option (analytic | lwpr:FILE) turned into an optimizer factory.
// Set-up code: allocates and throws (ConfigError for bad input).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include <CLI/CLI.hpp>

#include "apps/config_io.h"
#include "apps/experiment.h"
#include "control/task.h"
#include "models/quad_params.h"

namespace pi2rh {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;   // the command ran and failed (I/O, a trial that crashed)
inline constexpr int kExitBadInput = 2;  // bad flag, config file, model file or log

// Flags that override fields of a config struct Cfg which a file may also set. Each add() binds a
// flag to its own storage; apply() writes the flags given on the command line onto a Cfg that
// already holds the defaults and the file's values. Flags not given leave the field alone.
template <class Cfg>
class FlagLayer {
 public:
  // A flag for field `field`, shown with the default's value.
  template <class T>
  CLI::Option* add(CLI::App* app, const std::string& name, T Cfg::*field, const std::string& help) {
    return add_with<T>(app, name, help, Cfg{}.*field,
                       [field](Cfg& c, const T& v) { c.*field = v; });
  }
  // A flag stored as T and written into Cfg by set (arrays, unit conversions).
  template <class T>
  CLI::Option* add_with(CLI::App* app, const std::string& name, const std::string& help,
                        const T& initial, std::function<void(Cfg&, const T&)> set) {
    auto value = std::make_shared<T>(initial);
    CLI::Option* o = app->add_option(name, *value, help);
    if constexpr (!std::is_same_v<T, std::vector<float>>) o->capture_default_str();
    setters_.push_back([o, value, set](Cfg& c) {
      if (o->count() > 0) set(c, *value);
    });
    return o;
  }
  void apply(Cfg* cfg) const {
    for (const auto& s : setters_) s(*cfg);
  }

 private:
  std::vector<std::function<void(Cfg&)>> setters_;
};

// The optimizer factory for --model analytic | lwpr:FILE on the given backend. A model file that
// cannot be read or is malformed is bad input (ConfigError), and so is Backend::kCuda in a build
// without CUDA or on a machine without a usable GPU (checked here, at start-up).
OptimizerFactory model_factory(const std::string& model, const QuadParams& params, const Task& task,
                               Backend backend = Backend::kCpu);

// --backend cpu | cuda as a Backend; ConfigError for anything else. The same for --variance
// (auto | mean | mixture | confidence) and --cuda-kernel (auto | plain | fast).
Backend backend_flag(const std::string& name);
// --weighting per_step | total; ConfigError for anything else.
Weighting weighting_flag(const std::string& name);
SubrolloutVariance variance_flag(const std::string& name);
CudaKernel cuda_kernel_flag(const std::string& name);

// A deterministic model (analytic) flies M = 1 without sampling only: ConfigError otherwise,
// naming the flags, before any optimizer is built.
void check_model_config(const std::string& model, const OptimizerConfig& cfg);

// The variance probe (apps/experiment.h) of --model lwpr:FILE (null for analytic); ConfigError for an unreadable file.
VarianceProbe model_variance_probe(const std::string& model, const QuadParams& params);

// The optimizer's flags, the same for every command that plans (experiment, fly): --seed,
// --rollouts, --horizon, --iterations, --lambda, --noise-hold, --threads, --noise-std, --backend,
// --subrollouts, --variance, --cuda-kernel, --weighting, --terminal-weight, --terminal-grid,
// --terminal-clearance, --stall-time, --stall-progress, --stall-noise-scale,
// --stall-terminal-scale.
void add_optimizer_flags(CLI::App* app, FlagLayer<OptimizerConfig>& layer);

// Creates the folder a file will be written into.
void ensure_parent_dir(const std::string& path);

// The whole command line: parses, runs the subcommand, and maps every error to its exit code with
// a one-line message on stderr. main() is this call.
int run_cli(int argc, const char* const* argv);

}  // namespace pi2rh
