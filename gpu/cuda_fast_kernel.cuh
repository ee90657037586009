// The fast rollout kernel of the CUDA backend: the factored rollout of gpu/fast_rollout.h, its
// phases run by the block's threads between barriers. gpu/PERF.md has the design, the floor and
// the measurements. Included by gpu/cuda_optimizer.cu only.
#pragma once

#include <cuda_runtime.h>

#include <cstdint>

#include "gpu/fast_rollout.h"

namespace pi2rh::cuda {

template <class Model>
__global__ void __launch_bounds__(kFastThreads, kFastBlocksPerSm)
    fast_kernel(Model model, FastArgs a, int iteration, DevBlock* blk, float* eps, float* cost_out,
                float* step_cost) {
  extern __shared__ float sm[];
  // The task geometry in shared memory: the cost loops over the active obstacles with a run-time
  // index, which on a by-value kernel parameter would copy it to local memory.
  __shared__ Arena s_arena;
  __shared__ CostParams s_cp;
  if (blk->failed_iteration != 0) return;  // uniform across the grid
  if (threadIdx.x == 0) {
    s_arena = a.arena;
    s_cp = a.cost;
  }
  const int tid = threadIdx.x, nt = blockDim.x;
  const FastView v = fast_view(sm, a, blockIdx.x);
  const std::uint32_t stream = blk->stream[iteration];
  fast_controls(model, a, blk, stream, v, eps, tid, nt);
  __syncthreads();
  fast_attitude(model, a, blk, v, tid, nt);
  __syncthreads();
  fast_accelerations(model, a, v, tid, nt);
  __syncthreads();
  if (a.sampled) {
    fast_noise(a, stream, v, tid, nt);
    __syncthreads();
  }
  fast_motion(a, blk, v, tid, nt);
  __syncthreads();
  fast_step_costs(a, s_cp, s_arena, blk, v, tid, nt);
  __syncthreads();
  fast_sub_costs(a, s_cp, v, tid, nt);
  __syncthreads();
  fast_rollout_costs(a, v, cost_out, tid, nt);
  if (a.per_step) fast_step_cost_to_go(a, v, step_cost, tid, nt);
}

}  // namespace pi2rh::cuda
