// The plain kernels of the CUDA backend (gpu/cuda_optimizer.h; device data in gpu/fast_rollout.h):
// one thread per rollout (the mean model) or per sub-rollout (sampled), the weights and the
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

namespace pi2rh::cuda {

constexpr int kRolloutBlock = 128;  // threads per block of the plain rollout kernels
constexpr int kWeightThreads = 1024;

// Plain mean rollouts: one thread per rollout; mirrors SamplingOptimizer::rollouts() for one
// lane (the tile path when kTile, else the step() path).
template <class Model, bool kTile>
__global__ void rollout_kernel(Model model, NavigationCost cost, RolloutArgs a, int iteration,
                               DevBlock* blk, float* eps, float* cost_out) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= a.k || blk->failed_iteration != 0) return;
  for (int i = 0; i < 3; ++i) cost.goal.position_m[i] = blk->goal[i];
  const std::uint32_t stream = blk->stream[iteration];
  float x[kStateDim];
  PI2RH_UNROLL
  for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
  float cst = 0.f;
  int cr = 0;
  for (int t = 0; t < a.t_n; ++t) {
    float* e[kControlDim];
    eps_rows(eps, a.k, t, k, e);
    float u[kControlDim];
    const float ctrl = block_sample(model, a, blk, stream, k, t, e, u);
    if constexpr (kTile) {
      cst += a.lam_ctrl * ctrl;
      float xt[kStateDim][1], ut[kControlDim][1];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xt[i][0] = x[i];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) ut[c][0] = u[c];
      model.template step_tile<1>(xt, ut, a.dt);
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) x[i] = xt[i][0];
      cst += cost.running(x, u, &cr);
    } else {
      model.step(x, u, a.dt, nullptr);
      const float q = cost.running(x, u, &cr);
      cst += q + a.lam_ctrl * ctrl;
    }
  }
  cost_out[k] = cst;
}

// Plain sampled sub-rollouts: one thread per sub-rollout, p lanes (the next power of two >= M,
// dividing the block) per rollout; mirrors generic_subrollout_tile (control/subrollout_tile.h).
// The rollout's first lane writes the perturbations and the tree mean of the lanes' costs.
template <class Model>
__global__ void sampled_kernel(Model model, NavigationCost cost, RolloutArgs a, int p,
                               int iteration, DevBlock* blk, float* eps, float* cost_out) {
  __shared__ float s_cost[kRolloutBlock];
  if (blk->failed_iteration != 0) return;  // uniform: no barrier is skipped by a part
  for (int i = 0; i < 3; ++i) cost.goal.position_m[i] = blk->goal[i];
  const int g = blockIdx.x * blockDim.x + threadIdx.x;
  const int k = g / p, m = g % p;
  const bool active = k < a.k && m < a.m_n;
  float cst = 0.f;
  if (active) {
    const std::uint32_t stream = blk->stream[iteration];
    const std::uint32_t sub = subrollout_stream(stream);
    float x[kStateDim];
    PI2RH_UNROLL
    for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
    int cr = 0;
    float dump[kControlDim];  // lanes m > 0 compute the same perturbations and drop them
    for (int t = 0; t < a.t_n; ++t) {
      float* e[kControlDim];
      eps_rows(eps, a.k, t, k, e);
      if (m != 0) {
        PI2RH_UNROLL
        for (int c = 0; c < kControlDim; ++c) e[c] = &dump[c];
      }
      float u[kControlDim];
      const float lc = a.lam_ctrl * block_sample(model, a, blk, stream, k, t, e, u);
      float gn[kSubrolloutNoiseDim];
      subrollout_normals(sub, k, m, t, a.m_n, a.t_n, gn);
      model.step(x, u, a.dt, gn);
      const float q = cost.running(x, u, &cr);
      cst += q + lc;
    }
  }
  s_cost[threadIdx.x] = cst;
  __syncthreads();
  if (active && m == 0) cost_out[k] = subrollout_mean(&s_cost[threadIdx.x], a.m_n);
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
  double sum = 0.0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float c = costs[k];
    const float wk = isfinite(c) ? fast_exp(-(c - smin) * inv_lambda) : 0.f;
    w[k] = wk;
    sum += wk;
  }
  s_sum[tid] = sum;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s_sum[tid] += s_sum[tid + h];
    __syncthreads();
  }
  const float inv_sum = static_cast<float>(1.0 / s_sum[0]);  // >= 1: the best rollout has w = 1
  __syncthreads();
  double sq = 0.0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float wk = w[k] * inv_sum;
    w[k] = wk;
    sq += static_cast<double>(wk) * wk;
  }
  s_sum[tid] = sq;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s_sum[tid] += s_sum[tid + h];
    __syncthreads();
  }
  if (tid == 0) {
    blk->min_cost = smin;
    blk->mean_cost = static_cast<float>(finite_sum / finite);
    blk->effective_samples = static_cast<float>(1.0 / s_sum[0]);
  }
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

// Few rollout blocks: one block per step, one thread per (channel, lane) walks the blocks.
__global__ void update_kernel(const float* eps, const float* w, int n, QuadParams params,
                              DevBlock* blk) {
  __shared__ float lanes[kControlDim][kLanes];
  __shared__ float sums[kControlDim];
  if (blk->failed_iteration != 0) return;
  const int t = blockIdx.x, c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  const int nb = (n + kUpdateBlock - 1) / kUpdateBlock;
  float lane = 0.f;
  for (int b = 0; b < nb; ++b) lane += block_partial(eps, w, n, t, c, l, b);
  lanes[c][l] = lane;
  __syncthreads();
  finish_update(lanes, sums, params, blk, t);
}

// Many rollout blocks: the block partials in parallel (grid nb x T) into part[t][b][c][l], then
// update_finish_kernel adds them in block order. The same sums as update_kernel.
__global__ void update_partials_kernel(const float* eps, const float* w, int n, DevBlock* blk,
                                       float* part) {
  if (blk->failed_iteration != 0) return;
  const int b = blockIdx.x, t = blockIdx.y, c = threadIdx.x / kLanes, l = threadIdx.x % kLanes;
  const size_t nb = gridDim.x;
  part[((static_cast<size_t>(t) * nb + static_cast<size_t>(b)) * kControlDim +
        static_cast<size_t>(c)) *
           kLanes +
       static_cast<size_t>(l)] = block_partial(eps, w, n, t, c, l, b);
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
