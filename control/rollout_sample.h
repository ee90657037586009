// The per-rollout sampling step shared by the CPU (control/sampling_optimizer.h) and CUDA
// (gpu/cuda_optimizer.cu) backends, so both draw and clamp the same controls from the same
// counter-based noise. Host/device, no allocation.
#pragma once

#include <cstdint>

#include "control/noise.h"
#include "core/hd.h"
#include "core/types.h"
#include "models/dynamics.h"
#include "models/quad_params.h"

namespace pi2rh {

// The control u of rollout k at step t of a horizon of t_n steps: nominal nom plus held Gaussian
// noise sd * g (none for rollout 0), clamped to the limits. The draws are
// (g0, g1) = gaussian_pair(stream, 2 i), (g2, g3) = gaussian_pair(stream, 2 i + 1) with
// i = k t_n + floor(t / hold). Writes the clamped perturbation u - nom to eps[c][j] and returns
// sum_c gain_c eps_c (gain_c = (nom_c - u_hover,c) / sigma_c^2: the control-cost term before its
// lambda * scale factor).
PI2RH_HD float sample_control(std::uint32_t stream, int k, int t, int t_n, int hold,
                              const float* nom, const float* sd, const float* gain,
                              const QuadParams& params, float* const* eps, int j, float* u) {
  float g[kControlDim];
  const std::uint32_t idx = static_cast<std::uint32_t>(k) * static_cast<std::uint32_t>(t_n) +
                            static_cast<std::uint32_t>(t / hold);
  gaussian_pair(stream, 2U * idx, &g[0], &g[1]);
  gaussian_pair(stream, 2U * idx + 1U, &g[2], &g[3]);
  const float on = k == 0 ? 0.f : 1.f;  // rollout 0 follows the nominal plan
  PI2RH_UNROLL
  for (int c = 0; c < kControlDim; ++c) u[c] = nom[c] + on * sd[c] * g[c];
  clamp_control(params, u);
  float ctrl = 0.f;
  PI2RH_UNROLL
  for (int c = 0; c < kControlDim; ++c) {
    const float d = u[c] - nom[c];
    eps[c][j] = d;
    ctrl += gain[c] * d;
  }
  return ctrl;
}

}  // namespace pi2rh
