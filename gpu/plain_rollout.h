// The plain kernels' work (gpu/cuda_kernels.cuh) as host/device functions, one call per thread
// and phase, so that tests/gpu/fast_emulation_test.cc runs them on the host against the CPU
// backend as it runs the fast kernel's phases (gpu/fast_rollout.h). No CUDA API here.
//
// Mean rollouts: one thread per rollout, SamplingOptimizer::rollouts() for one lane (the tile
// path's cost order when kTile, else the step() path's). Sampled sub-rollouts: one thread per
// sub-rollout, p lanes (the next power of two >= M, dividing the block) per rollout,
// generic_subrollout_tile (control/subrollout_tile.h) for one lane. With per-step weighting both
// keep step costs: a mean rollout its row entries step_cost[t][k] (then pi2_cost_to_go), a
// sub-rollout its own sub_step[t][k p + m] (then pi2_suffix_sums), which the block's threads turn
// into the rollouts' rows after a barrier (subrollout_cost_to_go).
#pragma once

#include <cstddef>
#include <cstdint>

#include "control/pi2_weighting.h"
#include "control/subrollout.h"
#include "control/task.h"
#include "core/hd.h"
#include "core/types.h"
#include "gpu/fast_rollout.h"

namespace pi2rh::cuda {

inline constexpr int kRolloutBlock = 128;  // threads per block of the plain rollout kernels

// Mean rollout k of the plan's iteration. cost: plan_cost() applied. step_cost: [t_n][k_n] rows
// (per-step weighting) or null.
template <class Model, bool kTile>
PI2RH_HD void plain_rollout(const Model& model, const NavigationCost& cost, const RolloutArgs& a,
                            const DevBlock* blk, int iteration, int k, float* eps, float* cost_out,
                            float* step_cost) {
  const std::uint32_t stream = blk->stream[iteration];
  const size_t kk = static_cast<size_t>(a.k);
  float x[kStateDim];
  PI2RH_UNROLL
  for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
  float cst = 0.f;
  int cr = 0;
  for (int t = 0; t < a.t_n; ++t) {
    float* e[kControlDim];
    eps_rows(eps, a.k, t, k, e);
    float u[kControlDim];
    const float lc = a.lam_ctrl * block_sample(model, a, blk, stream, k, t, e, u);
    float stc;
    if constexpr (kTile) {
      cst += lc;
      float xt[kStateDim][1], ut[kControlDim][1];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xt[i][0] = x[i];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) ut[c][0] = u[c];
      model.template step_tile<1>(xt, ut, a.dt);
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) x[i] = xt[i][0];
      const float q = cost.running(x, u, &cr);
      cst += q;
      stc = q + lc;
    } else {
      model.step(x, u, a.dt, nullptr);
      const float q = cost.running(x, u, &cr);
      stc = q + lc;
      cst += stc;
    }
    if (step_cost) step_cost[static_cast<size_t>(t) * kk + static_cast<size_t>(k)] = stc;
  }
  const float phi = blk->terminal_scale * cost.terminal(x);
  cst += phi;
  if (step_cost) {
    step_cost[static_cast<size_t>(a.t_n - 1) * kk + static_cast<size_t>(k)] += phi;
    pi2_cost_to_go(&step_cost[k], a.t_n, kk);
  }
  cost_out[k] = cst;
}

// Phase 1 of the sampled kernel, thread g of the grid: sub-rollout m = g % p of rollout
// k = g / p (idle past the last rollout or for m >= M: returns 0). Lane 0 writes the rollout's
// perturbations; returns the sub-rollout's cost (its terminal cost included). sub_step: [t_n]
// [k_n p] (per-step weighting) or null.
template <class Model>
PI2RH_HD float plain_sub_rollout(const Model& model, const NavigationCost& cost,
                                 const RolloutArgs& a, int p, const DevBlock* blk, int iteration,
                                 int g, float* eps, float* sub_step) {
  const int k = g / p, m = g % p;
  if (k >= a.k || m >= a.m_n) return 0.f;
  const std::uint32_t stream = blk->stream[iteration];
  const std::uint32_t sub = subrollout_stream(stream);
  const size_t row = static_cast<size_t>(a.k) * static_cast<size_t>(p);
  float* ss = sub_step ? &sub_step[static_cast<size_t>(g)] : nullptr;
  float x[kStateDim];
  PI2RH_UNROLL
  for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
  int cr = 0;
  float cst = 0.f;
  // Every lane computes the rollout's perturbations; lane 0 stores them. (They go through a local
  // array: with the row pointers redirected to a local scratch array for lanes m > 0, nvcc 13.0
  // emitted local stores for every lane, so the device never wrote eps — the plain sampled kernel's
  // H100 equivalence failure, found by tests/gpu/plain_sampled_test.cu.)
  float d[kControlDim];
  float* const dp[kControlDim] = {&d[0], &d[1], &d[2], &d[3]};
  static_assert(kControlDim == 4);
  for (int t = 0; t < a.t_n; ++t) {
    float u[kControlDim];
    const float lc = a.lam_ctrl * block_sample(model, a, blk, stream, k, t, dp, u);
    if (m == 0) {
      float* e[kControlDim];
      eps_rows(eps, a.k, t, k, e);
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) *e[c] = d[c];
    }
    float gn[kSubrolloutNoiseDim];
    subrollout_normals(sub, k, m, t, a.m_n, a.t_n, gn);
    model.step(x, u, a.dt, gn);
    const float q = cost.running(x, u, &cr);
    const float stc = q + lc;
    cst += stc;
    if (ss) ss[static_cast<size_t>(t) * row] = stc;
  }
  const float phi = blk->terminal_scale * cost.terminal(x);
  cst += phi;
  if (ss) {
    ss[static_cast<size_t>(a.t_n - 1) * row] += phi;
    pi2_suffix_sums(ss, a.t_n, row);
  }
  return cst;
}

// Phase 2 (after a barrier over the block's phase 1), thread tid of block b of bd threads:
// s_cost[] holds the block's sub-rollout costs by thread. Lane 0 of each rollout writes its cost,
// the tree mean of its lanes; with step_cost, the block's threads write its rollouts' cost-to-go
// rows step_cost[t][k] from sub_step.
PI2RH_HD void plain_sub_finish(const RolloutArgs& a, int p, int b, int bd, int tid,
                               const float* s_cost, const float* sub_step, float* cost_out,
                               float* step_cost) {
  const int g = b * bd + tid, k = g / p, m = g % p;
  if (k < a.k && m == 0) cost_out[k] = subrollout_mean(&s_cost[tid], a.m_n);
  if (!step_cost) return;
  const int k0 = b * bd / p, nr = (bd / p < a.k - k0 ? bd / p : a.k - k0);
  const int row = a.k * p;
  for (int i = tid; i < nr * a.t_n; i += bd) {
    const int t = i / nr, kr = k0 + i % nr;
    step_cost[static_cast<size_t>(t) * static_cast<size_t>(a.k) + static_cast<size_t>(kr)] =
        subrollout_cost_to_go(&sub_step[static_cast<size_t>(kr) * static_cast<size_t>(p)], a.m_n, 1,
                              row, t);
  }
}

}  // namespace pi2rh::cuda
