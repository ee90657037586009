// Compile-only check (built wherever nvcc is found, no GPU needed): the per-step weighting and
// update math (control/pi2_weighting.h) and the terminal cost's field lookup
// (control/distance_field.h, NavigationCost::terminal) compile as device code, in shapes like the
// CUDA backend's (gpu/plain_rollout.h): one thread per rollout for the cost-to-go and the terminal
// cost, one thread per step for a weight row, one per (step, channel) for the update.
#include "control/pi2_weighting.h"
#include "control/task.h"

namespace pi2rh {

__global__ void per_step_compile_check(NavigationCost cost, const float* x_last, float* step_cost,
                                       float* weights, const float* eps, float* update, int t_n,
                                       int k_n, int stride, float lambda) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k < k_n) {
    step_cost[static_cast<size_t>(t_n - 1) * stride + k] +=
        cost.terminal(&x_last[static_cast<size_t>(k) * kStateDim]);
    pi2_cost_to_go(&step_cost[k], t_n, static_cast<size_t>(stride));
  }
  if (k < t_n) {
    pi2_normalized_weights(&step_cost[static_cast<size_t>(k) * stride], k_n, lambda,
                           &weights[static_cast<size_t>(k) * stride], false);
    for (int c = 0; c < kControlDim; ++c)
      update[k * kControlDim + c] =
          pi2_weighted_sum(&weights[static_cast<size_t>(k) * stride],
                           &eps[(static_cast<size_t>(k) * kControlDim + c) * stride],
                           static_cast<size_t>(stride));
  }
}

}  // namespace pi2rh
