// Sub-rollouts (Williams, Rombokas & Daniel 2014, §3.2): the contract both backends implement and
// the tests re-derive. Host/device, no allocation.
//
// The M sub-rollouts m = 0 .. M-1 of rollout k fly the rollout's sampled, clamped control sequence
// (control/rollout_sample.h) from the same start state. At every step t each draws its own three
// standard normals g_k,m,t,o (o = x'', y'', z'') and the learned model adds sigma_o g_o to each
// mean acceleration (models/lwpr_model.h; sigma^2 per OptimizerConfig::variance). Sub-rollout m's
// cost is s_m = sum_t (q(x_m,t+1) + lambda scale ctrl_k,t) in step order (the running state cost
// with its sticky crash flag, plus the rollout's control-cost term), and the rollout's cost is
//   S_k = subrollout_mean(s_0 .. s_M-1)
// which is what gets weighted; the terminal cost of each sub-rollout's last state (when the cost
// has one) is part of its s_m. With per-step weighting (control/pi2_weighting.h) sub-rollout m's
// cost-to-go S_m,t = (its step costs from t on, terminal included: pi2_suffix_sums) and the
// rollout's is subrollout_cost_to_go: S_t,k = subrollout_mean(S_0,t .. S_M-1,t), NaN at every
// step when S_0,k is not finite (pi2_cost_to_go's rule; M = 1 gives pi2_cost_to_go itself).
// With M = 1 and no sampling (variance mean) a rollout is the plain
// mean-model rollout of control/sampling_optimizer.h.
//
// Noise (counter-based on seed, iteration, rollout, sub-rollout, step and output): the iteration's
// control stream is noise_stream(seed, n) (control/noise.h); sub-rollout draws come from the
// separate stream subrollout_stream(that), at step index i = (k M + m) T + t:
//   (g0, g1) = gaussian_pair(sub, 2 i),  (g2, unused) = gaussian_pair(sub, 2 i + 1),
// so every (k, m, t, o) has its own pair index and component (i < 2^30, checked by
// OptimizerConfig::validate, keeps the hash counters distinct).
#pragma once

#include <cstdint>

#include "control/noise.h"
#include "control/pi2_weighting.h"
#include "core/hd.h"

namespace pi2rh {

// The normals a sub-rollout step draws (one per learned acceleration).
inline constexpr int kSubrolloutNoiseDim = 3;

// The sub-rollout noise stream of an iteration whose control noise stream is `stream`.
PI2RH_HD std::uint32_t subrollout_stream(std::uint32_t stream) {
  return hash32(stream ^ 0x632be5abU) ^ 0x5bd1e995U;
}

// Step index i of sub-rollout m of rollout k at step t (M sub-rollouts, horizon t_n).
PI2RH_HD std::uint32_t subrollout_step_index(int k, int m, int t, int m_n, int t_n) {
  return (static_cast<std::uint32_t>(k) * static_cast<std::uint32_t>(m_n) +
          static_cast<std::uint32_t>(m)) *
             static_cast<std::uint32_t>(t_n) +
         static_cast<std::uint32_t>(t);
}

// The three standard normals of sub-rollout m of rollout k at step t.
PI2RH_HD void subrollout_normals(std::uint32_t sub_stream, int k, int m, int t, int m_n, int t_n,
                                 float g[kSubrolloutNoiseDim]) {
  const std::uint32_t i = subrollout_step_index(k, m, t, m_n, t_n);
  float unused;
  gaussian_pair(sub_stream, 2U * i, &g[0], &g[1]);
  gaussian_pair(sub_stream, 2U * i + 1U, &g[2], &unused);
}

// The mean of the M sub-rollout costs s[0], s[stride], .. (1 <= M <= 32) in a fixed order: the
// values padded with zeros to P, the next power of two, summed by the pairwise tree
//   for h = P/2, P/4, .., 1:  a[i] = a[i] + a[i + h]  (i < h)
// (the order of a warp's xor-shuffle reduction over P lanes), then divided by M. M = 1 returns
// s[0] itself.
// (Loops of fixed trip count, so that GPU threads keep a[] in registers.)
PI2RH_HD float subrollout_mean(const float* s, int m_n, int stride = 1) {
  if (m_n <= 1) return s[0];
  int p = 1;
  while (p < m_n) p *= 2;
  float a[32];
  PI2RH_UNROLL
  for (int i = 0; i < 32; ++i) a[i] = i < m_n ? s[i * stride] : 0.0f;
  PI2RH_UNROLL
  for (int h = 16; h >= 1; h /= 2) {
    if (h < p) {
      PI2RH_UNROLL
      for (int i = 0; i < h; ++i) a[i] = a[i] + a[i + h];
    }
  }
  return a[0] / static_cast<float>(m_n);
}

// Step t's cost-to-go of a rollout from its M sub-rollouts' suffix sums (pi2_suffix_sums), sub-
// rollout m's step t at s[m * m_stride + t * t_stride]: subrollout_mean of step t's, or NaN when
// step 0's mean is not finite (then every step of the rollout is NaN and weighs 0, as under
// pi2_cost_to_go).
PI2RH_HD float subrollout_cost_to_go(const float* s, int m_n, int m_stride, int t_stride, int t) {
  if (!finite_f(subrollout_mean(s, m_n, m_stride))) return NAN;
  return subrollout_mean(s + static_cast<long>(t) * t_stride, m_n, m_stride);
}

}  // namespace pi2rh
