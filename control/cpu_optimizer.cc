#include "control/cpu_optimizer.h"

#include "control/sampling_optimizer.h"

namespace pi2rh {
namespace {

// The optimizer with the terminal cost's distance fields (one per waypoint) it points into:
// built once here, before the loop, and kept alive as long as the optimizer.
template <class Model>
class GuidedOptimizer final : public Optimizer {
 public:
  std::string configure(const OptimizerConfig& cfg, const Model& model, const Task& task) {
    if (std::string e = cfg.validate(model.params()); !e.empty()) return e;
    NavigationCost cost{task.cost, task.arena, Goal{}};
    if (cfg.terminal_weight > 0.f) {
      if (std::string e = build_waypoint_fields(task, cfg.terminal_grid_m,
                                                cfg.terminal_clearance_m, &fields_);
          !e.empty())
        return e;
      attach_fields(task, fields_, cfg.terminal_weight, &cost);
    }
    return inner_.configure(cfg, model, cost);
  }
  void reset() noexcept override { inner_.reset(); }
  Status plan(const Stamped<State>& state, const Goal& goal, Stamped<Plan>* out) noexcept override {
    return inner_.plan(state, goal, out);
  }
  const OptimizerStats& stats() const noexcept override { return inner_.stats(); }
  const char* backend_name() const noexcept override { return inner_.backend_name(); }

 private:
  std::vector<DistanceField> fields_;
  SamplingOptimizer<Model, NavigationCost> inner_;
};

template <class Model>
std::unique_ptr<Optimizer> make(const OptimizerConfig& cfg, const Model& model, const Task& task,
                                std::string* error) {
  if (cfg.terminal_weight > 0.f) {
    auto opt = std::make_unique<GuidedOptimizer<Model>>();
    if (std::string e = opt->configure(cfg, model, task); !e.empty()) {
      if (error) *error = e;
      return nullptr;
    }
    return opt;
  }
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
