#include "control/cpu_optimizer.h"

#include "control/sampling_optimizer.h"

namespace pi2rh {

template class SamplingOptimizer<AnalyticModel, NavigationCost>;

std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const AnalyticModel& model,
                                              const Task& task, std::string* error) {
  auto opt = std::make_unique<SamplingOptimizer<AnalyticModel, NavigationCost>>();
  NavigationCost cost{task.cost, task.arena, Goal{}};
  if (std::string e = opt->configure(cfg, model, cost); !e.empty()) {
    if (error) *error = e;
    return nullptr;
  }
  return opt;
}

}  // namespace pi2rh
