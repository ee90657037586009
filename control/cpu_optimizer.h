// Factory for the CPU backend flying the navigation task with the analytic model.
#pragma once

#include <memory>
#include <string>

#include "control/optimizer.h"
#include "control/task.h"
#include "models/analytic_model.h"

namespace pi2rh {

// Returns null and sets *error on a bad config.
std::unique_ptr<Optimizer> make_cpu_optimizer(const OptimizerConfig& cfg, const AnalyticModel& model,
                                              const Task& task, std::string* error);

}  // namespace pi2rh
