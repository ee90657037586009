// The plain kernels of the CUDA backend (gpu/cuda_optimizer.h; device data in gpu/fast_rollout.h):
// one thread per rollout (the mean model) or per sub-rollout (sampled; their per-thread work in
// gpu/plain_rollout.h), the weights (one row, and per-step weighting's row per step) and the
// weighted update. The CPU twin of each is control/sampling_optimizer.h and
// control/subrollout_tile.h; every kernel evaluates the same shared headers in the same order, so
// the backends agree bit for bit (tests/gpu). Included by gpu/cuda_optimizer.cu only.
#pragma once

#include <cuda_runtime.h>

#include <cstdint>
#include <type_traits>

#include "control/noise.h"
#include "control/optimizer.h"
#include "control/rollout_sample.h"
#include "control/subrollout.h"
#include "control/task.h"
#include "core/types.h"
#include "gpu/fast_rollout.h"
#include "gpu/plain_rollout.h"

namespace pi2rh::cuda {

constexpr int kWeightThreads = 1024;

// Plain mean rollouts: one thread per rollout (gpu/plain_rollout.h: plain_rollout).
template <class Model, bool kTile>
__global__ void rollout_kernel(Model model, NavigationCost cost, RolloutArgs a, int iteration,
                               DevBlock* blk, float* eps, float* cost_out, float* step_cost) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= a.k || blk->failed_iteration != 0) return;
  plan_cost(&cost, blk);
  plain_rollout<Model, kTile>(model, cost, a, blk, iteration, k, eps, cost_out, step_cost);
}

// Plain sampled sub-rollouts: one thread per sub-rollout, p lanes per rollout
// (gpu/plain_rollout.h: plain_sub_rollout, then plain_sub_finish after the block's barrier).
template <class Model>
__global__ void sampled_kernel(Model model, NavigationCost cost, RolloutArgs a, int p,
                               int iteration, DevBlock* blk, float* eps, float* cost_out,
                               float* sub_step, float* step_cost) {
  __shared__ float s_cost[kRolloutBlock];
  if (blk->failed_iteration != 0) return;  // uniform: no barrier is skipped by a part
  plan_cost(&cost, blk);
  s_cost[threadIdx.x] = plain_sub_rollout(model, cost, a, p, blk, iteration,
                                          blockIdx.x * blockDim.x + threadIdx.x, eps, sub_step);
  __syncthreads();
  plain_sub_finish(a, p, blockIdx.x, blockDim.x, threadIdx.x, s_cost, sub_step, cost_out,
                   step_cost);
}

// Block-wide pieces of the weights kernels (one block of kWeightThreads threads). The per-thread
// exp weights w_k = exp(-(S_k - S_min)/lambda) (0 for a non-finite S_k) over k = tid, tid + B, ..;
// returns this thread's double sum of them.
__device__ __forceinline__ double exp_weights(const float* costs, int n, float smin,
                                              float inv_lambda, float* w) {
  double sum = 0.0;
  for (int k = static_cast<int>(threadIdx.x); k < n; k += kWeightThreads) {
    const float c = costs[k];
    const float wk = isfinite(c) ? fast_exp(-(c - smin) * inv_lambda) : 0.f;
    w[k] = wk;
    sum += wk;
  }
  return sum;
}

// The block's sum of v by the fixed tree over s[kWeightThreads]; every thread gets it, and s is
// free again on return.
__device__ __forceinline__ double block_tree_sum(double v, double* s) {
  const int tid = threadIdx.x;
  s[tid] = v;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s[tid] += s[tid + h];
    __syncthreads();
  }
  const double total = s[0];
  __syncthreads();
  return total;
}

// The weights of one iteration in one block: S_min over the finite costs,
// w_k = exp(-(S_k - S_min)/lambda) normalized (sums in double), the statistics; as
// compute_weights (control/optimizer.cc). No usable weights: the iteration is marked failed and
// every later kernel of the plan() skips.
__global__ void weights_kernel(const float* costs, int n, float lambda, int iteration,
                               DevBlock* blk, float* w) {
  __shared__ float s_min[kWeightThreads];
  __shared__ double s_sum[kWeightThreads];
  __shared__ int s_cnt[kWeightThreads];
  if (blk->failed_iteration != 0) return;
  const int tid = threadIdx.x;
  float m = INFINITY;
  double fs = 0.0;
  int cnt = 0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float c = costs[k];
    if (isfinite(c)) {
      m = c < m ? c : m;
      fs += c;
      ++cnt;
    }
  }
  s_min[tid] = m;
  s_sum[tid] = fs;
  s_cnt[tid] = cnt;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) {
      s_min[tid] = fminf(s_min[tid], s_min[tid + h]);
      s_sum[tid] += s_sum[tid + h];
      s_cnt[tid] += s_cnt[tid + h];
    }
    __syncthreads();
  }
  const float smin = s_min[0];
  const double finite_sum = s_sum[0];
  const int finite = s_cnt[0];
  __syncthreads();
  const float inv_lambda = 1.0f / lambda;
  const bool usable = isfinite(smin) && lambda > 0.f && isfinite(inv_lambda);
  if (!usable) {
    for (int k = tid; k < n; k += kWeightThreads) w[k] = 0.f;
    if (tid == 0) {
      blk->min_cost = smin;
      blk->mean_cost = finite > 0 ? static_cast<float>(finite_sum / finite) : NAN;
      blk->effective_samples = 0.f;
      blk->failed_iteration = iteration + 1;
    }
    return;
  }
  // >= 1: the best rollout has w = 1
  const float inv_sum =
      static_cast<float>(1.0 / block_tree_sum(exp_weights(costs, n, smin, inv_lambda, w), s_sum));
  double sq = 0.0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float wk = w[k] * inv_sum;
    w[k] = wk;
    sq += static_cast<double>(wk) * wk;
  }
  const double sq_sum = block_tree_sum(sq, s_sum);
  if (tid == 0) {
    blk->min_cost = smin;
    blk->mean_cost = static_cast<float>(finite_sum / finite);
    blk->effective_samples = static_cast<float>(1.0 / sq_sum);
  }
}

// Per-step weighting: the weights of step t's cost-to-go row in block t (grid T), as
// pi2_normalized_weights without the statistics: the row minimum over the finite entries,
// w = exp(-(S - min)/lambda) normalized by the double sum (a tree here, serial on the CPU: the one
// difference in order). Runs after weights_kernel, which decides whether the iteration is usable
// (a row has finite entries wherever S_0 has, control/pi2_weighting.h).
__global__ void step_weights_kernel(const float* step_cost, int n, float lambda, DevBlock* blk,
                                    float* step_w) {
  __shared__ float s_min[kWeightThreads];
  __shared__ double s_sum[kWeightThreads];
  if (blk->failed_iteration != 0) return;
  const int tid = threadIdx.x;
  const size_t row = static_cast<size_t>(blockIdx.x) * static_cast<size_t>(n);
  const float* costs = step_cost + row;
  float* w = step_w + row;
  float m = INFINITY;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float c = costs[k];
    if (isfinite(c)) m = c < m ? c : m;
  }
  s_min[tid] = m;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s_min[tid] = fminf(s_min[tid], s_min[tid + h]);
    __syncthreads();
  }
  const float smin = s_min[0];
  const float inv_lambda = 1.0f / lambda;
  if (!(isfinite(smin) && lambda > 0.f && isfinite(inv_lambda))) {
    for (int k = tid; k < n; k += kWeightThreads) w[k] = 0.f;
    return;
  }
  const float inv_sum =
      static_cast<float>(1.0 / block_tree_sum(exp_weights(costs, n, smin, inv_lambda, w), s_sum));
  for (int k = tid; k < n; k += kWeightThreads) w[k] *= inv_sum;
}

// The weighted update u_t,c += sum_k w_k eps_t,k,c in the CPU's fixed order (gpu/fast_rollout.h:
// block_partial, lane_tree), then the clamp. Same order, same rounding.
//
// The lane tree, the nominal update and the clamp, for step t.
__device__ __forceinline__ void finish_update(const float (&lanes)[kControlDim][kLanes],
                                              float (&sums)[kControlDim], QuadParams params,
                                              DevBlock* blk, int t) {
  const int c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  if (l == 0) sums[c] = lane_tree(lanes[c]);
  __syncthreads();
  if (threadIdx.x == 0) {
    float u[kControlDim];
    PI2RH_UNROLL
    for (int ch = 0; ch < kControlDim; ++ch) u[ch] = blk->nominal[t][ch] + sums[ch];
    clamp_control(params, u);
    PI2RH_UNROLL
    for (int ch = 0; ch < kControlDim; ++ch) blk->nominal[t][ch] = u[ch];
  }
}

// w_stride: 0 (total weighting: one row w) or n (per-step: step t's row at w + t n).
//
// Few rollout blocks: one block per step, one thread per (channel, lane) walks the blocks.
__global__ void update_kernel(const float* eps, const float* w, size_t w_stride, int n,
                              QuadParams params, DevBlock* blk) {
  __shared__ float lanes[kControlDim][kLanes];
  __shared__ float sums[kControlDim];
  if (blk->failed_iteration != 0) return;
  const int t = blockIdx.x, c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  const int nb = (n + kUpdateBlock - 1) / kUpdateBlock;
  float lane = 0.f;
  const float* wt = w + static_cast<size_t>(t) * w_stride;
  for (int b = 0; b < nb; ++b) lane += block_partial(eps, wt, n, t, c, l, b);
  lanes[c][l] = lane;
  __syncthreads();
  finish_update(lanes, sums, params, blk, t);
}

// Many rollout blocks: the block partials in parallel (grid nb x T) into part[t][b][c][l], then
// update_finish_kernel adds them in block order. The same sums as update_kernel.
__global__ void update_partials_kernel(const float* eps, const float* w, size_t w_stride, int n,
                                       DevBlock* blk, float* part) {
  if (blk->failed_iteration != 0) return;
  const int b = blockIdx.x, t = blockIdx.y, c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  const size_t nb = gridDim.x;
  part[((static_cast<size_t>(t) * nb + static_cast<size_t>(b)) * kControlDim +
        static_cast<size_t>(c)) *
           kLanes +
       static_cast<size_t>(l)] =
      block_partial(eps, w + static_cast<size_t>(t) * w_stride, n, t, c, l, b);
}

__global__ void update_finish_kernel(const float* part, int nb, QuadParams params, DevBlock* blk) {
  __shared__ float lanes[kControlDim][kLanes];
  __shared__ float sums[kControlDim];
  if (blk->failed_iteration != 0) return;
  const int t = blockIdx.x, c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  float lane = 0.f;
  const float* p = part + static_cast<size_t>(t) * static_cast<size_t>(nb) * kUpdateThreads +
                   static_cast<size_t>(c) * kLanes + static_cast<size_t>(l);
  for (int b = 0; b < nb; ++b) lane += p[static_cast<size_t>(b) * kUpdateThreads];
  lanes[c][l] = lane;
  __syncthreads();
  finish_update(lanes, sums, params, blk, t);
}

}  // namespace pi2rh::cuda
