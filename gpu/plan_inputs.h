// The host side of a CUDA plan()'s upload (gpu/cuda_optimizer.cu), shared with the host emulation
// of the kernels (tests/gpu/fast_emulation_test.cc): fills the device block (gpu/fast_rollout.h)
// with the state, the goal and its distance field, the plan's exploration (the stall watch stays
// on the host, control/progress_watch.h, and only these scalars go to the device), the
// iterations' noise streams and the warm-started nominal. The CPU backend does the same per plan
// (control/sampling_optimizer.h set_exploration), so both sample with the same noise std and
// terminal factor. Host only; noexcept after configure, no allocation.
#pragma once

#include <cstdint>

#include "control/noise.h"
#include "control/optimizer.h"
#include "control/progress_watch.h"
#include "control/task.h"
#include "control/warm_start.h"
#include "gpu/fast_rollout.h"

namespace pi2rh::cuda {

class PlanInputs {
 public:
  // cost: the optimizer's navigation cost, its fields pointing where the kernels read them (device
  // memory on a GPU).
  void configure(const OptimizerConfig& cfg, const QuadParams& params, const NavigationCost& cost) {
    cfg_ = cfg;
    params_ = params;
    cost_ = cost;
    stall_.configure(s_to_ns(cfg.stall_time_s), cfg.stall_progress_m);
  }
  // Forget the stall watch (the optimizer's reset()).
  void reset() noexcept { stall_.reset(); }

  // The block for a plan from state with goal and the (shifted) warm start; counter: the noise
  // counter of its first iteration.
  void fill(const Stamped<State>& state, const Goal& goal, const WarmStart& warm,
            std::uint32_t counter, DevBlock* blk) noexcept {
    for (int i = 0; i < kStateDim; ++i) blk->x0[i] = static_cast<float>(state.value[i]);
    for (int i = 0; i < 3; ++i) blk->goal[i] = goal.position_m[i];
    blk->failed_iteration = 0;
    blk->min_cost = blk->mean_cost = blk->effective_samples = 0.f;
    const double p[3] = {state.value[kPx], state.value[kPy], state.value[kPz]};
    const bool stalled = stall_.update(state.measured_ns, p, goal.position_m);
    stall_exploration(cfg_, params_, stalled, blk->sd, blk->inv_var, &blk->terminal_scale);
    cost_.set_goal(goal);
    blk->field = cost_.active;
    for (int it = 0; it < cfg_.iterations; ++it)
      blk->stream[it] = noise_stream(cfg_.seed, counter + static_cast<std::uint32_t>(it));
    for (int t = 0; t < kMaxHorizon; ++t) {
      for (int c = 0; c < kControlDim; ++c) blk->nominal[t][c] = warm.nominal[t][c];
    }
  }

 private:
  OptimizerConfig cfg_;
  QuadParams params_;
  NavigationCost cost_{};
  ProgressWatch stall_;
};

}  // namespace pi2rh::cuda
