// The weighting and update math of PI^2, shared by every backend (host/device, no allocation):
// the CPU backend (control/sampling_optimizer.h) and the CUDA backend (gpu/fast_rollout.h,
// gpu/plain_rollout.h) call these same functions, so both round alike.
//
// Two weightings (OptimizerConfig::weighting):
// - kTotal (MPPI's form): one weight per rollout from its total cost S_k,
//   w_k = exp(-(S_k - min_j S_j) / lambda) / Z, and u_t += sum_k w_k eps_t,k.
// - kPerStep (the paper's Eq. 2 with S(tau_i) below it, PI^2's form): the cost-to-go of rollout k
//   from step i, S_i,k = sum_{t >= i} q_t,k (+ the terminal cost, which counts at every step),
//   weighs its perturbation at step i: w_i,k = exp(-(S_i,k - min_j S_i,j) / lambda) / Z_i and
//   u_i += sum_k w_i,k eps_i,k. S_0,k is the total cost, so step 0 weighs alike in both forms;
//   when all of a rollout's cost falls on its last step, S_i,k = S_0,k for every i and the two
//   coincide.
//
// Data layout (both backends): per-step costs and weights are rows [t][stride] (rollouts
// contiguous, stride >= K, lanes >= K are padding with weight 0), perturbations rows
// [t][c][stride].
#pragma once

#include <cmath>
#include <cstddef>

#include "core/fast_math.h"
#include "core/hd.h"

namespace pi2rh {

enum class Weighting : int { kTotal = 0, kPerStep };
constexpr const char* to_string(Weighting w) {
  return w == Weighting::kPerStep ? "per_step" : "total";
}

PI2RH_HD bool finite_f(float x) {
#if defined(__CUDA_ARCH__)
  return isfinite(x);
#else
  return std::isfinite(x);
#endif
}

// Cost-to-go of one rollout, in place: on entry s[t * stride] holds step t's cost q_t (the
// terminal cost added into step t_n - 1), on return S_t = q_t + S_{t+1} (one float add per step,
// from the last step back). A rollout whose S_0 is not finite (a NaN or inf at any step) gets NaN
// at every step, so it weighs 0 at every step, as it does under kTotal. One thread per rollout on
// a GPU; the CPU backend runs the same adds row by row (bit-identical, tests/control).
PI2RH_HD void pi2_cost_to_go(float* s, int t_n, size_t stride) {
  float acc = 0.f;
  for (int t = t_n - 1; t >= 0; --t) {
    acc = s[static_cast<size_t>(t) * stride] + acc;
    s[static_cast<size_t>(t) * stride] = acc;
  }
  if (!finite_f(acc)) {
    for (int t = 0; t < t_n; ++t) s[static_cast<size_t>(t) * stride] = NAN;
  }
}

// The suffix sums of pi2_cost_to_go without its non-finite rule, in place: s[t * stride] becomes
// q_t + (q_t+1 + ...), the same adds in the same order. A sub-rollout's cost-to-go before its
// rollout takes the mean (subrollout_cost_to_go, control/subrollout.h applies the rule then).
PI2RH_HD void pi2_suffix_sums(float* s, int t_n, size_t stride) {
  float acc = 0.f;
  for (int t = t_n - 1; t >= 0; --t) {
    acc = s[static_cast<size_t>(t) * stride] + acc;
    s[static_cast<size_t>(t) * stride] = acc;
  }
}

// pi2_cost_to_go for the rollouts [begin, end) at once, row by row from the last step back, so the
// adds run across rollouts (vectorized on the CPU, where the per-rollout form strides through
// memory): the same add per entry, so the same bits (tests/control/pi2_weighting_test.cc).
PI2RH_HD void pi2_cost_to_go_rows(float* s, int t_n, size_t stride, int begin, int end) {
  for (int t = t_n - 2; t >= 0; --t) {
    float* row = &s[static_cast<size_t>(t) * stride];
    const float* next = &s[static_cast<size_t>(t + 1) * stride];
    for (int k = begin; k < end; ++k) row[k] = row[k] + next[k];
  }
  for (int k = begin; k < end; ++k) {
    if (finite_f(s[k])) continue;
    for (int t = 0; t < t_n; ++t) s[static_cast<size_t>(t) * stride + k] = NAN;
  }
}

// Normalized weights of n costs: w_k = exp(-(S_k - S_min) / lambda) / sum_j (...), S_min the least
// finite cost, sums in double, a non-finite S_k weighs exactly 0. Returns 1 / sum w^2 (the
// effective sample count, >= 1; with want_ess false, 1 without computing it), or 0 with every
// weight 0 when no cost is finite or lambda is not a positive float with a finite reciprocal (the
// caller must not update then). Serial and in index order: one call per weighting row (kTotal:
// one; kPerStep: one per step).
PI2RH_HD float pi2_normalized_weights(const float* costs, int n, float lambda, float* weights,
                                      bool want_ess = true) {
  float s_min = INFINITY;
  for (int k = 0; k < n; ++k) s_min = finite_f(costs[k]) && costs[k] < s_min ? costs[k] : s_min;
  const float inv_lambda = 1.0f / lambda;
  if (!finite_f(s_min) || !(lambda > 0.f) || !finite_f(inv_lambda)) {
    for (int k = 0; k < n; ++k) weights[k] = 0.f;
    return 0.f;
  }
  double sum = 0.0;
  for (int k = 0; k < n; ++k) {
    // A finite cost gives a finite argument <= 0: fast_exp saturates, never NaN.
    const float w = finite_f(costs[k]) ? fast_exp(-(costs[k] - s_min) * inv_lambda) : 0.f;
    weights[k] = w;
    sum += w;
  }
  const float inv_sum = static_cast<float>(1.0 / sum);  // the best rollout has w = 1: sum >= 1
  if (!want_ess) {
    for (int k = 0; k < n; ++k) weights[k] *= inv_sum;
    return 1.f;
  }
  double sum_sq = 0.0;
  for (int k = 0; k < n; ++k) {
    weights[k] *= inv_sum;
    sum_sq += static_cast<double>(weights[k]) * weights[k];
  }
  return static_cast<float>(1.0 / sum_sq);
}

// The fixed summation order of the update sum_k w_k e_k, whatever the thread split: blocks of
// kPi2UpdateBlock rollouts from rollout 0; within a block kPi2UpdateLanes partial sums, lane l
// taking the rollouts k = l (mod lanes) in rollout order; the blocks' lane sums added in block
// order; then the lanes by a fixed pairwise tree.
inline constexpr size_t kPi2UpdateBlock = 256, kPi2UpdateLanes = 16;

// a[0] + ... + a[kPi2UpdateLanes - 1] in the fixed pairwise order.
PI2RH_HD float pi2_lane_tree(const float* a) {
  float s[kPi2UpdateLanes / 2];
  for (size_t l = 0; l < kPi2UpdateLanes / 2; ++l) s[l] = a[l] + a[l + kPi2UpdateLanes / 2];
  for (size_t h = kPi2UpdateLanes / 4; h >= 1; h /= 2)
    for (size_t l = 0; l < h; ++l) s[l] += s[l + h];
  return s[0];
}

// sum_k w[k] e[k] over k < n (n a multiple of kPi2UpdateLanes: the padded stride, padding weights
// 0) in the fixed order above: the update of one (step, channel) row. kTotal passes the one weight
// row for every step, kPerStep step t's row. The CPU backend splits the blocks across workers and
// gets the same bits (tests/control/pi2_weighting_test.cc).
PI2RH_HD float pi2_weighted_sum(const float* w, const float* e, size_t n) {
  float lanes[kPi2UpdateLanes] = {};
  for (size_t b = 0; b * kPi2UpdateBlock < n; ++b) {
    float acc[kPi2UpdateLanes] = {};
    const size_t k_end = (b + 1) * kPi2UpdateBlock < n ? (b + 1) * kPi2UpdateBlock : n;
    for (size_t k = b * kPi2UpdateBlock; k < k_end; k += kPi2UpdateLanes) {
      for (size_t l = 0; l < kPi2UpdateLanes; ++l) acc[l] += w[k + l] * e[k + l];
    }
    for (size_t l = 0; l < kPi2UpdateLanes; ++l) lanes[l] += acc[l];
  }
  return pi2_lane_tree(lanes);
}

}  // namespace pi2rh
