// Factories for the CPU backend flying the navigation task, one per dynamics model. Each returns
// null and sets *error on a bad config. An LWPR model's flat export must outlive the optimizer.
#pragma once

#include <memory>
#include <string>

#include "control/optimizer.h"
#include "control/task.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"

namespace pi2rh {

std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg,
                                              const AnalyticModel& model, const Task& task,
                                              std::string* error);
std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const LwprModel4& model,
                                              const Task& task, std::string* error);
std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const LwprModel8& model,
                                              const Task& task, std::string* error);

}  // namespace pi2rh
