#include "control/cpu_optimizer.h"

#include "control/sampling_optimizer.h"

namespace pi2rh {
namespace {

template <class Model>
std::unique_ptr<Optimizer> make(const OptimizerConfig& cfg, const Model& model, const Task& task,
                                std::string* error) {
  auto opt = std::make_unique<SamplingOptimizer<Model, NavigationCost>>();
  const NavigationCost cost{task.cost, task.arena, Goal{}};
  if (std::string e = opt->configure(cfg, model, cost); !e.empty()) {
    if (error) *error = e;
    return nullptr;
  }
  return opt;
}

template <class Model>
std::unique_ptr<Optimizer> make_learned(const OptimizerConfig& cfg, const Model& model,
                                        const Task& task, std::string* error) {
  if (!model.flat) {
    if (error) *error = "LWPR model has no flat export";
    return nullptr;
  }
  return make(cfg, model, task, error);
}

}  // namespace

std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg,
                                              const AnalyticModel& model, const Task& task,
                                              std::string* error) {
  return make(cfg, model, task, error);
}

std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const LwprModel4& model,
                                              const Task& task, std::string* error) {
  return make_learned(cfg, model, task, error);
}

std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const LwprModel8& model,
                                              const Task& task, std::string* error) {
  return make_learned(cfg, model, task, error);
}

}  // namespace pi2rh
